"""The order in which the estimator takes its inputs: by stamp, whatever order they arrive in.

Pure module (no rclpy). The accelerometer and the vision samples reach the estimator from two
publishers; DDS orders each publisher's samples but not the two streams against each other.
:class:`~mmam_estimator.kalman.MultirateKalman` ends in the same state whatever the order (a
late vision sample is fused retroactively), but the estimate it *publishes* at ``t_k`` differs
depending on whether the vision sample exposed at ``t_k`` came in before or after the
accelerometer sample of ``t_k``; the controller acts on that estimate, so a multi-process run
was not repeatable. :class:`StampOrder` removes the race by a rule on stamps:

    The estimate at ``t_k`` takes exactly the vision samples whose exposure ``t_e`` satisfies
    ``t_e + L <= t_k``, where ``L`` is the camera's nominal latency (``vision_latency_s``).

The camera exposes on the grid ``t_e = j N T`` (``vision_every`` = N) and publishes every
exposure, a dropout as ``valid = false`` (``mmam_plant_sim.vision_node``). So the estimator
knows which exposures are due by ``t_k`` and holds the accelerometer sample of ``t_k`` until
they have arrived. It never waits for a sample the camera publishes later than ``t_k``: a sample
exposed at ``t_e`` is published with the plant step ``t_e + L``, before the step ``t_k`` it is
due at, so the rule cannot deadlock the lockstep loop. Should a due sample not come at all (a
dead camera, a latency longer than ``L``), the wait ends after ``wait_timeout_ns`` of steady
time and the filter goes on without it (counted: ``vision_wait_timeouts``); a vision sample
that arrives after its step was released is passed on at once and fused retroactively
(counted: ``vision_late``). After a timeout the camera is taken as silent: due exposures are
skipped without waiting (``vision_skipped``) until a vision sample arrives again. Each of these
breaks repeatability and shows on the estimator's diagnostics.

A sample early for its step (a camera faster than ``L``) is held until its step: still
deterministic. Exposures off the grid are not waited for; they are passed on with the first
accelerometer sample at or after ``t_e + L``.
"""

from __future__ import annotations

import dataclasses

__all__ = ["AccelInput", "VisionInput", "StampOrder", "ORDER_COUNTERS"]


@dataclasses.dataclass(frozen=True)
class AccelInput:
    """An accelerometer sample: stamp [ns] and value (as received; the filter checks it)."""

    t_ns: int
    acceleration: object


@dataclasses.dataclass(frozen=True)
class VisionInput:
    """A vision sample: exposure stamp [ns], position (as received) and validity."""

    t_ns: int
    position: object
    valid: bool


Input = AccelInput | VisionInput

ORDER_COUNTERS = ("vision_wait_timeouts", "vision_skipped", "vision_late", "vision_off_grid", "accel_held")
"""Counters of :class:`StampOrder` (in ``StampOrder.counts``)."""


class StampOrder:
    """Releases accelerometer and vision inputs in stamp order (see the module docstring).

    Parameters
    ----------
    vision_period_ns : int
        Camera period ``N T`` [ns], > 0; exposures are at its multiples.
    vision_latency_ns : int
        Nominal camera latency ``L`` [ns], >= 0.
    wait_timeout_ns : int
        Longest steady time an accelerometer sample waits for a due vision sample [ns], > 0.

    Attributes
    ----------
    counts : dict of str to int
        :data:`ORDER_COUNTERS`.
    """

    def __init__(self, vision_period_ns: int, vision_latency_ns: int, wait_timeout_ns: int) -> None:
        if vision_period_ns <= 0:
            raise ValueError(f"vision_period_ns: {vision_period_ns} must be > 0")
        if vision_latency_ns < 0:
            raise ValueError(f"vision_latency_ns: {vision_latency_ns} must be >= 0")
        if wait_timeout_ns <= 0:
            raise ValueError(f"wait_timeout_ns: {wait_timeout_ns} must be > 0")
        self.period_ns = int(vision_period_ns)
        self.latency_ns = int(vision_latency_ns)
        self.wait_timeout_ns = int(wait_timeout_ns)
        self.counts = dict.fromkeys(ORDER_COUNTERS, 0)
        self._accels: list[AccelInput] = []  # held, increasing stamps
        self._visions: dict[int, VisionInput] = {}  # received, not yet released, by exposure
        self._next_due_ns: int | None = None  # the next grid exposure not yet accounted for
        self._released_ns: int | None = None  # stamp of the last accelerometer sample released
        self._waiting_since_ns: int | None = None  # steady time the head sample began to wait
        self._silent = False  # a due sample timed out and no vision sample came since

    @property
    def held(self) -> int:
        """Accelerometer samples waiting for a vision sample."""
        return len(self._accels)

    def add_accel(self, sample: AccelInput, now_ns: int) -> list[Input]:
        """Take an accelerometer sample; return what may go to the filter now, in order."""
        if self._next_due_ns is None:
            first = int(sample.t_ns)
            self._next_due_ns = -(-first // self.period_ns) * self.period_ns
        if self._accels:
            self.counts["accel_held"] += 1
        self._accels.append(sample)
        return self._release(now_ns)

    def add_vision(self, sample: VisionInput, now_ns: int) -> list[Input]:
        """Take a vision sample; return what may go to the filter now, in order."""
        t_e = int(sample.t_ns)
        self._silent = False
        if self._released_ns is not None and t_e + self.latency_ns <= self._released_ns:
            # Its step was released already (after a wait timeout): pass it on at once.
            self.counts["vision_late"] += 1
            return [sample]
        if t_e % self.period_ns:
            self.counts["vision_off_grid"] += 1
        self._visions[t_e] = sample
        return self._release(now_ns)

    def poll(self, now_ns: int) -> list[Input]:
        """Release what a wait timeout frees (call on a steady timer)."""
        return self._release(now_ns)

    def _release(self, now_ns: int) -> list[Input]:
        out: list[Input] = []
        while self._accels:
            head = self._accels[0]
            due_by = int(head.t_ns) - self.latency_ns
            while self._next_due_ns is not None and self._next_due_ns <= due_by:
                if self._next_due_ns in self._visions:
                    self._next_due_ns += self.period_ns
                    self._waiting_since_ns = None
                    continue
                if self._silent:
                    # Every due exposure up to due_by at once: a sample stamped far ahead (a
                    # corrupt or hostile stamp) must not cost one iteration per camera period.
                    skipped = (due_by - self._next_due_ns) // self.period_ns + 1
                    self.counts["vision_skipped"] += skipped
                    self._next_due_ns += skipped * self.period_ns
                    continue
                if self._waiting_since_ns is None:
                    self._waiting_since_ns = now_ns
                if now_ns - self._waiting_since_ns < self.wait_timeout_ns:
                    return out
                self.counts["vision_wait_timeouts"] += 1
                self._silent = True
                self._next_due_ns += self.period_ns
                self._waiting_since_ns = None
            for t_e in sorted(t for t in self._visions if t <= due_by):
                out.append(self._visions.pop(t_e))
            out.append(self._accels.pop(0))
            self._released_ns = int(head.t_ns)
        return out
