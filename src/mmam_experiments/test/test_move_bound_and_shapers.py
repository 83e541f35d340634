"""The input shapers in closed form, and the time-optimal move bound with its certificate."""

import math

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.bound import BoundProblem, bound_problem
from mmam_experiments.studies.input_shaping import design_shaper, residual_vibration, shape
from mmam_experiments.studies.move_bound import INCH_M, _certificate, move_feasibility, move_tolerance_m, solve_move_bound


@pytest.mark.parametrize("damping", [0.0, 0.02, 0.1])
def test_a_zv_shaper_cancels_its_mode_exactly(damping):
    shaper = design_shaper("zv", 3.2, damping)
    assert sum(shaper.amplitudes) == pytest.approx(1.0, abs=1e-15)
    assert residual_vibration(shaper, 3.2) == pytest.approx(0.0, abs=1e-14)
    # The two impulses' responses of a damped mode cancel after the second, in closed form.
    w = 2 * math.pi * 3.2
    wd = w * math.sqrt(1 - damping**2)
    t = np.linspace(shaper.times_s[1], shaper.times_s[1] + 2.0, 400)
    response = sum(a * np.exp(-damping * w * (t - ti)) * np.sin(wd * (t - ti))
                   for ti, a in zip(shaper.times_s, shaper.amplitudes))
    assert np.max(np.abs(response)) < 1e-12


def test_zvd_is_flat_at_its_mode_and_ei_stays_under_its_tolerance_over_a_wider_band():
    zv, zvd, ei = (design_shaper(k, 3.2, 0.01) for k in ("zv", "zvd", "ei"))
    assert residual_vibration(zvd, 3.2) == pytest.approx(0.0, abs=1e-14)
    h = 1e-4
    assert abs(residual_vibration(zvd, 3.2 + h) - residual_vibration(zvd, 3.2 - h)) / (2 * h) < 1e-3
    # +-10 % frequency error: ZVD and EI leave far less than ZV.
    for f in (2.88, 3.52):
        assert residual_vibration(zvd, f) < 0.5 * residual_vibration(zv, f)
        assert residual_vibration(ei, f) < residual_vibration(zv, f)
    assert residual_vibration(ei, 3.2) <= 0.05 + 1e-3


def test_shape_keeps_the_final_value_and_splits_off_grid_impulses():
    shaper = design_shaper("zv", 3.2, 0.0)  # Td/2 = 0.15625 s: between 2 ms samples
    step = np.ones(200)
    out = shape(step, 0.002, shaper)
    assert out[-1] == pytest.approx(1.0, abs=1e-15)
    assert out[0] == pytest.approx(shaper.amplitudes[0])
    with pytest.raises(ExperimentError, match="reference"):
        shape(np.array([np.nan]), 0.002, shaper)
    with pytest.raises(ExperimentError, match="kind"):
        design_shaper("posicast", 3.0)


def _double_integrator(accel_limit, period):
    """A unit mass pushed by a force limited to ``accel_limit``: the textbook bang-bang move."""
    a = np.array([[1.0, period], [0.0, 1.0]])
    b = np.array([[period**2 / 2], [period]])
    return BoundProblem(A=a, B=b, b_force=np.zeros(2), c_y=np.array([1.0, 0.0]), c_stroke=np.zeros(2),
                        period_s=period, stroke_limit_m=1.0, voltage_limits_v=(accel_limit,), input_names=("u",),
                        plant="double_integrator")


def test_the_bound_of_a_double_integrator_is_the_bang_bang_time():
    accel, distance, tol = 2.0, 0.1, 1e-5
    bound = solve_move_bound(_double_integrator(accel, 0.002), distance, horizon_s=1.0, tolerance_m=tol)
    # Bang-bang: 2 sqrt(D / a); the band lets it arrive up to the time to cover D - tol with a
    # speed it can still stop from inside the band (v^2 / 2a <= 2 tol).
    t_bang = 2 * math.sqrt(distance / accel)
    assert t_bang - 0.02 <= bound.move_time_s <= t_bang + 0.004
    assert bound.certificate_gap < 0 and bound.certificate_residual < 1e-9


def test_the_rig_bound_is_certified_and_its_inputs_meet_every_limit():
    problem = bound_problem(load_rig_parameters())
    distance = 0.5 * INCH_M
    bound = solve_move_bound(problem, distance, horizon_s=1.2)
    assert bound.tolerance_m == move_tolerance_m(distance) == 0.0005
    assert np.max(np.abs(bound.inputs)) <= 10.0 * (1 + 1e-7)
    assert np.max(np.abs(bound.stroke_m)) <= problem.stroke_limit_m * (1 + 1e-7)
    assert np.max(np.abs(bound.y_m[bound.arrive_index:] - distance)) <= bound.tolerance_m * (1 + 1e-6)
    assert bound.certificate_gap < 0 and bound.certificate_residual < 1e-9
    # A move cannot arrive before the slide alone could carry the tip there at full voltage.
    assert 0.1 < bound.move_time_s < 1.0


def test_the_certificate_check_refuses_a_vector_that_proves_nothing():
    problem = bound_problem(load_rig_parameters())
    distance, horizon = 0.5 * INCH_M, 1.2
    bound = solve_move_bound(problem, distance, horizon_s=horizon)
    n_steps = int(round(horizon / problem.period_s))
    feasible, solution, (a, b, n_eq) = move_feasibility(problem, distance, bound.arrive_index - 1, n_steps)
    assert not feasible
    z = np.asarray(solution.z)
    residual, gap = _certificate(a, b, n_eq, z)
    assert residual < 1e-9 and gap < 0
    with pytest.raises(ExperimentError, match="dual cone"):
        _certificate(a, b, n_eq, -z)
    # Without the band's rows (the arrival) the same vector proves nothing: G'z != 0 or h'z >= 0.
    rows = a.shape[0]
    band = 2 * (n_steps - bound.arrive_index + 2)
    cut = z.copy()
    cut[rows - band:] = 0.0
    residual, gap = _certificate(a, b, n_eq, cut)
    assert residual > 1e-6 or gap >= 0
    # And the feasible problem one sample later has a point: no vector can certify it.
    assert move_feasibility(problem, distance, bound.arrive_index, n_steps)[0]


def test_bad_moves_are_refused():
    problem = bound_problem(load_rig_parameters())
    with pytest.raises(ExperimentError, match="distance_m"):
        solve_move_bound(problem, -1.0)
    with pytest.raises(ExperimentError, match="cannot arrive"):
        solve_move_bound(problem, 2.0, horizon_s=0.05)
