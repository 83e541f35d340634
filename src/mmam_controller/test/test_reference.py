"""The end-point setpoint (issue 15, docs/controller.md "Reference input"): the state reference
from the model, zero steady-state error on the linear plant, refusal of bad setpoints.

The plant here is the design model itself (discrete, 2 modes, noise-free outputs), so the
expectations are closed-form: ``x_ref = y_ref e_X`` is an equilibrium with ``u = 0``; a ramp
needs ``V_b = (slide damping / motor force per volt) y_ref_dot``; and the closed loop, whose
slowest pole has modulus ``rho`` (<= 0.9994, ``gain.lqr.spectral_radius`` and the observer's),
converges to it. Tolerances (docs/controller.md "Reference input"): rounding only (1e-12 m,
1e-9 V) for the equilibrium; ``1e-6`` of the step after 10,000 steps for the convergence
(rho^9500 < 1e-8 for rho = 0.998 once the ~1 s saturated start is over, a margin of 100 over
the transient's amplitude of the order of the step).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.controller import Measurement
from mmam_controller.designs import DESIGN_NAMES, build_controller, default_weights
from mmam_controller.reference import (
    MAX_PENDING_SETPOINTS,
    ZERO_REFERENCE,
    Reference,
    ReferenceModel,
    SetpointError,
    SetpointSchedule,
    check_setpoint,
)

RIG = load_rig_parameters(None)
TRAVEL_M = 12 * INCH_M


def _controller(mode):
    return build_controller(RIG, mode, default_weights(mode))


def _run(controller, reference, steps, x0=None, force_n=0.0):
    """The controller on its own design model; returns the last outputs and the last step."""
    plant = controller.plant
    x = np.zeros(plant.A.shape[0]) if x0 is None else np.array(x0, dtype=float)
    step = None
    for _ in range(steps):
        z = dict(zip(plant.output_names, plant.C @ x))
        step = controller.update(Measurement(z["y"], z["y_dot"], z.get("s", 0.0), z["X"]), plant.dt, reference)
        u = np.array([step.coil_voltage if name == "V_m" else step.base_voltage for name in plant.input_names])
        x = plant.A @ x + plant.B @ u + (plant.disturbance * force_n if force_n else 0.0)
    return dict(zip(plant.output_names, plant.C @ x)), step, x


@pytest.mark.parametrize("mode", ["base", "mmam"])
def test_the_state_reference_is_the_slide_there_and_the_feed_forward_its_damping(mode):
    from mmam_plant_sim.model import _force_constants

    plant = _controller(mode).plant
    model = ReferenceModel(plant)
    expected = np.zeros(plant.A.shape[0])
    expected[plant.state_names.index("X")] = 0.01
    np.testing.assert_array_equal(model.state(Reference(0.01, 0.0)), expected)
    forces = _force_constants(RIG)
    ff = dict(zip(plant.input_names, model.feed_forward(Reference(0.0, 0.02))))
    assert ff["V_b"] == pytest.approx(0.02 * forces["slide_damping"] / forces["motor_force_per_volt"], rel=1e-9)
    assert abs(ff.get("V_m", 0.0)) < 1e-12


@pytest.mark.parametrize("mode", DESIGN_NAMES)
def test_the_steady_state_of_a_setpoint_is_an_equilibrium_of_the_closed_loop(mode):
    controller = _controller(mode)
    reference = Reference(0.5 * INCH_M, 0.0)
    x_ref = controller.reference_model.state(reference)
    controller.observer.reset(x_ref)
    out, step, _x = _run(controller, reference, 500, x0=x_ref)
    assert abs(out["y"] - reference.position_m) < 1e-12
    assert abs(step.coil_voltage) < 1e-9 and abs(step.base_voltage) < 1e-9
    assert abs(step.integral_state) < 1e-12


def test_a_ramp_is_tracked_exactly_from_its_trajectory_with_the_feed_forward():
    controller = _controller("base_integral")
    rate = 0.01  # m/s: 0.2 m over the run, inside the travel
    plant = controller.plant
    x = controller.reference_model.state(Reference(0.0, rate))
    controller.observer.reset(x)
    for k in range(100):
        reference = Reference(rate * k * plant.dt, rate)
        z = dict(zip(plant.output_names, plant.C @ x))
        assert abs(z["y"] - reference.position_m) < 1e-12
        step = controller.update(Measurement(z["y"], z["y_dot"], 0.0, z["X"]), plant.dt, reference)
        x = plant.A @ x + plant.B @ np.array([step.base_voltage])
    assert step.base_voltage == pytest.approx(controller.reference_model.N_u[0] * rate, rel=1e-9)


@pytest.mark.parametrize("mode", ["base", "lqr_pareto"])
def test_a_step_settles_at_the_setpoint_with_zero_steady_state_error(mode):
    controller = _controller(mode)
    step_m = 0.1 * INCH_M
    out, _step, _x = _run(controller, Reference(step_m, 0.0), 10_000)
    assert abs(out["y"] - step_m) <= 1e-6 * step_m


def test_the_integral_on_the_error_removes_a_constant_force_offset_the_regulator_keeps():
    """An unmodelled constant tip force: the integral drives the error of the observer's ŷ to 0;
    the true tip is then off by the observer's bias only (it models no constant force): at most
    1e-3 of the step (docs/controller.md), against the regulator's offset of several steps."""
    step_m = 0.1 * INCH_M
    force = 0.05  # N at the tip, constant
    controller = _controller("lqr_pareto")
    with_integral, step, _ = _run(controller, Reference(step_m, 0.0), 10_000, force_n=force)
    y_hat = float(controller.plant.output_row("y") @ step.state_estimate)
    without, _, _ = _run(_controller("base"), Reference(step_m, 0.0), 10_000, force_n=force)
    assert abs(y_hat - step_m) <= 1e-6 * step_m
    assert abs(with_integral["y"] - step_m) <= 1e-3 * step_m
    assert abs(without["y"] - step_m) > 1.0 * step_m  # the base mode has no integral: an offset


