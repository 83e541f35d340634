"""The one way every mmam executable runs a node (after ros2/demos ``demo_nodes_py``)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mmam_common.params import ParameterError


def spin_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Initialise rclpy, build the node, spin until Ctrl-C or external shutdown.

    A :class:`ParameterError` (or ValueError) while building the node is printed as one
    clear line, exit code 2, no traceback.

    Returns
    -------
    int
        Process exit code.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
