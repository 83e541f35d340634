"""The controller node's per-step rules, pure (no rclpy): which input values are plausible, and
what the step's status says. The ``controller`` node and the loop host's core
(``mmam_loop_host.loop_core``) both call these, so that both give the same commands and the
same status for the same inputs.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from mmam_common.rig.params import RigParameters
from mmam_common.rig.plausibility import FRAMES, InputLimits
from mmam_controller.controller import ControlStep, EngageGate, LqrController, Measurement
from mmam_controller.node_params import design_from_values
from mmam_controller.reference import SetpointError, SetpointSchedule, check_setpoint

__all__ = ["QUANTITIES", "plausible", "step_status", "STATE_OK", "STATE_WAITING", "STATE_WATCHDOG",
           "STATE_INVALID_INPUT", "ControllerOutput", "ControllerSteps"]

# mmam_msgs/ControllerStatus states (the message constants; a pure module cannot import them:
# test_step_rules.py checks they agree).
STATE_OK = 0
STATE_WAITING = 1
STATE_WATCHDOG = 2
STATE_INVALID_INPUT = 3

QUANTITIES = {"estimate": ("position", "velocity"), "lvdt": ("stroke",), "encoder": ("slide",)}
"""The limits (:class:`~mmam_common.rig.plausibility.InputLimits` fields) of each input's values."""


def plausible(limits: InputLimits, kind: str, value: tuple[float, ...]) -> tuple[tuple[float, ...], str]:
    """``value`` of input ``kind`` with every finite entry beyond its limit replaced by NaN (which
    the core ignores), and the reason ('' if none). Non-finite entries are left to the core's own
    count; an estimate's variance (third entry) must be finite and >= 0."""
    out = list(value)
    reasons = []
    for i, quantity in enumerate(QUANTITIES[kind]):
        reason = limits.check(quantity, value[i])
        if reason and math.isfinite(value[i]):
            out[i] = math.nan
            reasons.append(reason)
    if kind == "estimate" and not (math.isfinite(value[2]) and value[2] >= 0):
        out[2] = math.nan
    return tuple(out), (f"{kind}: {'; '.join(reasons)}" if reasons else "")


def step_status(step: ControlStep, inputs: tuple[float, float, float, float], p_yy: float, engaged: bool,
                gate: EngageGate, invalid: list[str], notices: list[str]) -> tuple[int, str]:
    """The status (state, reason) of a computed step.

    Parameters
    ----------
    step : ControlStep
    inputs : tuple
        ``(y, y_dot, stroke, X)`` as given to the core [m, m/s, m, m].
    p_yy : float
        The estimate's position variance [m^2].
    engaged, gate
        Whether the engage gate let the controller act, and the gate.
    invalid, notices
        Implausible inputs of this step, refused setpoints since the last step.
    """
    if notices:
        return STATE_INVALID_INPUT, f"{'; '.join(notices)} (previous setpoint kept)"
    if invalid:
        return STATE_INVALID_INPUT, f"implausible input ignored: {'; '.join(invalid)}"
    if step.rejected_inputs:
        bad = [name for name, x in zip(("y", "y_dot", "stroke", "X"), inputs) if not math.isfinite(x)]
        return STATE_INVALID_INPUT, f"non-finite input ignored: {', '.join(bad) or 'state estimate'}"
    if not engaged:
        std_mm = 1e3 * math.sqrt(p_yy) if p_yy >= 0 else math.nan
        return STATE_WAITING, (f"waiting for the estimate to converge: position std {std_mm:.3f} mm > "
                               f"engage_position_std {1e3 * gate.threshold_m:.3f} mm")
    return STATE_OK, step.note


class ControllerOutput(NamedTuple):
    """One controller step: what the controller node publishes on ``mmam/command`` and
    ``mmam/controller/status``."""

    stamp_ns: int
    step: ControlStep
    state: int
    reason: str