def test_no_setpoint_is_the_regulator_bit_for_bit():
    a, b = _controller("stroke_aware"), _controller("stroke_aware")
    a.mpc.clock = b.mpc.clock = lambda: 0.0  # no budget fallback decided by the machine's load
    rng = np.random.default_rng(7)
    for _ in range(300):
        m = Measurement(*(rng.normal(0, 1e-3, 4)))
        sa = a.update(m, 0.002)
        sb = b.update(m, 0.002, Reference(0.0, 0.0))
        assert (sa.coil_voltage, sa.base_voltage, sa.integral_state) == (sb.coil_voltage, sb.base_voltage,
                                                                         sb.integral_state)


@pytest.mark.parametrize("position, rate, match", [
    (math.nan, 0.0, "position nan is not a finite number"),
    (0.0, math.inf, "velocity inf is not a finite number"),
    (13 * INCH_M, 0.0, "outside the slide's travel"),
    (-13 * INCH_M, 0.0, "outside the slide's travel"),
    (0.0, 5.0, "velocity 5 m/s is beyond"),
    ("0.1", 0.0, "not a finite number"),
])
def test_a_bad_setpoint_is_refused_with_the_reason(position, rate, match):
    with pytest.raises(SetpointError, match=match):
        check_setpoint(position, rate, travel_m=TRAVEL_M, max_rate_mps=1.0)


def test_a_setpoint_at_the_travel_is_accepted():
    assert check_setpoint(TRAVEL_M, -1.0, travel_m=TRAVEL_M, max_rate_mps=1.0) == Reference(TRAVEL_M, -1.0)


def test_the_schedule_applies_each_setpoint_from_its_stamp_on():
    schedule = SetpointSchedule()
    assert schedule.at(0) is ZERO_REFERENCE
    schedule.add(4_000_000, Reference(0.02))
    schedule.add(2_000_000, Reference(0.01))
    assert schedule.at(1_999_999) == ZERO_REFERENCE
    assert schedule.at(2_000_000) == Reference(0.01)
    assert schedule.at(3_000_000) == Reference(0.01)
    assert schedule.at(6_000_000) == Reference(0.02) and schedule.pending == 0
    schedule.add(1_000, Reference(0.03))  # in the past: at the next step
    assert schedule.at(8_000_000) == Reference(0.03)


def test_the_schedule_refuses_beyond_its_capacity():
    schedule = SetpointSchedule()
    for k in range(MAX_PENDING_SETPOINTS):
        schedule.add(10**12 + k, ZERO_REFERENCE)
    with pytest.raises(SetpointError, match="already wait for later steps"):
        schedule.add(10**13, ZERO_REFERENCE)


def test_a_1_in_step_drives_the_papers_base_integral_into_a_limit_cycle_and_half_of_it_not():
    """Why step_experiment's step is 0.5 in (docs/beyond_paper.md "Reference input"): on its design
    model the paper's base_integral (r2 = 1e-5) answers 1 in with a saturated oscillation growing
    past twice the step within 10 s; 0.5 in overshoots by less than a quarter and stays."""
    peaks = {}
    for step_in in (0.5, 1.0):
        controller = _controller("base_integral")
        plant = controller.plant
        x = np.zeros(plant.A.shape[0])
        reference = Reference(step_in * INCH_M, 0.0)
        ys = []
        for _ in range(5000):
            z = dict(zip(plant.output_names, plant.C @ x))
            step = controller.update(Measurement(z["y"], z["y_dot"], 0.0, z["X"]), plant.dt, reference)
            x = plant.A @ x + plant.B @ np.array([step.base_voltage])
            ys.append(z["y"] / reference.position_m)
        peaks[step_in] = (max(ys), abs(ys[-1] - 1.0))
    assert peaks[0.5][0] < 1.25 and peaks[0.5][1] < 0.05
    assert peaks[1.0][0] > 2.0
