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

    A :class:`ParameterError` (or ValueError) while building the node, and ROS arguments
    that rcl cannot parse (``--ros-args -p`` without a rule), are printed as one clear
    ``error:`` line, exit code 2, no traceback.

    Returns
    -------
    int
        Process exit code.
    """
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:  # rclpy's RCLError: rcl_init refused the arguments
        print(f"error: bad ROS arguments: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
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
    except RuntimeError:
        # rclpy's RCLError "failed to initialize wait set: the given context is not valid":
        # SIGINT shut the context down while the executor was building its wait set. That
        # is a normal shutdown; any other RuntimeError (context still valid) is re-raised.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
