"""Stepping logic of the plant node, without rclpy: time, commands, force pulses, counts.

The plant node (``plant_node.py``) only wires topics and timers to a :class:`PlantStepper`,
which owns the simulator, the step clock ``t_k = k T`` (integer nanoseconds), the command
held for the next step, the pending tip-force pulses and the counters reported on
``/diagnostics``. See docs/architecture.md "Time and lockstep" and docs/interfaces.md.

Modes
-----
``lockstep``
    Step ``k`` is integrated only when the command stamped ``t_k`` arrives
    (:meth:`PlantStepper.on_lockstep_command`).
``free_run``
    Every executor turn integrates one period with the latest command
    (:meth:`PlantStepper.hold_command` + :meth:`PlantStepper.advance`).
``wall_clock``
    As ``free_run``, but on a wall timer; the node stamps with its clock.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any, Protocol

from mmam_common.rig.time_rule import StampRule, TimeVerdict
from mmam_common.rig.validation import ParameterError, check_number
from mmam_plant_sim.errors import PlantError

__all__ = [
    "CLOCKS",
    "DIAGNOSTICS_PERIOD_NS",
    "MAX_EXTERNAL_FORCE_N",
    "MAX_FORCE_DURATION_S",
    "MAX_PENDING_PULSES",
    "MAX_COMMAND_V",
    "Verdict",
    "Simulator",
    "StepperCounts",
    "ForcePulse",
    "ForceSchedule",
    "make_pulse",
    "check_period",
    "PlantStepper",
    "StampVerdict",
    "StampFilter",
]

CLOCKS = ("lockstep", "free_run", "wall_clock")
"""How the plant keeps time: the values of its ``mode`` parameter (docs/interfaces.md, "The plant's clocks")."""

DIAGNOSTICS_PERIOD_NS = 1_000_000_000
"""Diagnostics are published once per second of simulated time."""

MAX_EXTERNAL_FORCE_N = 1.0e4
"""Largest accepted |force| of an ExternalForce request [N]. A force held at the tip yields the beam at
about sigma_y I / (L c) = 23 N (sigma_y = 270 MPa, c = h/2; docs/reliability.md "Overflow
limits"); a 0.05 N s strike is 25 N over 2 ms. 1e4 N is 400 times that and keeps every per-step sum of pulses finite."""

MAX_FORCE_DURATION_S = 1.0e6
"""Longest accepted pulse [s]: the longest run ``stop_after_s`` allows. Keeps ``duration * 1e9``
an integer number of nanoseconds (1e300 s overflowed)."""

MAX_PENDING_PULSES = 1000
"""Pulses held at once; a request beyond is rejected and counted (a burst cannot grow the
per-step sum without bound)."""

MAX_COMMAND_V = 1.0e3
"""Largest accepted |command| [V]: 100 times the +/-10 V amplifiers (Section 3.2). Beyond it a
command is not a voltage anyone meant (rejected as ``out_of_range``); below it the
amplifier model saturates it."""


class Verdict(enum.Enum):
    """What the stepper did with one command message."""

    ACCEPTED = "accepted"
    """Finite and, in lockstep, stamped ``t_k``: used for the step from ``t_k``."""
    NON_FINITE = "non_finite"
    """A NaN/inf voltage: rejected, the last valid command is held instead."""
    OUT_OF_RANGE = "out_of_range"
    """A voltage beyond :data:`MAX_COMMAND_V`: rejected as NON_FINITE is."""
    STALE = "stale"
    """Lockstep only: stamped before ``t_k`` (a duplicate or late answer): ignored."""
    FUTURE = "future"
    """Lockstep only: stamped after ``t_k``, which no correct controller can do: an error."""
    STOPPED = "stopped"
    """Arrived after ``stop_after_s`` was reached: ignored."""


class Simulator(Protocol):
    """What :class:`PlantStepper` needs of ``mmam_plant_sim.simulator.PlantSimulator``."""

    def step(
        self, period_s: float, coil_voltage: float, base_voltage: float, external_force: float = 0.0
    ) -> Any: ...

    def outputs(self) -> Any: ...


@dataclasses.dataclass
class StepperCounts:
    """Counters of one plant run (all since start).

    Attributes
    ----------
    steps : int
        Periods integrated.
    rejected : dict[str, int]
        Rejected command messages by reason (``non_finite``, ``stale``, ``future``,
        ``stopped``).
    rejected_forces : int
        External-force requests rejected (non-finite force, negative or non-finite duration).
    late_forces : int
        Force requests whose pulse had already begun when they arrived (only the remainder
        of the pulse is applied).
    republished : int
        Times the current step's messages were sent again after a lockstep timeout.
    stroke_at_stop_s : float
        Simulated time the proof mass spent on an end stop [s].
    base_stuck_s : float
        Simulated time the slide was held by stiction [s].
    """

    steps: int = 0
    rejected: dict[str, int] = dataclasses.field(
        default_factory=lambda: {v.value: 0 for v in Verdict if v is not Verdict.ACCEPTED}
    )
    rejected_forces: int = 0
    late_forces: int = 0
    republished: int = 0
    stroke_at_stop_s: float = 0.0
    base_stuck_s: float = 0.0

    def as_key_values(self) -> list[tuple[str, str]]:
        """``(key, value)`` text pairs for a diagnostic_msgs/DiagnosticStatus."""
        pairs = [("steps", str(self.steps))]
        pairs += [(f"rejected_commands_{k}", str(n)) for k, n in self.rejected.items()]
        pairs += [
            ("rejected_force_requests", str(self.rejected_forces)),
            ("late_force_requests", str(self.late_forces)),
            ("lockstep_republished", str(self.republished)),
            ("stroke_at_stop_time_s", f"{self.stroke_at_stop_s:.6f}"),
            ("base_stuck_time_s", f"{self.base_stuck_s:.6f}"),
        ]
        return pairs


@dataclasses.dataclass(frozen=True)
class ForcePulse:
    """A rectangular tip-force pulse ``force`` [N] on ``[start_ns, end_ns)``."""

    start_ns: int
    end_ns: int
    force: float


class ForceSchedule:
    """Pending tip-force pulses, turned into one zero-order-hold force per step.

    The force held over a step ``[t0, t1)`` is the pulses' mean over that step,
    ``sum_i F_i |[t0, t1) & [a_i, b_i)| / (t1 - t0)``, so that the impulse ``F d`` of every
    pulse reaches the plant exactly whatever its alignment with the 2 ms grid (a short
    steel-ball strike is an impulse, Section 6).
    """

    def __init__(self) -> None:
        self._pulses: list[ForcePulse] = []

    @property
    def pending(self) -> tuple[ForcePulse, ...]:
        """The pulses not yet fully applied."""
        return tuple(self._pulses)

    def add(self, pulse: ForcePulse) -> None:
        """Schedule a pulse (``end_ns > start_ns``)."""
        if pulse.end_ns <= pulse.start_ns:
            raise PlantError(f"force pulse: end {pulse.end_ns} ns is not after start {pulse.start_ns} ns")
        self._pulses.append(pulse)

    def mean_force(self, t0_ns: int, t1_ns: int) -> float:
        """Mean force over ``[t0_ns, t1_ns)`` [N]; drops pulses that end by ``t1_ns``.

        Parameters
        ----------
        t0_ns, t1_ns : int
            The step, ``t1_ns > t0_ns`` [ns].
        """
        if t1_ns <= t0_ns:
            raise PlantError(f"step [{t0_ns}, {t1_ns}) ns is empty")
        total = 0.0
        for pulse in self._pulses:
            overlap = min(t1_ns, pulse.end_ns) - max(t0_ns, pulse.start_ns)
            if overlap > 0:
                total += pulse.force * overlap
        self._pulses = [p for p in self._pulses if p.end_ns > t1_ns]
        return total / (t1_ns - t0_ns)


def make_pulse(start_ns: int, duration_s: float, force: float, period_ns: int) -> ForcePulse:
    """Build the pulse of an ExternalForce request (duration 0: one control period).

    Parameters
    ----------
    start_ns : int
        Pulse start (the request's header stamp) [ns].
    duration_s : float
        Pulse length [s], >= 0; 0 means one period.
    force : float
        Force during the pulse [N].
    period_ns : int
        Control period [ns].

    Raises
    ------
    ValueError
        On a force beyond +/-:data:`MAX_EXTERNAL_FORCE_N` or non-finite, or a duration
        negative, non-finite or beyond :data:`MAX_FORCE_DURATION_S`.
    """
    check_number("external force: force", force, minimum=-MAX_EXTERNAL_FORCE_N, maximum=MAX_EXTERNAL_FORCE_N,
                 unit="N", error=PlantError)
    check_number("external force: duration", duration_s, minimum=0.0, maximum=MAX_FORCE_DURATION_S, unit="s",
                 error=PlantError)
    duration_ns = int(round(duration_s * 1e9)) or period_ns
    return ForcePulse(start_ns=int(start_ns), end_ns=int(start_ns) + duration_ns, force=float(force))


def check_period(period_s: float) -> int:
    """The control period in integer nanoseconds; ParameterError if it is not a whole ns.

    Raises
    ------
    ParameterError
        Naming ``period_s``.
    """
    period_ns = int(round(period_s * 1e9))
    if period_ns <= 0 or abs(period_ns - period_s * 1e9) > 1e-3:
        raise ParameterError(f"period_s: {period_s!r} s must be a positive whole number of nanoseconds")
    return period_ns


class PlantStepper:
    """Advance a simulator on the 2 ms grid from commands, pulses and a stop time.

    Parameters
    ----------
    simulator : Simulator
        The physics (``PlantSimulator``); stepped with a zero-order hold over each period.
    period_ns : int
        Control period T [ns] (2 ms in the paper, Section 4).
    stop_after_ns : int
        Simulated time at which stepping stops; 0 = never [ns].
    start_ns : int
        ``t_0`` [ns].
    """

    def __init__(
        self, simulator: Simulator, period_ns: int, stop_after_ns: int = 0, start_ns: int = 0
    ) -> None:
        if period_ns <= 0:
            raise PlantError(f"period_ns: {period_ns} must be > 0")
        if stop_after_ns < 0:
            raise PlantError(f"stop_after_ns: {stop_after_ns} must be >= 0")
        self.simulator = simulator
        self.period_ns = int(period_ns)
        self.stop_after_ns = int(stop_after_ns)
        self.t_ns = int(start_ns)
        self.k = 0
        self.coil_voltage = 0.0
        self.base_voltage = 0.0
        self.forces = ForceSchedule()
        self.counts = StepperCounts()
        self._next_diagnostics_ns = self.t_ns

    @property
    def stopped(self) -> bool:
        """Whether ``stop_after_s`` has been reached (no further step is integrated)."""
        return self.stop_after_ns > 0 and self.t_ns >= self.stop_after_ns

    def outputs(self) -> Any:
        """The simulator's outputs at ``t_k``."""
        return self.simulator.outputs()

    def hold_command(self, coil_voltage: float, base_voltage: float) -> Verdict:
        """Keep a command for the next steps (free_run, wall_clock); NON_FINITE or OUT_OF_RANGE
        rejects it (the last valid command is held)."""
        if not (math.isfinite(coil_voltage) and math.isfinite(base_voltage)):
            self.counts.rejected[Verdict.NON_FINITE.value] += 1
            return Verdict.NON_FINITE
        if abs(coil_voltage) > MAX_COMMAND_V or abs(base_voltage) > MAX_COMMAND_V:
            self.counts.rejected[Verdict.OUT_OF_RANGE.value] += 1
            return Verdict.OUT_OF_RANGE
        self.coil_voltage = float(coil_voltage)
        self.base_voltage = float(base_voltage)
        return Verdict.ACCEPTED

    def on_lockstep_command(self, stamp_ns: int, coil_voltage: float, base_voltage: float) -> Verdict:
        """Handle a command in lockstep; integrate ``[t_k, t_{k+1})`` if it is stamped ``t_k``.

        A non-finite command stamped ``t_k`` is rejected but still releases the step, with
        the last valid command held (the controller has answered; stalling would stop the
        graph for good).

        Returns
        -------
        Verdict
            ACCEPTED or NON_FINITE when the plant advanced one step; STALE, FUTURE or
            STOPPED when it did not.
        """
        if self.stopped:
            self.counts.rejected[Verdict.STOPPED.value] += 1
            return Verdict.STOPPED
        if stamp_ns < self.t_ns:
            self.counts.rejected[Verdict.STALE.value] += 1
            return Verdict.STALE
        if stamp_ns > self.t_ns:
            self.counts.rejected[Verdict.FUTURE.value] += 1
            return Verdict.FUTURE
        verdict = self.hold_command(coil_voltage, base_voltage)
        self.advance()
        return verdict

    def add_force(self, start_ns: int, duration_s: float, force: float) -> bool:
        """Schedule an ExternalForce request; returns False (and counts) if rejected.

        A request whose pulse began before ``t_k`` is counted as late; the part of the
        pulse from ``t_k`` on is still applied.
        """
        try:
            pulse = make_pulse(start_ns, duration_s, force, self.period_ns)
        except ValueError:
            self.counts.rejected_forces += 1
            return False
        if len(self.forces.pending) >= MAX_PENDING_PULSES:
            self.counts.rejected_forces += 1
            return False
        if pulse.start_ns < self.t_ns:
            self.counts.late_forces += 1
        if pulse.end_ns > self.t_ns:
            self.forces.add(pulse)
        return True

    def advance(self) -> Any:
        """Integrate one period with the held command and the scheduled force.

        Returns
        -------
        PlantOutputs
            The state at the new ``t_k``.
        """
        if self.stopped:
            raise RuntimeError(f"plant stopped at t = {self.t_ns} ns (stop_after_s reached)")
        t1_ns = self.t_ns + self.period_ns
        force = self.forces.mean_force(self.t_ns, t1_ns)
        outputs = self.simulator.step(self.period_ns * 1e-9, self.coil_voltage, self.base_voltage, force)
        self.t_ns = t1_ns
        self.k += 1
        self.counts.steps += 1
        period_s = self.period_ns * 1e-9
        if getattr(outputs, "stroke_at_stop", False):
            self.counts.stroke_at_stop_s += period_s
        if getattr(outputs, "base_stuck", False):
            self.counts.base_stuck_s += period_s
        return outputs

    def diagnostics_due(self) -> bool:
        """True once per second of simulated time (at ``t_0`` first); call once per step."""
        if self.t_ns >= self._next_diagnostics_ns:
            while self._next_diagnostics_ns <= self.t_ns:
                self._next_diagnostics_ns += DIAGNOSTICS_PERIOD_NS
            return True
        return False



class StampVerdict(enum.Enum):
    """How a sensor node treats one truth message (see :class:`StampFilter`)."""

    NEW = "new"
    """Accepted by the time rule (a new step), with finite values: sample it."""
    DUPLICATE = "duplicate"
    """The last stamp again (a lockstep re-publish): re-send, do not sample again."""
    OLD = "old"
    """Rejected by the time rule (before the stream's now, too far ahead, negative): ignored."""
    NON_FINITE = "non_finite"
    """A non-finite value: ignored."""


class StampFilter:
    """Per-stamp bookkeeping of a sensor node fed by ``mmam/truth``: the time rule
    (:class:`mmam_common.rig.time_rule.StampRule`) plus a finiteness check.

    Sensor noise is drawn once per plant step, so that a re-published step (after a
    lockstep timeout) gives the same sample and the run stays deterministic.

    Parameters
    ----------
    period_ns : int
        The plant period [ns] (the time rule's bound is a few of them).

    Attributes
    ----------
    accepted : int
        NEW stamps seen so far.
    rule : StampRule
        Its counts say why stamps were rejected.
    """

    def __init__(self, period_ns: int) -> None:
        self.accepted = 0
        self.rule = StampRule(period_ns)

    @property
    def last_ns(self) -> int | None:
        """The stream's now: the last accepted stamp [ns]."""
        return self.rule.now_ns

    def check(self, t_ns: int, *values: float) -> StampVerdict:
        """Classify a truth message stamped ``t_ns`` carrying ``values``."""
        if not all(math.isfinite(x) for x in values):
            return StampVerdict.NON_FINITE
        verdict = self.rule.check(t_ns)
        if verdict is TimeVerdict.REPEAT:
            return StampVerdict.DUPLICATE
        if not verdict.accepted:
            return StampVerdict.OLD
        self.accepted += 1
        return StampVerdict.NEW
