"""Bounded shutdown on SIGINT and SIGTERM, for every mmam node and tool.

Why not rclpy's own signal handling: with it, a node spinning in ``rclpy.spin`` sometimes
never woke from ``rcl_wait`` after SIGINT (a ``py-spy`` dump showed the main thread
idle in Fast DDS ``WaitSet::wait`` seconds after the signal; 1 run in 8 of the six-process
graph here). Two things combine there: rclpy's handler wakes a wait set only through the
executor's SIGINT guard condition, and a background job of a non-interactive shell (how
``scripts/run_graph.sh`` starts the nodes) inherits SIGINT *ignored*, so Python's own
``KeyboardInterrupt`` is never raised either. Whatever the race inside rclpy, the fix here does
not depend on it:

* our own Python handlers for SIGINT and SIGTERM (they replace an inherited SIG_IGN) only
  record the request (:class:`ShutdownRequest`);
* nodes spin in a loop of ``spin_once(timeout_sec=SPIN_POLL_S)`` (``node_main.spin_node``), so
  the main thread returns to Python, runs the handler and sees the request within one poll
  period whatever state the wait set is in;
* a deadline guard: if the process has not exited :data:`SHUTDOWN_DEADLINE_S` after the first
  signal (a teardown stuck in the middleware, a callback that never returns), it prints an
  ``error:`` line naming the deadline and exits with :data:`EXIT_FORCED`. The guard is a
  safety net and is loud about it: ``scripts/stress_shutdown.sh`` counts a forced exit as a
  failure, so the graceful path is what the tests prove.

Tools (``impulse_experiment``, ``ensemble``, the bag tools) call :func:`install` with
``raise_interrupt=True``: the signal becomes a ``KeyboardInterrupt`` at the next Python
bytecode, so ``finally`` blocks close bags and pools, under the same deadline.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType

__all__ = ["EXIT_FORCED", "SHUTDOWN_DEADLINE_S", "SPIN_POLL_S", "ShutdownRequest", "install", "on_forced_exit"]

SPIN_POLL_S = 0.05
"""Longest time the main thread stays inside one ``spin_once`` [s]: the worst-case delay
between a signal and the node noticing it (plus the callback running at that moment)."""

SHUTDOWN_DEADLINE_S = 1.6
"""Steady time from the first SIGINT/SIGTERM to a forced exit [s]. Every node and
tool to exit within 2 s; a graceful exit measured here takes 0.05-0.4 s (poll period, node
teardown, recorder flush), so 1.6 s leaves the forced exit itself inside the 2 s bound."""

EXIT_FORCED = 3
"""Exit code of a process that did not finish its teardown before the deadline."""


class ShutdownRequest:
    """Whether (and by which signal) shutdown was requested; see the module docstring.

    Attributes
    ----------
    signum : int or None
        The first signal received, None before any.
    """

    def __init__(self, deadline_s: float = SHUTDOWN_DEADLINE_S, raise_interrupt: bool = False) -> None:
        self.signum: int | None = None
        self.raise_interrupt = raise_interrupt
        """Whether the handler raises ``KeyboardInterrupt`` (tools; a node while it is being
        built, so that a slow constructor does not outlive the deadline)."""
        self.deadline_s = float(deadline_s)
        self._guard: threading.Timer | None = None

    @property
    def requested(self) -> bool:
        """True once SIGINT or SIGTERM arrived (or :meth:`request` was called)."""
        return self.signum is not None

    def request(self, signum: int = signal.SIGINT) -> None:
        """Record a shutdown request and arm the deadline guard (idempotent)."""
        if self.signum is not None:
            return
        self.signum = signum
        self._guard = threading.Timer(self.deadline_s, _force_exit, args=(signum, self.deadline_s))
        self._guard.daemon = True
        self._guard.start()


_FORCED_EXIT_HOOKS: dict[int, Callable[[], None]] = {}


def on_forced_exit(key: int, hook: Callable[[], None] | None) -> None:
    """Register (or, with ``None``, remove) ``hook``, run just before a forced exit.

    A launcher's children live in sessions of their own and outlive an ``os._exit``: the
    launcher registers a hook that kills them, so a forced exit leaves no orphan nodes. Hooks
    must be quick and must not raise (errors are ignored).
    """
    if hook is None:
        _FORCED_EXIT_HOOKS.pop(key, None)
    else:
        _FORCED_EXIT_HOOKS[key] = hook


def _force_exit(signum: int, deadline_s: float) -> None:
    name = signal.Signals(signum).name
    for hook in list(_FORCED_EXIT_HOOKS.values()):
        try:
            hook()
        except Exception:  # noqa: BLE001 (a failing hook must not stop the exit)
            pass
    try:
        sys.stderr.write(
            f"error: shutdown deadline exceeded: still running {deadline_s} s after "
            f"{name}; forcing exit {EXIT_FORCED}\n"
        )
        sys.stderr.flush()
    finally:
        os._exit(EXIT_FORCED)


def install(*, raise_interrupt: bool = False, deadline_s: float = SHUTDOWN_DEADLINE_S) -> ShutdownRequest:
    """Install the SIGINT and SIGTERM handlers of this module (main thread only).

    Parameters
    ----------
    raise_interrupt : bool
        False: the handler only records the request (a spinning node polls it). True (tools):
        the handler also raises ``KeyboardInterrupt`` in the main thread. The returned
        request's ``raise_interrupt`` may be changed later.
    deadline_s : float
        Steady time from the first signal to the forced exit [s]. A launcher that must first
        stop its children (each within :data:`SHUTDOWN_DEADLINE_S`) passes a longer one.

    Returns
    -------
    ShutdownRequest
        The request object the handlers set.
    """
    request = ShutdownRequest(deadline_s, raise_interrupt)

    def handler(signum: int, _frame: FrameType | None) -> None:
        first = not request.requested
        request.request(signum)
        if request.raise_interrupt and first:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return request
