"""stroke_aware (issue 15): the MPC correction of the LQR, its QP, its limits and its fallbacks.

Tolerances: the QP's constraints hold to 1e-9 of the stroke limit (the NNLS is exact up to
round-off on a problem of ~20 variables); Clarabel (the bound's solver, 1e-9 gap) is the
reference for the optimum, compared to 1e-4 relative in cost.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.controller import Measurement
from mmam_controller.design import DesignError
from mmam_controller.designs import build_controller
from mmam_controller.mpc import STROKE_AWARE_WEIGHTS, MpcSettings, StrokeAwareController

PERIOD = 0.002


@pytest.fixture(scope="module")
def rig():
    return load_rig_parameters()


def _untimed(ctrl):
    """No budget overrun in tests about anything else (the machine is noisy; no timed assertions)."""
    ctrl.mpc.settings = dataclasses.replace(ctrl.mpc.settings, budget_s=3600.0)
    return ctrl


@pytest.fixture()
def controller(rig):
    ctrl = build_controller(rig, "stroke_aware", STROKE_AWARE_WEIGHTS)
    assert isinstance(ctrl, StrokeAwareController) and ctrl.mode == "stroke_aware"
    return _untimed(ctrl)


def _states(controller, n, seed=15):
    """Seeded augmented states of the size a 0.03-0.07 N s strike gives (stroke, slide, modes)."""
    rng = np.random.default_rng(seed)
    plant = controller.plant
    scale = np.array([2e-3, 5e-2, 2e-4, 2e-2, 3e-3, 5e-2, 3e-3, 1e-1, 0.0])  # q1, q1', q2, q2', X, X', s, s', x_I
    assert plant.state_names[6] == "s" and len(scale) == plant.n_states + 1
    return rng.standard_normal((n, plant.n_states + 1)) * scale


def _design_model_run(rig, controller, impulse_Ns, seconds=1.5):
    """The controller on its own design model (exact outputs): the stroke it makes [m] per step."""
    plant = controller.plant
    x = np.zeros(plant.n_states)
    strokes = []
    for k in range(int(seconds / PERIOD)):
        z = dict(zip(plant.output_names, plant.C @ x))
        step = controller.update(Measurement(z["y"], z["y_dot"], z["s"], z["X"]), PERIOD)
        u = np.array([step.coil_voltage, step.base_voltage])
        x = plant.A @ x + plant.B @ u + (plant.disturbance * impulse_Ns / PERIOD if k == 0 else 0.0)
        strokes.append(plant.output_row("s") @ x)
    return np.asarray(strokes)


def test_unconstrained_it_is_the_lqr(rig, controller):
    """A state whose LQR prediction meets every limit: no correction, the LQR's command exactly."""
    lqr = build_controller(rig, "mmam", STROKE_AWARE_WEIGHTS)
    m = Measurement(1e-6, 0.0, 0.0, 0.0)
    a, b = controller.update(m, PERIOD), lqr.update(m, PERIOD)
    assert (a.coil_voltage, a.base_voltage) == (b.coil_voltage, b.base_voltage)
    assert controller.mpc.stats.solves == 0 and a.note == ""


def test_the_plan_keeps_the_predicted_stroke_and_voltages_within_limits(rig, controller):
    mpc = controller.mpc
    solved = 0
    for x in _states(controller, 40):
        v, reason = mpc.plan(x)
        if reason:
            assert reason.startswith("infeasible")
            continue
        solved += 1
        stroke = mpc.predicted_stroke(x, v)
        assert np.max(np.abs(stroke)) <= mpc.stroke_limit_m * (1 + 1e-9)
        assert mpc.stroke_limit_m == pytest.approx(0.9 * rig.stroke_limit)
    assert solved >= 20 and mpc.stats.solves >= 20  # most of these states need the correction


def test_the_plan_is_the_qp_optimum(controller):
    """The NNLS answer against Clarabel on the same QP (min v'Hv, G v <= h - F x)."""
    import clarabel
    import scipy.sparse as sp

    mpc = controller.mpc
    hess = np.linalg.inv(mpc._minv @ mpc._minv.T)  # H = L L', minv = L'^-1
    g = -(mpc._e_t.T / mpc._row_scale[:, None]) @ np.linalg.inv(mpc._minv)
    compared = 0
    for x in _states(controller, 10, seed=3):
        v, reason = mpc.plan(x)
        slack = mpc._h0 - mpc._f @ x
        if reason or np.all(slack >= 0):
            continue
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        sol = clarabel.DefaultSolver(sp.csc_matrix(np.triu(2 * hess)), np.zeros(v.size), sp.csc_matrix(g), slack,
                                     [clarabel.NonnegativeConeT(g.shape[0])], settings).solve()
        ref = np.asarray(sol.x)
        assert v @ hess @ v == pytest.approx(ref @ hess @ ref, rel=1e-4)
        compared += 1
    assert compared >= 3


@pytest.mark.parametrize("impulse", [0.04, 0.05, 0.06])
def test_it_never_drives_the_modelled_stroke_past_its_limit(rig, controller, impulse):
    """On its own design model; the LQR with the same weights goes past the stop."""
    strokes = _design_model_run(rig, controller, impulse)
    assert np.max(np.abs(strokes)) <= rig.stroke_limit
    assert controller.mpc.stats.solves > 0
    lqr = build_controller(rig, "mmam", STROKE_AWARE_WEIGHTS)
    assert np.max(np.abs(_design_model_run(rig, lqr, impulse))) > rig.stroke_limit


