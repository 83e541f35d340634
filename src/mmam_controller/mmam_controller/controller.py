"""The LQR output-feedback controller, one period at a time (Section 6). Pure: numpy only.

Per control period ``k`` (:meth:`LqrController.update`)::
    x(k|k)   = observer correction with z(k) = [y, y_dot, (Y - y), X]
    u(k)     = u_ff - K_x (x(k|k) - x_ref) - K_I x_I(k)         (Eq. 31, Eq. 34)
    u_sat(k) = clip(u(k), -limit, +limit)                        (+/-10 V amplifiers)
    x_I(k+1) = x_I(k) + T (C_y x(k|k) - y_ref)    unless held by the anti-windup rule
    x(k+1|k) = A x(k|k) + B u_sat(k)                             (observer prediction)

``x_ref`` and ``u_ff`` come from the end-point setpoint ``y_ref`` (and its rate) passed to
:meth:`LqrController.update` (:mod:`mmam_controller.reference`, docs/controller.md "Reference
input"); the integral acts on the error, so a step of ``y_ref`` is held with zero steady-state
error. Without a setpoint the reference is 0 and the update is computed exactly as the paper's
regulator (the same operations, bit for bit).

Anti-windup is *conditional integration*: the integral is held whenever a saturated channel
would be driven further into saturation by the integral's increment (``-K_I dx_I`` has the
sign of the violation); it integrates normally otherwise, so it unwinds as soon as the error
changes sign.

:func:`design_plant_for_mode` derives the design model from the plant's exported linear model
(``mmam_plant_sim.model``) for one of the paper's LQR designs; :mod:`mmam_controller.designs`
builds a whole controller for any design.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_common.rig.validation import check_number
from mmam_controller.design import (
    LQR_DESIGNS,
    ControllerGain,
    DesignError,
    DesignPlant,
    design_plant_from_linear_model,
)
from mmam_controller.observer import ObserverGain, StateObserver
from mmam_controller.reference import ZERO_REFERENCE, Reference, ReferenceModel, SetpointError
from mmam_plant_sim.model import build_linear_model

__all__ = [
    "CONTROL_PERIOD_S",
    "EngageGate",
    "N_DESIGN_MODES",
    "Measurement",
    "ControlStep",
    "LqrController",
    "design_plant_for_mode",
]

CONTROL_PERIOD_S = 0.002
"""The paper's control period, 2 ms."""

PERIOD_TOLERANCE = 0.5
"""How far a control period may be from the design period (relative) [-]. A wall-clock loop
jitters (docs/benchmarks.md measures it); a period half again as long is a missed step, not jitter, and
the discrete design no longer describes it."""

N_DESIGN_MODES = 2
"""Beam modes kept in the design model (Section 6: the third contributes 0.14 %)."""


@dataclasses.dataclass(frozen=True)
class Measurement:
    """The controller's inputs at one sample (SI).

    Attributes
    ----------
    y : float
        Estimated absolute tip position [m] (mmam/estimate).
    y_dot : float
        Estimated tip velocity [m/s].
    stroke : float
        LVDT, ``Y - y`` [m].
    base_position : float
        Encoder slide position ``X`` [m].
    """

    y: float
    y_dot: float
    stroke: float
    base_position: float

    def by_output_name(self) -> dict[str, float]:
        return {"y": self.y, "y_dot": self.y_dot, "s": self.stroke, "X": self.base_position}


@dataclasses.dataclass(frozen=True)
class ControlStep:
    """Result of one control period.

    Attributes
    ----------
    coil_voltage, base_voltage : float
        Commands after saturation [V] (always finite).
    coil_saturated, base_saturated : bool
    integral_state : float
        ``x_I(k)`` used in this period [m*s] (0 without integral action).
    integral_held : bool
        Whether the anti-windup rule held the integral this period.
    state_estimate : ndarray, shape (n,)
        ``x(k|k)`` in the design model's state order.
    rejected_inputs : int
        Non-finite measurement entries ignored this period.
    coil_demand, base_demand : float
        Commands before saturation [V] (``-K x``).
    note : str
        What the node adds to its status (``stroke_aware``: a fallback to the LQR, the solve times).
    """

    coil_voltage: float
    base_voltage: float
    coil_saturated: bool
    base_saturated: bool
    integral_state: float
    integral_held: bool
    state_estimate: FloatArray
    rejected_inputs: int
    coil_demand: float = 0.0
    base_demand: float = 0.0
    note: str = ""


