"""The experiment graph without ROS: the node cores in one loop, in lockstep order.

Pure module (numpy/scipy; no rclpy). :func:`run_case` steps exactly what the nodes of the
lockstep graph compute, with the same parameter values (each node's ``ParamSpec`` tuple,
validated as the node validates it, with :func:`mmam_experiments.case.node_parameters`):

* plant: :class:`mmam_plant_sim.lockstep.PlantStepper` around ``PlantSimulator``, the LVDT and
  encoder read at every step (``plant_node``);
* accelerometer and vision: the sensor models of ``mmam_plant_sim.sensors`` on the truth
  (``accelerometer_node``, ``vision_node``);
* estimator: :class:`mmam_estimator.core.EstimatorCore`, whose stamp-order rule makes the
  arrival order of the graph irrelevant;
* controller: the core that ``mmam_controller.node_params.design_from_values`` builds, fed
  the estimate, LVDT and encoder of each step (``controller_node``).

A lockstep graph run and this loop therefore give the same numbers, bit for bit, on one
machine (``test_closed_loop_equals_the_graph``). It is about 20 times faster than the
in-process graph, which is what lets the ensemble run the non-linear plant many times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mmam_common.rig.params import RigParameters, load_rig_parameters
from mmam_common.rig.stamps import NS_PER_S, s_to_ns
from mmam_common.rig.validation import validate_values
from mmam_controller.controller import EngageGate, Measurement
from mmam_controller.mpc import StrokeAwareController
from mmam_controller.node_params import CONTROLLER_PARAMS, design_from_values
from mmam_controller.reference import Reference, SetpointSchedule
from mmam_estimator.core import ESTIMATOR_PARAMS, EstimatorCore
from mmam_experiments.analysis import Series, compute_metrics
from mmam_experiments.case import ImpulseCase, node_parameters
from mmam_plant_sim.lockstep import PlantStepper, Verdict, check_period
from mmam_plant_sim.node_params import ACCEL_PARAMS, NONLINEARITIES, PLANT_PARAMS, VISION_PARAMS
from mmam_plant_sim.sensors import Accelerometer, Encoder, Lvdt, PeriodMeanAcceleration, VisionCamera
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["CaseRun", "case_values", "run_case"]


@dataclasses.dataclass(frozen=True)
class CaseRun:
    """One closed-loop run.

    Attributes
    ----------
    series : dict of str to ndarray
        As :func:`mmam_experiments.analysis.series_from_messages` returns for a bag of the
        same run (t, y, y_dot, stroke, base_position, coil_voltage, base_voltage, vision_t,
        vision_y, estimate_t, estimate_y, estimate_y_dot, watchdog_steps), plus
        ``stroke_at_stop`` and ``base_stuck`` (bool per step).
    metrics : dict
        :func:`mmam_experiments.analysis.compute_metrics` of ``series``, plus
        ``end_stop_steps`` (steps with the proof mass on a stop).
    """

    series: Series
    metrics: dict[str, Any]


def _stamp_s(t_ns: int) -> float:
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return int(sec) + int(nanosec) * 1e-9  # as analysis._stamp_s reads a message stamp


def case_values(case: ImpulseCase) -> tuple[dict[str, Any], ...]:
    """The validated parameter values of the plant, accelerometer, vision, estimator and controller
    nodes for ``case`` (as each node validates its own); ValueError on an accelerometer decimation
    other than 1, which the closed loop does not run."""
    params = node_parameters(case, separate_processes=False)
    values = (validate_values(PLANT_PARAMS, params["plant"]), validate_values(ACCEL_PARAMS, params["accelerometer"]),
              validate_values(VISION_PARAMS, params["vision"]), validate_values(ESTIMATOR_PARAMS, params["estimator"]),
              validate_values(CONTROLLER_PARAMS, params["controller"]))
    if values[1]["decimation"] != 1:
        raise ValueError("accelerometer decimation: the closed loop runs 1 (every step) only")
    return values


def run_case(case: ImpulseCase, *, controller_rig: RigParameters | None = None,
             setpoints: Sequence[tuple[int, Reference]] = (), mpc_budget_iterations: int | None = None,
             plant_class: Callable[..., PlantSimulator] = PlantSimulator) -> CaseRun:
    """Run ``case`` in closed loop, as the lockstep graph would (module docstring).

    Parameters
    ----------
    case : ImpulseCase
    controller_rig : RigParameters, optional
        The controller's design rig (default config/rig.yaml, as the node loads it); pass it
        to save the file read in a loop.
    setpoints : sequence of (int, Reference)
        End-point setpoints by stamp [ns], as ``mmam/setpoint`` messages the controller node
        received before the run (each applies from the step stamped at or after it; checked
        by the caller, :func:`mmam_controller.reference.check_setpoint`). None: 0.
    mpc_budget_iterations : int, optional
        ``stroke_aware``: the QP's budget in NNLS iterations instead of the wall-clock budget
        (``MpcSettings.budget_iterations``; the sweeps pass
        :data:`mmam_experiments.fast_loop.SWEEP_MPC_ITERATIONS`, in both loops).
    plant_class : callable
        Makes the plant (``PlantSimulator``'s arguments); the fast loop's agreement checks pass
        one that logs the constraint events (:mod:`mmam_experiments.loop_events`).
    """
    pv, av, vv, ev, cv = case_values(case)
    rig = load_rig_parameters(pv["rig_file"] or None)
    period_ns = check_period(pv["period_s"])
    options = NonlinearOptions(**{name: pv[name] for name in NONLINEARITIES})
    simulator = plant_class(rig, n_modes=pv["n_modes"], options=options,
                               clamp_proof_mass=pv["clamp_proof_mass"], hold_base=pv["hold_base"])
    stepper = PlantStepper(simulator, period_ns, stop_after_ns=s_to_ns(pv["stop_after_s"]))
    if pv["strike_time_s"] >= 0:
        stepper.add_force(s_to_ns(pv["strike_time_s"]), pv["strike_duration_s"],
                          pv["strike_impulse_Ns"] / pv["strike_duration_s"])
    lvdt = Lvdt(noise_std=pv["lvdt_noise_std"], seed=pv["seed"])
    encoder = Encoder(counts_per_rev=pv["encoder_counts_per_rev"])
    accelerometer = Accelerometer(noise_std=av["noise_std"], bias=av["bias"], seed=av["seed"])
    period_mean = PeriodMeanAcceleration() if av["sampling"] == "period_mean" else None
    camera = VisionCamera(period_ns=vv["period_steps"] * check_period(vv["period_s"]), noise_std=vv["noise_std"],
                          latency_ns=s_to_ns(vv["latency_s"]), dropout_probability=vv["dropout_probability"],
                          seed=vv["seed"])
    estimator = EstimatorCore(ev)
    controller = design_from_values(controller_rig or load_rig_parameters(cv["rig_file"] or None), cv)
    if mpc_budget_iterations is not None and isinstance(controller, StrokeAwareController):
        controller.mpc.settings = dataclasses.replace(controller.mpc.settings, budget_iterations=mpc_budget_iterations)
    gate = EngageGate(cv["engage_position_std"])
    schedule = SetpointSchedule()
    for stamp_ns, reference in setpoints:
        schedule.add(stamp_ns, reference)

    rows: list[tuple[float, ...]] = []
    vision_rows: list[tuple[float, float]] = []
    estimate_rows: list[tuple[float, float, float]] = []
    end_stop_steps = 0
    waiting_steps = 0
    while True:
        t_ns = stepper.t_ns
        out = stepper.outputs()
        stroke_reading = float(lvdt.read(out.stroke))
        _counts, angle = encoder.read(out.motor_angle)
        slide_reading = float(angle) * rig.meters_per_motor_rad
        true_accel = float(out.tip_acceleration)
        if period_mean is not None:
            true_accel = period_mean.update(t_ns, float(out.tip_velocity), true_accel)
        estimates = []
        for exposure_ns, position, valid in camera.observe(t_ns, float(out.tip_position)):
            if valid:
                vision_rows.append((_stamp_s(exposure_ns), float(position)))
            estimates += estimator.vision(exposure_ns, float(position), bool(valid), 0)
        estimates += estimator.accel(t_ns, float(accelerometer.sample(true_accel)), 0)
        if len(estimates) != 1 or estimates[0].t_ns != t_ns:
            raise RuntimeError(f"estimator released {len(estimates)} estimates at t = {t_ns} ns (expected its own)")
        estimate = estimates[0]
        estimate_rows.append((_stamp_s(t_ns), float(estimate.position), float(estimate.velocity)))
        measurement = Measurement(float(estimate.position), float(estimate.velocity), stroke_reading, slide_reading)
        reference = schedule.at(t_ns)
        if gate.ready(float(estimate.covariance[0, 0])):
            step = controller.update(measurement, cv["period_s"], reference)
        else:
            step = controller.observe(measurement, cv["period_s"])
            waiting_steps += 1
        rows.append((round(_stamp_s(t_ns), 9), float(out.tip_position), float(out.tip_velocity), float(out.stroke),
                     float(out.base_position), float(step.coil_voltage), float(step.base_voltage),
                     float(out.stroke_at_stop), float(out.base_stuck)))
        end_stop_steps += bool(out.stroke_at_stop)
        if stepper.on_lockstep_command(t_ns, step.coil_voltage, step.base_voltage) is Verdict.STOPPED:
            break
    data = np.array(rows)
    names = ("t", "y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage")
    series = {name: data[:, i].copy() for i, name in enumerate(names)}
    series["stroke_at_stop"] = data[:, 7].astype(bool)
    series["base_stuck"] = data[:, 8].astype(bool)
    vision = np.array(vision_rows).reshape(-1, 2)
    estimates_arr = np.array(estimate_rows).reshape(-1, 3)
    series.update(vision_t=vision[:, 0], vision_y=vision[:, 1], estimate_t=estimates_arr[:, 0],
                  estimate_y=estimates_arr[:, 1], estimate_y_dot=estimates_arr[:, 2], watchdog_steps=np.array(0))
    metrics: dict[str, Any] = compute_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                                              series["base_voltage"], case.strike_time_s)
    metrics["end_stop_steps"] = int(end_stop_steps)
    metrics["waiting_steps"] = int(waiting_steps)
    return CaseRun(series=series, metrics=metrics)
