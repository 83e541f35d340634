"""The one way every mmam executable runs a node (after ros2/demos ``demo_nodes_py``)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Protocol

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown
from mmam_common.ros.executors import make_executor
from mmam_common.ros.runtime import settle_garbage_collector

CPU_REPORT_PREFIX = "mmam-cpu:"
"""Start of the line every node prints at exit: process CPU time, wall time, share."""


def parse_cpu_report(line: str) -> dict[str, float] | None:
    """``{"cpu_s", "wall_s", "share"}`` of a :data:`CPU_REPORT_PREFIX` line (as :func:`spin_nodes`
    prints it: ``mmam-cpu: 1.234 s in 5.678 s (21.7 %)``); None for any other line."""
    if not line.startswith(CPU_REPORT_PREFIX):
        return None
    parts = line[len(CPU_REPORT_PREFIX):].split()
    return {"cpu_s": float(parts[0]), "wall_s": float(parts[3]), "share": float(parts[5].strip("(")) / 100}


def spin_node(
    factory: Callable[[], Node],
    args: list[str] | None = None,
    *,
    executor_factory: Callable[..., Executor] | None = None,
) -> int:
    """Initialise rclpy, build the node, spin until SIGINT, SIGTERM or external shutdown.

    One node: :func:`spin_nodes` with one factory (see there).
    """
    return spin_nodes([factory], args, executor_factory=executor_factory)


class NodeScript(Protocol):
    """A node module's ``main``: ``main(args=None)`` -> the exit code."""

    def __call__(self, args: list[str] | None = None) -> int: ...


def node_script(factory: Callable[[], Node], name: str) -> NodeScript:
    """The ``main`` of a node module: the console script ``name``, which spins the node that
    ``factory`` (its class) builds (:func:`spin_node`) and returns the exit code."""

    def main(args: list[str] | None = None) -> int:
        return spin_node(factory, args)

    main.__doc__ = f"Console script ``{name}``: :func:`mmam_common.ros.node_main.spin_node` of one node."
    return main


def spin_nodes(
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    *,
    executor_factory: Callable[..., Executor] | None = None,
) -> int:
    """Initialise rclpy, build the nodes, spin them on one executor until SIGINT, SIGTERM or
    external shutdown.

    Several factories compose nodes in one process (``mmam_experiments compose``): each stays a
    node of its own (name, parameters, topics), and their callbacks run in one thread, so a
    message between them costs no process switch. The nodes are built in order and torn down
    in reverse order; the process ends when any node shuts the context down.

    Shutdown is bounded (:mod:`mmam_common.ros.shutdown`): rclpy's signal handlers are not
    installed; ours record the signal, and the node spins in ``spin_once`` calls of at most
    ``shutdown.SPIN_POLL_S``, so it notices the signal within one poll period whatever the
    middleware's wait set is doing. Every executor passed in inherits this.

    A :class:`ParameterError` (or ValueError) while building the node, and ROS arguments
    that rcl cannot parse (``--ros-args -p`` without a rule), are printed as one clear
    ``error:`` line, exit code 2, no traceback.

    Parameters
    ----------
    factories : sequence of callable
        Each builds one node (called after ``rclpy.init``, in order).
    args : list of str, optional
        Command-line arguments (``--ros-args ...``); None = ``sys.argv``.
    executor_factory : callable, optional
        Executor class (called with ``context=``); default
        :func:`mmam_common.ros.executors.make_executor` (the events executor unless
        ``MMAM_EXECUTOR=single``).

    Returns
    -------
    int
        Process exit code: 0 after a clean shutdown (SIGINT, SIGTERM, or the node ending
        itself), 2 on bad parameters or arguments; ``shutdown.EXIT_FORCED`` comes from the
        deadline guard when the teardown hangs.
    """
    if not factories:
        raise ValueError("spin_nodes: no node to spin")
    # Until the node spins, a signal interrupts at once (a constructor may take seconds on a
    # loaded machine); from then on it is polled between callbacks.
    request = shutdown.install(raise_interrupt=True)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:  # rclpy's RCLError: rcl_init refused the arguments
        print(f"error: bad ROS arguments: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 0
    nodes: list[Node] = []
    executor = None
    code = 0
    spinning = False
    started_wall = time.monotonic()
    try:
        for factory in factories:
            nodes.append(factory())
        context = nodes[0].context
        executor = (executor_factory or make_executor)(context=context)
        for node in nodes:
            executor.add_node(node)
        settle_garbage_collector()
        request.raise_interrupt = False
        spinning = True
        while not request.requested and context.ok():
            executor.spin_once(timeout_sec=shutdown.SPIN_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        if request.requested and not spinning:
            # A signal during the constructor raises KeyboardInterrupt wherever the
            # constructor is; inside an extension module's import Python turns it into
            # ImportError ("initialization failed"). Once shutdown was asked for, whatever
            # the constructor raised is that interrupt: a clean end.
            pass
        elif isinstance(exc, (ParameterError, ValueError)):
            print(f"error: {exc}", file=sys.stderr)
            code = 2
        elif isinstance(exc, RuntimeError) and nodes and not nodes[0].context.ok():
            # rclpy's RCLError "the given context is not valid": the node shut its own
            # context down (e.g. the plant's exit_on_stop) while the executor was building its
            # wait set. That is a normal end.
            pass
        else:
            raise
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        if spinning:
            wall = time.monotonic() - started_wall
            cpu = time.process_time()
            # One line per process for the run tools' CPU report (run_graph --wall-clock).
            print(f"{CPU_REPORT_PREFIX} {cpu:.3f} s in {wall:.3f} s ({100 * cpu / max(wall, 1e-9):.1f} %)",
                  file=sys.stderr, flush=True)
    return code