def test_a_failing_solver_falls_back_to_the_lqr_and_says_so(rig, controller):
    lqr = build_controller(rig, "mmam", STROKE_AWARE_WEIGHTS)

    def broken(*_args):
        raise np.linalg.LinAlgError("made to fail")

    controller.mpc.solver = broken
    m = Measurement(4e-3, 0.05, 3e-3, 0.0)
    a, b = controller.update(m, PERIOD), lqr.update(m, PERIOD)
    assert controller.mpc.stats.solves == 1 and controller.mpc.stats.fallbacks == 1
    assert (a.coil_voltage, a.base_voltage) == (b.coil_voltage, b.base_voltage)
    assert a.note.startswith("fallback to LQR: solver failed: LinAlgError: made to fail")
    assert np.all(np.isfinite([a.coil_voltage, a.base_voltage]))


def test_a_solve_past_its_budget_is_discarded(rig):
    ticks = iter(np.arange(0.0, 10.0, 1e-3))  # every clock read 1 ms later: each solve "takes" 1 ms
    ctrl = build_controller(rig, "stroke_aware", STROKE_AWARE_WEIGHTS)
    ctrl.mpc.clock = lambda: float(next(ticks))
    lqr = build_controller(rig, "mmam", STROKE_AWARE_WEIGHTS)
    m = Measurement(4e-3, 0.05, 3e-3, 0.0)
    a, b = ctrl.update(m, PERIOD), lqr.update(m, PERIOD)
    assert (a.coil_voltage, a.base_voltage) == (b.coil_voltage, b.base_voltage)
    assert "fallback to LQR: solve took 1000 us > budget 500 us" in a.note
    summary = ctrl.mpc.stats.summary()
    assert summary["fallbacks"] == 1 and summary["max_us"] == pytest.approx(1000.0)


def test_an_infeasible_state_falls_back(controller):
    """Stroke already past the margin and moving out at 1 m/s: no input keeps it in."""
    x = np.zeros(controller.plant.n_states + 1)
    x[6], x[7] = 0.0046, 1.0
    v, reason = controller.mpc.plan(x)
    assert reason == "infeasible: the stroke cannot be kept within the margin" and not np.any(v)


def test_timing_line_and_settings_checks(controller):
    for x in _states(controller, 5):
        controller.mpc.correction(x)
    line = controller.timing_line()
    assert line.startswith("stroke_aware: ") and "p50" in line and "p99" in line and "max" in line
    with pytest.raises(DesignError, match="blocks: must be positive integers"):
        MpcSettings(blocks=(1, 0))
    with pytest.raises(DesignError, match=r"stroke_margin: must be in \(0, 1\]"):
        MpcSettings(stroke_margin=1.5)
    with pytest.raises(DesignError, match="budget_s: must be a finite time > 0 s"):
        MpcSettings(budget_s=float("inf"))


def test_it_needs_the_free_proof_mass_design(rig):
    from mmam_controller.mpc import StrokeAwareMpc

    base = build_controller(rig, "base_integral", STROKE_AWARE_WEIGHTS)
    with pytest.raises(DesignError, match="stroke_aware: needs an integral design with the proof mass free"):
        StrokeAwareMpc(base.gain, rig.stroke_limit, (10.0,))


def test_with_a_reference_the_plan_meets_the_same_constraints_with_the_feed_forward(controller):
    """In deviation coordinates, with a feed-forward u_ff: G v <= h - F (x - x_ref) - offset(u_ff)."""
    from mmam_controller.reference import Reference

    mpc = controller.mpc
    g = -(mpc._e_t.T / mpc._row_scale[:, None]) @ np.linalg.inv(mpc._minv)
    u_ff = controller.reference_model.feed_forward(Reference(0.0, 0.05))  # 0.05 m/s: 6.2 V of V_b
    assert u_ff[1] > 5.0
    offset = np.concatenate([np.zeros(2 * len(mpc.stroke_steps)), np.tile(u_ff, len(mpc.settings.blocks)),
                             -np.tile(u_ff, len(mpc.settings.blocks))])
    solved = 0
    for x in _states(controller, 40, seed=4):
        v, reason = mpc.plan(x, u_ff)
        if reason:
            continue
        solved += 1
        assert np.all(g @ v <= mpc._h0 - mpc._f @ x - offset + 1e-9 * np.abs(mpc._h0))
    assert solved >= 20


def test_it_tracks_a_step_and_keeps_the_modelled_stroke_within_its_limit(rig, controller):
    """A 1 in step of the setpoint on the design model: the LQR with the same weights goes past the stop.

    After 6 s the tip is within 1 % of the step: the slowest pole (0.9986 per period, the
    integral's) leaves about e^-4.2 of a transient that is a fraction of the step (measured
    0.3 %); the bound is not a float-last-bits matter."""
    from mmam_common.rig.units import INCH_M
    from mmam_controller.reference import Reference

    reference = Reference(1.0 * INCH_M, 0.0)

    def run(ctrl):
        plant = ctrl.plant
        x = np.zeros(plant.n_states)
        strokes, ys = [], []
        for _ in range(int(6.0 / PERIOD)):
            z = dict(zip(plant.output_names, plant.C @ x))
            step = ctrl.update(Measurement(z["y"], z["y_dot"], z["s"], z["X"]), PERIOD, reference)
            x = plant.A @ x + plant.B @ np.array([step.coil_voltage, step.base_voltage])
            strokes.append(plant.output_row("s") @ x)
            ys.append(plant.output_row("y") @ x)
        return np.abs(strokes).max(), ys[-1]

    stroke, y_end = run(controller)
    assert stroke <= rig.stroke_limit and controller.mpc.stats.solves > 0
    assert abs(y_end - reference.position_m) <= 0.01 * reference.position_m
    lqr_stroke, _ = run(build_controller(rig, "mmam", STROKE_AWARE_WEIGHTS))
    assert lqr_stroke > rig.stroke_limit
