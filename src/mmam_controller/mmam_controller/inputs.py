"""Input bookkeeping of the controller: lockstep assembly and the steady-clock watchdog.

Pure (no rclpy). Times are integer nanoseconds passed in explicitly: ``stamp_ns`` is the
message header stamp (sim or plant time), ``steady_ns`` the caller's monotonic clock (a
watchdog must not depend on the simulated clock, which stops when the loop stalls).

* :class:`LockstepInputs` (sim-time lockstep, docs/architecture.md "Time and lockstep"):
  collects the estimate, LVDT and encoder by stamp; a step is *ready* once all three for
  ``t_k`` are in. If the step started (first input for ``t_k`` arrived) more than
  ``timeout`` ago and some input is still missing, the watchdog trips: the step is answered
  with a zero command, and while the same inputs stay missing every later step is answered
  with zero as soon as the live inputs are in (no new wait). The trip clears when a missing
  input arrives again (even late, for a step already answered) or a complete step arrives.
* :class:`FreshnessWatchdog` (wall-clock mode): an input is stale once nothing arrived for
  more than ``timeout``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

__all__ = ["INPUT_KINDS", "StepDecision", "LockstepInputs", "FreshnessWatchdog"]

INPUT_KINDS = ("estimate", "lvdt", "encoder")
"""The controller's three inputs."""


def _check_timeout(timeout_ns: int) -> int:
    if isinstance(timeout_ns, bool) or not isinstance(timeout_ns, int) or timeout_ns <= 0:
        raise ValueError(f"input_timeout: must be a positive integer of nanoseconds, got {timeout_ns!r}")
    return timeout_ns


@dataclasses.dataclass(frozen=True)
class StepDecision:
    """What to do for the plant step stamped ``stamp_ns``.

    Attributes
    ----------
    stamp_ns : int
    compute : bool
        True: all inputs are in ``values``, run the controller. False: command zero.
    values : dict
        ``{kind: value}`` received for this stamp.
    missing : tuple of str
        Inputs missing (watchdog decisions only).
    reason : str
        Empty for compute decisions.
    """

    stamp_ns: int
    compute: bool
    values: dict[str, Any]
    missing: tuple[str, ...] = ()
    reason: str = ""


