"""Closed-loop impulse response on the plant core directly (no ROS): fast, for tuning/tests.

Pure: the controller core (:mod:`mmam_controller.controller`) around
``mmam_plant_sim.simulator.PlantSimulator`` at the control period. The controller gets the
plant's own ``y``, ``y_dot``, stroke and ``X`` (ideal sensors: no estimator, no vision) —
the graph experiment (``impulse_experiment``) runs the real sensor chain.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from mmam_common.rig.params import RigParameters
from mmam_controller.controller import CONTROL_PERIOD_S, LqrController, Measurement
from mmam_controller.design import LqrWeights, with_units
from mmam_controller.designs import FREE_PROOF_MASS_DESIGNS, build_controller
from mmam_experiments.analysis import compute_metrics
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["ImpulseRun", "simulate_impulse", "plant_options"]

FloatArray: TypeAlias = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class ImpulseRun:
    """Samples at the control instants and the metrics of :func:`compute_metrics`.

    ``series`` keys: t, y, y_dot, stroke, base_position, coil_voltage, base_voltage,
    coil_demand, base_demand (SI; demands = commands before saturation).
    """

    series: dict[str, FloatArray]
    metrics: dict[str, Any]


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
    """

    if not (duration_s > strike_time_s >= 0):
        raise ValueError(
            f"duration_s: must exceed strike_time_s >= 0, got {duration_s} and {strike_time_s}"
        )
    period = CONTROL_PERIOD_S
    weights = with_units(weights, weight_units, "simulate_impulse")
    ctrl = controller or build_controller(rig, mode, weights)
    ctrl.reset()
    sim = PlantSimulator(rig, n_modes=plant_modes, options=plant_options(plant),
                         clamp_proof_mass=mode not in FREE_PROOF_MASS_DESIGNS)
    n_steps = int(round(duration_s / period)) + 1
    strike_step = int(round(strike_time_s / period))
    pulse = impulse_Ns / period
    names = ("t", "y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage",
             "coil_demand", "base_demand")
    data = np.zeros((len(names), n_steps))
    out = sim.outputs()
    for k in range(n_steps):
        step = ctrl.update(Measurement(out.tip_position, out.tip_velocity, out.stroke, out.base_position), period)
        data[:, k] = (k * period, out.tip_position, out.tip_velocity, out.stroke, out.base_position,
                      step.coil_voltage, step.base_voltage, step.coil_demand, step.base_demand)
        out = sim.step(period, step.coil_voltage, step.base_voltage, pulse if k == strike_step else 0.0)
    series = dict(zip(names, data))
    metrics = compute_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                              series["base_voltage"], strike_step * period)
    metrics["peak_vm_demand_v"] = float(np.max(np.abs(series["coil_demand"])))
    metrics["peak_vb_demand_v"] = float(np.max(np.abs(series["base_demand"])))
    return ImpulseRun(series=series, metrics=metrics)
