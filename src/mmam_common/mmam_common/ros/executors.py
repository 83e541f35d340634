"""The one choice of rclpy executor for every node, tool and graph test.

``rclpy.experimental.EventsExecutor`` (C++, in the Jazzy wheels) runs this graph's message
pattern 4-7 times faster than ``SingleThreadedExecutor`` (docs/benchmarks.md); it is the
default. Its ``spin()`` ignores SIGINT here, so nothing calls it: every loop is
``spin_once(timeout_sec=...)`` (``node_main.spin_node``, ``InProcessGraph.spin_until``), which
also lets our own signal handling (:mod:`mmam_common.ros.shutdown`) end it. ``MMAM_EXECUTOR=single``
selects the single-threaded executor (for comparison, or where the events executor fails:
say so in docs/benchmarks.md).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

__all__ = ["EXECUTORS", "DEFAULT_EXECUTOR", "executor_kind", "make_executor"]

EXECUTORS = ("events", "single")
DEFAULT_EXECUTOR = "events"


def executor_kind() -> str:
    """``MMAM_EXECUTOR`` (``events`` or ``single``), default :data:`DEFAULT_EXECUTOR`.

    Raises
    ------
    ValueError
        For any other value (one clear line; ``spin_node`` prints it with exit code 2).
    """
    kind = os.environ.get("MMAM_EXECUTOR", DEFAULT_EXECUTOR).strip() or DEFAULT_EXECUTOR
    if kind not in EXECUTORS:
        raise ValueError(f"MMAM_EXECUTOR: {kind!r} is not one of {', '.join(EXECUTORS)}")
    return kind


def make_executor(context: Context | None = None, kind: str | None = None) -> Any:
    """An executor of ``kind`` (default :func:`executor_kind`) on ``context``."""
    kind = kind or executor_kind()
    if kind not in EXECUTORS:
        raise ValueError(f"executor: {kind!r} is not one of {', '.join(EXECUTORS)}")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        # Its constructor calls faulthandler.enable() on sys.stderr, which fails when stderr is
        # not a file (pytest's capture, a StringIO): give it the process's real stderr.
        saved = sys.stderr
        try:
            try:
                saved.fileno()
            except (AttributeError, OSError, ValueError):
                sys.stderr = sys.__stderr__
            executor: Executor = EventsExecutor(context=context)
        finally:
            sys.stderr = saved
        return executor
    return SingleThreadedExecutor(context=context)