class EngageGate:
    """Bumpless engagement: the controller acts only once the end-point estimate has converged.

    Until the estimate's position standard deviation first falls to ``threshold_m``, the
    controller observes (:meth:`LqrController.observe`) and commands zero; from then on it
    acts, for good (a latch: a later vision dropout does not disengage it mid-experiment).

    Parameters
    ----------
    threshold_m : float
        Engage when ``sqrt(P_yy) <= threshold_m`` [m]; 0 engages at once.
    """

    def __init__(self, threshold_m: float) -> None:
        if not (math.isfinite(threshold_m) and threshold_m >= 0):
            raise DesignError(f"engage_position_std: must be finite and >= 0 m, got {threshold_m!r}")
        self.threshold_m = float(threshold_m)
        self.engaged = self.threshold_m == 0.0

    def ready(self, position_variance_m2: float) -> bool:
        """Whether to act now, given the estimate's position variance [m^2]."""
        if not self.engaged and math.isfinite(position_variance_m2) and position_variance_m2 >= 0:
            self.engaged = math.sqrt(position_variance_m2) <= self.threshold_m
        return self.engaged


class LqrController:
    """Observer + LQR gain + saturation + anti-windup for one mode.

    Parameters
    ----------
    gain : ControllerGain
        From :func:`mmam_controller.design.design_controller_gain`.
    observer_gain : ObserverGain
        From :func:`mmam_controller.observer.design_observer` on ``gain.plant``.
    coil_limit_v, base_limit_v : float
        Amplifier saturation limits, +/- [V] (10 V).
    anti_windup : bool
        Conditional integration on (default) or off (plain integration, for comparison).
    mode_label : str, optional
        The mode to report when it is not the design's (``lqr_pareto``).
    """

    def __init__(
        self,
        gain: ControllerGain,
        observer_gain: ObserverGain,
        *,
        coil_limit_v: float = 10.0,
        base_limit_v: float = 10.0,
        anti_windup: bool = True,
        mode_label: str | None = None,
    ) -> None:
        for name, value in (("coil_limit_v", coil_limit_v), ("base_limit_v", base_limit_v)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DesignError(f"{name}: must be a finite limit > 0 V, got {value!r}")
        self.gain = gain
        self.plant: DesignPlant = gain.plant
        self.observer = StateObserver(self.plant, observer_gain)
        self.anti_windup = bool(anti_windup)
        limits = {"V_m": float(coil_limit_v), "V_b": float(base_limit_v)}
        self._limits = np.array([limits[name] for name in self.plant.input_names])
        self._tip_row = self.plant.output_row("y")
        self._integral = 0.0
        self._mode_label = mode_label
        self._reference = ZERO_REFERENCE
        self._reference_model: ReferenceModel | SetpointError | None = None

    @property
    def mode(self) -> str:
        """The control mode (``lqr_pareto`` for that label on the ``mmam`` design)."""
        return self._mode_label or self.gain.mode

    @property
    def integral_state(self) -> float:
        """Integral of y, ``x_I`` [m*s]."""
        return self._integral

    def take_state_from(self, other: LqrController) -> None:
        """Continue from ``other``'s observer prediction and integral (same design model)."""
        if other.plant.n_states != self.plant.n_states or other.gain.integral != self.gain.integral:
            raise DesignError("take_state_from: the controllers have different state vectors")
        self.observer.reset(other.observer.prior)
        self._integral = other.integral_state

    def reset(self) -> None:
        """Zero the observer state and the integral."""
        self.observer.reset()
        self._integral = 0.0

    def _as_commands(self, u: FloatArray, saturated: NDArray[np.bool_]) -> tuple[float, float, bool, bool]:
        values = {"V_m": (0.0, False), "V_b": (0.0, False)}
        for name, ui, si in zip(self.plant.input_names, u, saturated):
            values[name] = (float(ui), bool(si))
        return values["V_m"][0], values["V_b"][0], values["V_m"][1], values["V_b"][1]

    @property
    def reference_model(self) -> ReferenceModel:
        """The state reference of this design (built on first use; :class:`SetpointError` if none)."""
        if self._reference_model is None:
            try:
                self._reference_model = ReferenceModel(self.plant)
            except SetpointError as exc:
                self._reference_model = exc
        if isinstance(self._reference_model, SetpointError):
            raise self._reference_model
        return self._reference_model

    def update(self, measurement: Measurement, period_s: float, reference: Reference = ZERO_REFERENCE) -> ControlStep:
        """Run one control period on ``measurement`` (see module docstring).

        Parameters
        ----------
        measurement : Measurement
            The inputs of this period.
        reference : Reference
            The end-point setpoint of this period (already checked, :func:`check_setpoint`);
            default 0, the paper's regulator.
        period_s : float
            The period that starts now [s] (like ``PlantSimulator.step``'s): the time the
            integral of y integrates over. The observer and the gain are discrete at the design
            period ``plant.dt``; a period far from it (beyond
            :data:`PERIOD_TOLERANCE`) is refused, since the design no longer holds.

        Non-finite measurement entries are ignored by the observer; if the state estimate
        becomes non-finite anyway the controller resets and commands zero.

        Raises
        ------
        DesignError
            If ``period_s`` is not finite and within ``PERIOD_TOLERANCE`` of ``plant.dt``;
            :class:`SetpointError` if ``reference`` is non-zero and the design model has no
            state reference (a slide held).
        """
        period = self._check_period(period_s)
        if not reference.is_zero:
            self.reference_model  # noqa: B018 - raises before anything changes
        self._reference = reference
        by_name = measurement.by_output_name()
        z = np.array([by_name[name] for name in self.plant.output_names], dtype=float)
        x, rejected = self.observer.correct(z)
        u = self._command(x)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(x))):
            self.reset()
            zero = np.zeros_like(self._limits)
            self.observer.predict(zero)
            coil, base, cs, bs = self._as_commands(zero, np.zeros(zero.shape, bool))
            return ControlStep(coil, base, cs, bs, 0.0, True, self.observer.estimate, rejected + 1)
        u_sat = np.clip(u, -self._limits, self._limits)
        saturated = np.abs(u) > self._limits
        integral_now = self._integral
        held = False
        if self.gain.K_integral is not None:
            error = float(self._tip_row @ x)
            if not self._reference.is_zero:
                error = error - self._reference.position_m
            increment = period * error
            if self.anti_windup and np.any(saturated):
                push = -self.gain.K_integral * increment
                held = bool(np.any(saturated & (np.sign(push) == np.sign(u)) & (push != 0)))
            if not held:
                self._integral = integral_now + increment
        self.observer.predict(u_sat)
        coil, base, cs, bs = self._as_commands(u_sat, saturated)
        coil_demand, base_demand, _, _ = self._as_commands(u, saturated)
        return ControlStep(coil, base, cs, bs, integral_now, held, x, rejected, coil_demand, base_demand,
                           self._note())

    def _deviation(self, x: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        """``x - x_ref`` and ``u_ff`` (None) for the reference of this period; ``x`` itself at 0."""
        if self._reference.is_zero:
            return x, None
        model = self.reference_model
        return x - model.state(self._reference), model.feed_forward(self._reference)

    def _command(self, x: FloatArray) -> FloatArray:
        """The command before the clip for the estimate ``x``: ``u_ff - K_x (x - x_ref) - K_I x_I`` (Eqs. 31, 34)."""
        dx, u_ff = self._deviation(x)
        u = -self.gain.K_state @ dx
        if self.gain.K_integral is not None:
            u = u - self.gain.K_integral * self._integral
        if u_ff is not None:
            u = u + u_ff
        return np.asarray(u, dtype=float)

    def _note(self) -> str:
        """The status note of the step just computed ("" for the LQR)."""
        return ""

    def _check_period(self, period_s: float) -> float:
        period = check_number("period_s", period_s, above=0.0, unit="s", error=DesignError)
        if abs(period - self.plant.dt) > PERIOD_TOLERANCE * self.plant.dt:
            raise DesignError(
                f"period_s: {period_s!r} s is not the design period {self.plant.dt} s "
                f"(within {PERIOD_TOLERANCE:.0%}); redesign for it"
            )
        return period

    def observe(self, measurement: Measurement, period_s: float) -> ControlStep:
        """A period before engagement: correct the observer, command zero, hold the integral.

        ``period_s`` as for :meth:`update`.
        """
        self._check_period(period_s)
        by_name = measurement.by_output_name()
        z = np.array([by_name[name] for name in self.plant.output_names], dtype=float)
        x, rejected = self.observer.correct(z)
        zero = np.zeros_like(self._limits)
        if not np.all(np.isfinite(x)):
            self.reset()
            x = self.observer.estimate
            rejected += 1
        self.observer.predict(zero)
        return ControlStep(0.0, 0.0, False, False, self._integral, True, x, rejected)

    def coast(self, period_s: float) -> ControlStep:
        """A period without usable inputs: command zero, predict with zero, hold the integral.

        ``period_s`` as for :meth:`update`.
        """
        self._check_period(period_s)
        zero = np.zeros_like(self._limits)
        x = self.observer.estimate
        self.observer.predict(zero)
        return ControlStep(0.0, 0.0, False, False, self._integral, True, x, 0)


def design_plant_for_mode(
    rig: RigParameters,
    mode: str,
    *,
    dt: float = CONTROL_PERIOD_S,
    n_modes: int = N_DESIGN_MODES,
) -> DesignPlant:
    """The design model of Eq. 29 for a mode, from ``mmam_plant_sim.model``.

    ``mmam``: free proof mass, 8 states ``[q1, q1_dot, q2, q2_dot, X, X_dot, s, s_dot]``,
    inputs ``[V_m, V_b]``, outputs ``[y, y_dot, s, X]``. ``base``/``base_integral``: proof
    mass clamped, 6 states, input ``[V_b]``, outputs ``[y, y_dot, X]``.
    """
    if mode not in LQR_DESIGNS:
        raise DesignError(f"mode: {mode!r} is not one of {', '.join(LQR_DESIGNS)}")

    clamped = mode != "mmam"
    model = build_linear_model(rig, n_modes=n_modes, clamp_proof_mass=clamped)
    inputs = ("V_b",) if clamped else ("V_m", "V_b")
    outputs = ("y", "y_dot", "X") if clamped else ("y", "y_dot", "s", "X")
    return design_plant_from_linear_model(
        model, dt, inputs=inputs, outputs=outputs, disturbance_input="F_ext"
    )
