"""A throttle in front of a logger that costs nothing when it says no. Pure (no rclpy).

rclpy's ``logger.warning(text, throttle_duration_sec=...)`` finds its caller (``inspect``,
source-file look-ups) *before* it checks the throttle: 0.33 ms per suppressed call on this
machine (docs/benchmarks.md, "Composition"), a sixth of the 2 ms period. A stream of bad
samples then costs more in suppressed warnings than in work, and in the wall-clock loop that
cost is latency. :class:`ThrottledLog` decides first, keyed by its caller's code position
(one frame look-up, no source files), and calls the logger only for the lines that are
printed; each printed line says how many of its kind were held back since the last one, so
nothing is hidden.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["ThrottledLog", "LEVELS"]

LEVELS = ("debug", "info", "warning", "error", "fatal")
"""Logger methods :class:`ThrottledLog` calls."""


class ThrottledLog:
    """At most one line per call site every ``period_s`` of steady time.

    Parameters
    ----------
    logger : object
        Has the methods of :data:`LEVELS`, each taking the text (an rclpy logger).
    clock_ns : callable, optional
        Steady time [ns] (default :func:`time.monotonic_ns`; tests pass their own).

    Attributes
    ----------
    suppressed : dict
        Lines held back per call site ``(code object, line)`` since its last printed line.
    """

    def __init__(self, logger: Any, clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._logger = logger
        self._clock_ns = clock_ns
        self._last_ns: dict[tuple[object, int], int] = {}
        self.suppressed: dict[tuple[object, int], int] = {}

    def __call__(self, level: str, text: str, period_s: float = 1.0) -> bool:
        """Log ``text`` at ``level`` unless this call site printed less than ``period_s`` [s]
        ago; True when the line went out.

        Raises
        ------
        ValueError
            ``level`` not one of :data:`LEVELS`, or ``period_s`` not > 0.
        """
        if level not in LEVELS:
            raise ValueError(f"level: {level!r} is not one of {', '.join(LEVELS)}")
        if not period_s > 0:
            raise ValueError(f"period_s: must be > 0, got {period_s!r}")
        caller = sys._getframe(1)
        key = (caller.f_code, caller.f_lineno)
        now = self._clock_ns()
        last = self._last_ns.get(key)
        if last is not None and now - last < period_s * 1e9:
            self.suppressed[key] = self.suppressed.get(key, 0) + 1
            return False
        self._last_ns[key] = now
        held = self.suppressed.pop(key, 0)
        self._emit(level, f"{text} ({held} more from here since the last)" if held else text)
        return True

    def _emit(self, level: str, line: str) -> None:
        # One source line per level: rclpy keys a logger call by its call site and refuses a
        # site that changes severity ("Logger severity cannot be changed between calls").
        if level == "debug":
            self._logger.debug(line)
        elif level == "info":
            self._logger.info(line)
        elif level == "warning":
            self._logger.warning(line)
        elif level == "error":
            self._logger.error(line)
        else:
            self._logger.fatal(line)
