"""The controller node's per-step rules, pure (no rclpy): which input values are plausible, and
what the step's status says. The ``controller`` node and the loop host's core
(``mmam_loop_host.loop_core``) both call these, so that both give the same commands and the
same status for the same inputs.
"""

from __future__ import annotations

import math

from mmam_common.rig.plausibility import InputLimits
from mmam_controller.controller import ControlStep, EngageGate

__all__ = ["QUANTITIES", "plausible", "step_status", "STATE_OK", "STATE_WAITING", "STATE_WATCHDOG",
           "STATE_INVALID_INPUT"]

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
