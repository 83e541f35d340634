"""Closed-loop impulse response on the plant core directly (no ROS): fast, for tuning/tests.

Pure: the controller core (:mod:`mmam_controller.controller`) around
``mmam_plant_sim.simulator.PlantSimulator`` at the control period. The controller gets the
plant's own ``y``, ``y_dot``, stroke and ``X`` (ideal sensors: no estimator, no vision) —
the graph experiment (``impulse_experiment``) runs the real sensor chain.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeAlias

import numpy as np

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.params import RigParameters
from mmam_controller.controller import CONTROL_PERIOD_S, LqrController, Measurement
from mmam_controller.design import LqrWeights, with_units
from mmam_controller.designs import FREE_PROOF_MASS_DESIGNS, build_controller
from mmam_controller.mpc import StrokeAwareController
from mmam_experiments.analysis import compute_metrics
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["ImpulseRun", "IdealLoop", "simulate_impulse", "plant_options"]


@dataclasses.dataclass(frozen=True)
class ImpulseRun:
    """Samples at the control instants and the metrics of :func:`compute_metrics`.

    ``series`` keys: t, y, y_dot, stroke, base_position, coil_voltage, base_voltage,
    coil_demand, base_demand (SI; demands = commands before saturation).
    """

    series: dict[str, FloatArray]
    metrics: dict[str, Any]


SERIES_KEYS = ("t", "y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage", "coil_demand",
               "base_demand")
"""The keys of :attr:`ImpulseRun.series`, in order."""

IdealLoop: TypeAlias = Callable[[RigParameters, LqrController, str, str, int, int, int, float],
                                "dict[str, FloatArray] | None"]
"""A closed loop with ideal sensors at the control period: ``(rig, controller, mode, plant,
plant_modes, steps, strike_step, impulse_Ns)`` -> the series (:data:`SERIES_KEYS`), or None where
it cannot run the case (:func:`simulate_impulse` then runs the reference loop). The reference
is :func:`reference_loop`; the compiled one is ``fast_loop.compiled_ideal_loop``."""


def plant_options(plant: str) -> Any:
    """``NonlinearOptions`` for ``"linear"`` (none) or ``"nonlinear"`` (all of them)."""
    if plant == "linear":
        return NonlinearOptions.linear()
    if plant == "nonlinear":
        return NonlinearOptions()
    raise ValueError(f"plant: {plant!r} is not one of linear, nonlinear")


def simulate_impulse(
    rig: RigParameters,
    mode: str,
    weights: LqrWeights,
    *,
    weight_units: str | None = None,
    impulse_Ns: float = 0.05,
    strike_time_s: float = 0.5,
    duration_s: float = 5.0,
    plant: str = "nonlinear",
    plant_modes: int = 3,
    controller: LqrController | None = None,
    mpc_budget_iterations: int | None = None,
    loop: IdealLoop | None = None,
) -> ImpulseRun:
    """Strike the tip with ``impulse_Ns`` (one-period force pulse) at ``strike_time_s``
    and run the closed loop for ``duration_s`` at 2 ms.

    Parameters
    ----------
    rig : RigParameters
    mode : {"base", "base_integral", "mmam"}
        Base modes clamp the proof mass in the plant too.
    weights : LqrWeights
        With their units (``weight_units`` is deprecated).
    plant : {"linear", "nonlinear"}
        Plant non-linearities off / all on (saturation, dead zone, friction, backlash,
        end stops).
    plant_modes : int
        Beam modes simulated (the design keeps 2).
    controller : LqrController, optional
        Reuse a designed controller (it is reset).
    mpc_budget_iterations : int, optional
        ``stroke_aware``: the QP's budget in NNLS iterations instead of the wall-clock budget
        (``MpcSettings.budget_iterations``).
    loop : IdealLoop, optional
        The loop that runs the case (default :func:`reference_loop`, Python); where it returns
        None, the reference loop runs it.
    """

    if not (duration_s > strike_time_s >= 0):
        raise ValueError(
            f"duration_s: must exceed strike_time_s >= 0, got {duration_s} and {strike_time_s}"
        )
    period = CONTROL_PERIOD_S
    weights = with_units(weights, weight_units, "simulate_impulse")
    ctrl = controller or build_controller(rig, mode, weights)
    ctrl.reset()
    if mpc_budget_iterations is not None and isinstance(ctrl, StrokeAwareController):
        ctrl.mpc.settings = dataclasses.replace(ctrl.mpc.settings, budget_iterations=mpc_budget_iterations)
    n_steps = int(round(duration_s / period)) + 1
    strike_step = int(round(strike_time_s / period))
    series = loop(rig, ctrl, mode, plant, plant_modes, n_steps, strike_step, impulse_Ns) if loop else None
    if series is None:
        if loop is not None:
            ctrl.reset()  # the loop that gave up may have stepped it
        series = reference_loop(rig, ctrl, mode, plant, plant_modes, n_steps, strike_step, impulse_Ns)
    metrics = compute_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                              series["base_voltage"], strike_step * period)
    metrics["peak_vm_demand_v"] = float(np.max(np.abs(series["coil_demand"])))
    metrics["peak_vb_demand_v"] = float(np.max(np.abs(series["base_demand"])))
    return ImpulseRun(series=series, metrics=metrics)


def reference_loop(rig: RigParameters, controller: LqrController, mode: str, plant: str, plant_modes: int,
                   n_steps: int, strike_step: int, impulse_Ns: float) -> dict[str, FloatArray]:
    """The reference :data:`IdealLoop`: ``controller`` around ``PlantSimulator`` at the control
    period, the strike a one-period force pulse at ``strike_step`` (base designs clamp the proof
    mass in the plant too)."""
    period = CONTROL_PERIOD_S
    sim = PlantSimulator(rig, n_modes=plant_modes, options=plant_options(plant),
                         clamp_proof_mass=mode not in FREE_PROOF_MASS_DESIGNS)
    pulse = impulse_Ns / period
    data = np.zeros((len(SERIES_KEYS), n_steps))
    out = sim.outputs()
    for k in range(n_steps):
        step = controller.update(Measurement(out.tip_position, out.tip_velocity, out.stroke, out.base_position), period)
        data[:, k] = (k * period, out.tip_position, out.tip_velocity, out.stroke, out.base_position,
                      step.coil_voltage, step.base_voltage, step.coil_demand, step.base_demand)
        out = sim.step(period, step.coil_voltage, step.base_voltage, pulse if k == strike_step else 0.0)
    return dict(zip(SERIES_KEYS, data))