class ControllerSteps:
    """The controller's step with its design, engage gate, setpoint schedule and status: the part
    of the ``controller`` node that the loop host's core (``mmam_loop_host.loop_core``) runs too.

    Parameters
    ----------
    values : dict
        The validated ``CONTROLLER_PARAMS`` values.
    rig : RigParameters
        The rig the design is made for.
    limits : InputLimits
        The plausibility limits (the setpoint's travel and rate among them).

    Attributes
    ----------
    core : LqrController
        The current design (replaced by :meth:`redesign`).
    steps, redesigns : int
        Steps computed, run-time re-designs.
    rejected_inputs : int
        Input entries the core ignored (non-finite, or implausible and so replaced by NaN).
    rejected_setpoints : int
        Setpoints refused (non-finite, outside the travel, wrong frame, too many pending).
    """

    def __init__(self, values: dict[str, Any], rig: RigParameters, limits: InputLimits) -> None:
        self.values = values
        self.rig = rig
        self.limits = limits
        self.core: LqrController = design_from_values(rig, values)
        self.gate = EngageGate(values["engage_position_std"])
        self.period_s: float = values["period_s"]
        self.setpoints = SetpointSchedule()
        self.rejected_setpoints = 0
        self.rejected_inputs = 0
        self.steps = 0
        self.redesigns = 0
        self._invalid: dict[int, list[str]] = {}
        self._setpoint_notices: list[str] = []

    def redesign(self, proposed: dict[str, Any]) -> LqrController:
        """A run-time change of design parameters; raises ParameterError or DesignError (old gain
        kept) when the design fails. Returns the new core."""
        new_core = design_from_values(self.rig, proposed)
        if new_core.mode == self.core.mode:
            new_core.take_state_from(self.core)
        self.core = new_core
        self.values = dict(proposed)
        self.redesigns += 1
        return new_core

    def setpoint(self, stamp_ns: int, position_m: float, velocity_mps: float, frame_id: str) -> str:
        """A ``mmam/setpoint`` message (end-point position [m] and velocity [m/s] in ``frame_id``);
        '' if taken, else the reason it was refused (counted; the first few go into the next step's
        status)."""
        try:
            if frame_id != FRAMES["truth"]:
                raise SetpointError(f"setpoint refused: frame {frame_id!r} is not {FRAMES['truth']!r}")
            reference = check_setpoint(position_m, velocity_mps, travel_m=self.limits.slide_travel,
                                       max_rate_mps=self.limits.velocity)
            self.setpoints.add(stamp_ns, reference)
        except SetpointError as exc:
            self.rejected_setpoints += 1
            if len(self._setpoint_notices) < 3:  # the first few in the status; all counted
                self._setpoint_notices.append(str(exc))
            return str(exc)
        return ""

    def note_invalid(self, stamp_ns: int, reason: str) -> None:
        """An implausible input of the step stamped ``stamp_ns`` [ns], for that step's status."""
        self._invalid.setdefault(stamp_ns, []).append(reason)

    def compute(self, stamp_ns: int, values: dict[str, Any], invalid: list[str] | None = None) -> ControllerOutput:
        """The step stamped ``stamp_ns`` [ns] from ``values`` (``estimate``: y, y_dot, p_yy;
        ``lvdt``: stroke; ``encoder``: slide) and its status. ``invalid``: the implausible inputs
        of this step (default: those noted for its stamp)."""
        if invalid is None:
            invalid = self._invalid.pop(stamp_ns, [])
        for stamp in [s for s in self._invalid if s < stamp_ns]:
            del self._invalid[stamp]
        y, y_dot, p_yy = values["estimate"]
        (stroke,), (slide,) = values["lvdt"], values["encoder"]
        measurement = Measurement(float(y), float(y_dot), float(stroke), float(slide))
        engaged = self.gate.ready(float(p_yy))
        reference = self.setpoints.at(stamp_ns)  # applied while the gate waits too (``pending`` stays true)
        if engaged:
            step = self.core.update(measurement, self.period_s, reference)
        else:
            step = self.core.observe(measurement, self.period_s)
        self.steps += 1
        self.rejected_inputs += step.rejected_inputs
        notices, self._setpoint_notices = self._setpoint_notices, []
        state, reason = step_status(step, (y, y_dot, stroke, slide), float(p_yy), engaged, self.gate, invalid, notices)
        return ControllerOutput(stamp_ns, step, state, reason)
