"""Systematic choice of the LQR weights (the paper tuned Q and R by hand, Section 6).

Pure (numpy/scipy). Minimise the post-strike RMS of the tip displacement of the simulated
impulse response (:func:`mmam_experiments.simulation.simulate_impulse`, plant core, ideal
sensors) over the log-weights, subject to

* peak proof-mass stroke <= ``stroke_margin`` x 0.18 in (the end stops, Section 6.2; the
  margin, 0.9 by default, covers what the tuning model lacks: estimator noise, the third
  mode, friction), and
* peak commanded voltage *before* saturation <= 10 V on both amplifiers (the design then
  never relies on the amplifier clipping),

as an exterior penalty, with Nelder-Mead (derivative-free: the metric is not smooth).
``q1`` stays 1: scaling every weight by one factor leaves the LQR gain unchanged, so only
ratios matter. Which weights are free depends on the mode (``FREE_WEIGHTS``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.optimize

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_controller.design import DesignError, LqrWeights, paper_weights, with_units
from mmam_experiments.fast_loop import simulate_impulse_fast, single_threaded_blas
from mmam_experiments.simulation import simulate_impulse

__all__ = ["FREE_WEIGHTS", "TuningResult", "tuning_objective", "tune_weights"]

FREE_WEIGHTS = {
    "base": ("q3", "r2"),
    "base_integral": ("q3", "q4", "r2"),
    "mmam": ("q2", "q3", "q4", "r1", "r2"),
}
"""Weights the optimiser moves, per mode (the others keep their initial values)."""

_PENALTY = 10.0
_LOG_BOUNDS = (-8.0, 8.0)


@dataclasses.dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune_weights`.

    Attributes
    ----------
    weights : LqrWeights
        Best weights found.
    objective : float
        Its post-strike RMS tip displacement [m] (no penalty: feasible) or penalised value.
    feasible : bool
        Whether the best weights meet both constraints.
    metrics : dict
        Metrics of the best run.
    initial_metrics : dict
        Metrics of the initial weights.
    evaluations : int
        Simulations run.
    """

    weights: LqrWeights
    objective: float
    feasible: bool
    metrics: dict[str, Any]
    initial_metrics: dict[str, Any]
    evaluations: int


def tuning_objective(metrics: dict[str, Any], stroke_limit_m: float, voltage_limit_v: float) -> tuple[float, bool]:
    """Penalised objective of one run: ``rms_y * (1 + 10 * violation)``; and feasibility.

    ``violation`` is the sum of the relative excesses of the stroke and voltage constraints.
    """
    stroke_excess = max(0.0, metrics["peak_stroke_m"] / stroke_limit_m - 1.0)
    volt = max(metrics.get("peak_vm_demand_v", 0.0), metrics.get("peak_vb_demand_v", 0.0))
    volt_excess = max(0.0, volt / voltage_limit_v - 1.0)
    violation = stroke_excess + volt_excess
    return metrics["rms_y_m"] * (1.0 + _PENALTY * violation), violation == 0.0


def tune_weights(
    rig: RigParameters,
    mode: str,
    *,
    initial: LqrWeights | None = None,
    weight_units: str | None = None,
    impulse_Ns: float = 0.05,
    strike_time_s: float = 0.5,
    duration_s: float = 3.0,
    plant: str = "linear",
    max_evaluations: int = 60,
    stroke_margin: float = 0.9,
    reference_loop: bool = False,
) -> TuningResult:
    """Optimise the free weights of ``mode`` (module docstring).

    Parameters
    ----------
    rig : RigParameters
    mode : {"base", "base_integral", "mmam"}
    initial : LqrWeights, optional
        Starting point, with its units (``weight_units`` is deprecated); the paper's weights
        of the mode by default.
    plant : {"linear", "nonlinear"}
        Plant core used (linear: no end stops/friction, the controller's own +/-10 V clip
        still acts).
    max_evaluations : int
        Budget of simulations (>= 1).
    stroke_margin : float
        Fraction of the stroke limit allowed, in (0, 1].
    reference_loop : bool
        Simulate with the reference loop (``simulate_impulse``, Python) instead of the compiled
        one (:func:`mmam_experiments.fast_loop.simulate_impulse_fast`, the default).

    Raises
    ------
    DesignError
        For an unknown mode or a bad budget.
    """
    if mode not in FREE_WEIGHTS:
        raise DesignError(f"mode: {mode!r} is not one of {', '.join(FREE_WEIGHTS)}")
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int) or max_evaluations < 1:
        raise DesignError(f"max_evaluations: must be an integer >= 1, got {max_evaluations!r}")
    if not (isinstance(stroke_margin, (int, float)) and 0 < stroke_margin <= 1):
        raise DesignError(f"stroke_margin: must be in (0, 1], got {stroke_margin!r}")
    start = with_units(initial or paper_weights(mode), weight_units, "tune_weights")
    free = FREE_WEIGHTS[mode]
    stroke_limit = stroke_margin * rig.stroke_limit
    voltage_limit = min(rig.coil_command_limit, rig.base_command_limit)
    evaluations = 0
    best: dict[str, Any] = {}
    simulate = simulate_impulse if reference_loop else simulate_impulse_fast
    single_threaded_blas()  # a design per evaluation, of small matrices (fast_loop.single_threaded_blas)

    def weights_of(z: FloatArray) -> LqrWeights:
        z = np.clip(z, *_LOG_BOUNDS)
        return start.replace(**{name: float(10.0**zi) for name, zi in zip(free, z)})

    def evaluate(z: FloatArray) -> float:
        nonlocal evaluations
        evaluations += 1
        weights = weights_of(z)
        try:
            run = simulate(rig, mode, weights, impulse_Ns=impulse_Ns,
                           strike_time_s=strike_time_s, duration_s=duration_s, plant=plant)
        except DesignError:
            return math.inf  # e.g. a weight so small the problem is undetectable
        value, feasible = tuning_objective(run.metrics, stroke_limit, voltage_limit)
        if not math.isfinite(value):
            return math.inf
        if not best or (feasible, -value) > (best["feasible"], -best["value"]):
            best.update(value=value, feasible=feasible, weights=weights, metrics=run.metrics)
        if not best.get("initial"):
            best["initial"] = run.metrics
        return value

    z0 = np.log10([max(getattr(start, name), 1e-8) for name in free])
    evaluate(z0)
    if max_evaluations > 1:
        scipy.optimize.minimize(
            evaluate, z0, method="Nelder-Mead",
            options={"maxfev": max_evaluations - 1, "xatol": 1e-2, "fatol": 1e-9,
                     "initial_simplex": np.vstack([z0] + [z0 + np.eye(len(free))[i] for i in range(len(free))])},
        )
    if not best:
        raise DesignError(f"tuning {mode}: none of the {evaluations} weight sets tried gave a design and a finite run")
    return TuningResult(
        weights=best["weights"],
        objective=float(best["value"]),
        feasible=bool(best["feasible"]),
        metrics=best["metrics"],
        initial_metrics=best["initial"],
        evaluations=evaluations,
    )