class LockstepInputs:
    """Assemble inputs by stamp and trip on steps that stay incomplete (module docstring).

    Parameters
    ----------
    timeout_ns : int
        Steady-clock time a step may stay incomplete [ns].
    kinds : sequence of str
    """

    def __init__(self, timeout_ns: int, kinds: Sequence[str] = INPUT_KINDS) -> None:
        self.timeout_ns = _check_timeout(timeout_ns)
        self.kinds = tuple(kinds)
        self._pending: dict[int, dict[str, Any]] = {}
        self._started: dict[int, int] = {}
        self._done_stamp: int | None = None
        self._missing: frozenset[str] | None = None
        self.late_inputs = 0

    @property
    def tripped(self) -> bool:
        """Whether the watchdog is active (some input missing)."""
        return self._missing is not None

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(sorted(self._missing)) if self._missing else ()

    def _finish(self, stamp_ns: int) -> dict[str, Any]:
        values = self._pending.pop(stamp_ns, {})
        self._started.pop(stamp_ns, None)
        for older in [s for s in self._pending if s < stamp_ns]:
            del self._pending[older]
            del self._started[older]
        self._done_stamp = stamp_ns
        return values

    def _reason(self, missing: Sequence[str], stamp_ns: int) -> str:
        return (
            f"no {', '.join(missing)} for step t={stamp_ns / 1e9:.3f} s within "
            f"{self.timeout_ns / 1e9:g} s (steady clock); commands zeroed"
        )

    def add(self, kind: str, stamp_ns: int, value: Any, steady_ns: int) -> StepDecision | None:
        """Record one input; return a decision when a step can be answered now."""
        if kind not in self.kinds:
            raise ValueError(f"input kind {kind!r} is not one of {', '.join(self.kinds)}")
        if self._done_stamp is not None and stamp_ns <= self._done_stamp:
            self.late_inputs += 1
            if self._missing is not None and kind in self._missing:
                # A missing input is alive again (late for this step): wait for it normally
                # from the next step on.
                remaining = self._missing - {kind}
                self._missing = remaining or None
            return None
        entry = self._pending.setdefault(stamp_ns, {})
        self._started.setdefault(stamp_ns, steady_ns)
        entry[kind] = value
        if all(k in entry for k in self.kinds):
            self._missing = None
            return StepDecision(stamp_ns, True, self._finish(stamp_ns))
        if self._missing is not None:
            live = set(self.kinds) - self._missing
            if live <= set(entry):
                missing = tuple(sorted(self._missing))
                return StepDecision(
                    stamp_ns, False, self._finish(stamp_ns), missing, self._reason(missing, stamp_ns)
                )
        return None

    def resync(self, kind: str, stamp_ns: int) -> None:
        """The time rule re-synchronised the ``kind`` stream to ``stamp_ns``
        (:mod:`mmam_common.rig.time_rule`): forget its inputs stamped after it, and start again
        if it went back to or before the last decided step (a restarted plant)."""
        for stamp in [s for s in self._pending if s > stamp_ns]:
            self._pending[stamp].pop(kind, None)
            if not self._pending[stamp]:
                del self._pending[stamp]
                del self._started[stamp]
        if self._done_stamp is not None and stamp_ns <= self._done_stamp:
            self._done_stamp = None

    def poll(self, steady_ns: int) -> StepDecision | None:
        """Watchdog check; returns a zero-command decision when the step in progress timed out.

        The candidates are the pending steps with the most inputs (so that one input of a stray
        stamp, the only one of its step, is never taken for the plant's step). The watchdog
        trips when the oldest candidate has waited longer than the timeout, and answers the
        newest: in lockstep there is one candidate, the plant's step; against a wall-clock
        plant, which goes on stepping, new steps keep arriving and the oldest one's age is what
        tells that an input went silent.
        """
        if not self._pending:
            return None
        most = max(len(entry) for entry in self._pending.values())
        candidates = [s for s, entry in self._pending.items() if len(entry) == most]
        if steady_ns - min(self._started[s] for s in candidates) <= self.timeout_ns:
            return None
        stamp_ns = max(candidates)
        entry = self._pending[stamp_ns]
        missing = tuple(k for k in self.kinds if k not in entry)
        self._missing = frozenset(missing)
        return StepDecision(stamp_ns, False, self._finish(stamp_ns), missing, self._reason(missing, stamp_ns))


class FreshnessWatchdog:
    """Wall-clock watchdog: an input is stale when silent for more than ``timeout_ns``.

    Parameters
    ----------
    timeout_ns : int
    start_ns : int
        Steady time at start; inputs that never arrived count from here.
    kinds : sequence of str
    """

    def __init__(self, timeout_ns: int, start_ns: int, kinds: Sequence[str] = INPUT_KINDS) -> None:
        self.timeout_ns = _check_timeout(timeout_ns)
        self.kinds = tuple(kinds)
        self._last = {k: int(start_ns) for k in self.kinds}

    def feed(self, kind: str, steady_ns: int) -> None:
        """An input of ``kind`` arrived at ``steady_ns``."""
        if kind not in self._last:
            raise ValueError(f"input kind {kind!r} is not one of {', '.join(self.kinds)}")
        self._last[kind] = max(self._last[kind], int(steady_ns))

    def stale(self, steady_ns: int) -> tuple[str, ...]:
        """Inputs silent for more than the timeout at ``steady_ns``."""
        return tuple(k for k in self.kinds if steady_ns - self._last[k] > self.timeout_ns)

    def reason(self, steady_ns: int) -> str:
        """Status text for the stale inputs ('' when none)."""
        stale = self.stale(steady_ns)
        if not stale:
            return ""
        return f"no {', '.join(stale)} for more than {self.timeout_ns / 1e9:g} s (steady clock); commands zeroed"
