"""Wall-clock loop timing of the plant: how late each command came, and which periods had none.

Pure (no rclpy): the plant node calls :meth:`CommandTiming.on_step` when it publishes step k
(stamp ``t_k``) and :meth:`CommandTiming.on_command` for each command, both with the steady
clock; :meth:`CommandTiming.on_advance` when it integrates ``[t_k, t_{k+1})``. docs/benchmarks.md.

Figures (:meth:`CommandTiming.report`):

``latency_ms``
    Steady time from the publication of step k (its truth, which the accelerometer node
    samples, and its LVDT and encoder) to the arrival of the command stamped ``t_k``: the
    whole sensor -> estimator -> controller chain. p50 / p99 / max.
``missed_fraction``
    Periods integrated without the command of their own step (the plant then held an older
    one): the loop was late.
``period_ms``
    Steady time between successive steps (the step timer's regularity).

Everything counts from the loop's start: the step that was current when the first command
arrived. Before it the estimator waits for its first camera frame (bumpless start) and then
answers the backlog; that is start-up, not loop latency (``startup_steps`` says how long).
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

__all__ = ["CommandTiming"]

_KEEP_STEPS = 256
"""Steps whose publication time is kept to match late commands against [steps]."""


class CommandTiming:
    """Latency and missed-period counts of a wall-clock plant (see the module docstring)."""

    def __init__(self) -> None:
        self._published: collections.OrderedDict[int, int] = collections.OrderedDict()
        self._latencies_ns: list[int] = []
        self._periods_ns: list[int] = []
        self._last_step_steady_ns: int | None = None
        self._last_command_stamp_ns: int | None = None
        self.periods = 0
        self.missed = 0
        self.unmatched_commands = 0
        self.loop_start_ns: int | None = None
        """Stamp of the step current when the first command came (None before)."""
        self.startup_steps = 0

    def on_step(self, stamp_ns: int, steady_ns: int) -> None:
        """Step ``stamp_ns`` was published at ``steady_ns``."""
        self._published[stamp_ns] = steady_ns
        while len(self._published) > _KEEP_STEPS:
            self._published.popitem(last=False)
        if self._last_step_steady_ns is not None:
            self._periods_ns.append(steady_ns - self._last_step_steady_ns)
        self._last_step_steady_ns = steady_ns

    def on_command(self, stamp_ns: int, steady_ns: int) -> None:
        """A command stamped ``stamp_ns`` arrived at ``steady_ns``."""
        if self.loop_start_ns is None:
            self.loop_start_ns = next(reversed(self._published)) if self._published else stamp_ns
        if stamp_ns < self.loop_start_ns:
            return  # the start-up backlog
        published = self._published.get(stamp_ns)
        if published is None:
            self.unmatched_commands += 1
            return
        self._latencies_ns.append(steady_ns - published)
        if self._last_command_stamp_ns is None or stamp_ns > self._last_command_stamp_ns:
            self._last_command_stamp_ns = stamp_ns

    def on_advance(self, stamp_ns: int) -> None:
        """The period from ``stamp_ns`` is being integrated with the command held now."""
        if self.loop_start_ns is None or stamp_ns < self.loop_start_ns:
            self.startup_steps += 1
            return
        self.periods += 1
        if self._last_command_stamp_ns != stamp_ns:
            self.missed += 1

    @staticmethod
    def _quantiles_ms(values_ns: list[int]) -> dict[str, float]:
        if not values_ns:
            return {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
        arr = np.asarray(values_ns, dtype=float) * 1e-6
        return {"p50": float(np.quantile(arr, 0.5)), "p99": float(np.quantile(arr, 0.99)),
                "max": float(arr.max()), "n": int(arr.size)}

    def report(self) -> dict[str, Any]:
        """``{"latency_ms", "period_ms", "periods", "missed", "missed_fraction", "unmatched_commands",
        "startup_steps"}``."""
        return {
            "latency_ms": self._quantiles_ms(self._latencies_ns),
            "period_ms": self._quantiles_ms(self._periods_ns),
            "periods": self.periods,
            "missed": self.missed,
            "missed_fraction": self.missed / self.periods if self.periods else float("nan"),
            "unmatched_commands": self.unmatched_commands,
            "startup_steps": self.startup_steps,
        }
