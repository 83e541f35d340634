"""The constraint events of a run in both closed loops, for the agreement checks of the fast loop.

Pure module (no rclpy). An *event* is a change of the plant's constraint state (an end-stop
impact or release, the chain drive closing or opening its play, the slide sticking or breaking
away), logged as ``(step, sub-step, code)``: the plant step ``k`` (from 0), the sub-steps of it
done when it happened, and the state after it as one number ``(stop + 1) * 6 + (contact + 1) * 2
+ stuck``. :func:`reference_events` runs :func:`mmam_experiments.closed_loop.run_case` with an
:class:`EventLog` plant, :func:`fast_events` the compiled loop, which logs the same
(``fast_kernel.run_steps``, its plant step); equal lists mean the same events at the same sub-steps.
"""

from __future__ import annotations

from typing import Any

import mmam_experiments.fast_kernel as fast_kernel
import mmam_experiments.fast_loop as fast_loop
from mmam_experiments.case import ImpulseCase
from mmam_experiments.closed_loop import CaseRun, run_case
from mmam_plant_sim.simulator import PlantSimulator

__all__ = ["EventLog", "fast_events", "reference_events"]

Event = tuple[int, int, int]


class EventLog(PlantSimulator):
    """``PlantSimulator`` that logs every change of its constraint state (module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.events: list[Event] = []
        self._k = -1
        self._done = 0
        self._released = self._code()

    def _code(self) -> int:
        return (self._c.stop + 1) * 6 + (self._c.contact + 1) * 2 + int(bool(self._c.stuck))

    def step(self, period_s: float, coil_voltage: float, base_voltage: float, external_force: float = 0.0) -> Any:
        self._k += 1
        self._done = 0
        return super().step(period_s, coil_voltage, base_voltage, external_force)

    def _release_constraints(self) -> None:
        before = self._code()
        super()._release_constraints()
        self._released = self._code()
        if self._released != before:
            self.events.append((self._k, self._done, self._released))

    def _substeps(self, h: float, m: int) -> int:
        taken = super()._substeps(h, m)
        code = self._code()
        if code != self._released:
            self.events.append((self._k, self._done + taken, code))
        self._done += taken
        return taken


def reference_events(case: ImpulseCase, **kwargs: Any) -> tuple[CaseRun, list[Event]]:
    """``run_case(case, **kwargs)`` and its events."""
    made: list[EventLog] = []

    def plant(*args: Any, **plant_kwargs: Any) -> EventLog:
        made.append(EventLog(*args, **plant_kwargs))
        return made[-1]

    run = run_case(case, plant_class=plant, **kwargs)
    return run, made[0].events


def fast_events(case: ImpulseCase, *, mpc_budget_iterations: int | None = fast_loop.SWEEP_MPC_ITERATIONS
                ) -> tuple[CaseRun, list[Event]]:
    """The fast loop's run of ``case`` and its events (:class:`fast_loop.FastLoopUnsupported` if
    the case is outside the compiled path)."""
    prepared = fast_loop._prepare(case, None, (), mpc_budget_iterations)
    status, rec = fast_loop._execute(prepared)
    if status != fast_kernel.DONE or prepared.events is None:
        raise fast_loop.FastLoopUnsupported("the kernel stopped before the end of the run")
    if len(prepared.events) >= fast_loop.EVENT_CAPACITY:
        raise fast_loop.FastLoopUnsupported(f"more than {fast_loop.EVENT_CAPACITY} events")
    return fast_loop._case_run(case, prepared, rec), [(int(k), int(s), int(c)) for k, s, c in prepared.events]
