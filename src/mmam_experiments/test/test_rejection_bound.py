"""The rejection bound (issue 15): feasible, replayable on the plant core, and never beaten.

Tolerances (docs/beyond_paper.md, "The bound"): Clarabel runs to a relative gap of 1e-9
(``BOUND_TOLERANCE``); the claim "no controller within the limits costs less" is checked with
``COST_TOLERANCE`` = 1e-6 relative slack, 1000 times the gap, so no last digit decides it.
Short windows (0.2-1 s after the strike) keep the suite fast: the bound holds for any window.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import LqrWeights, paper_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.bound import (
    BOUND_TOLERANCE,
    COST_TOLERANCE,
    bound_problem,
    lqr_on_bound_plant,
    simulate_inputs,
    solve_rejection_bound,
    trajectory_cost,
)
from mmam_experiments.studies.rejection_bound import main

PERIOD = 0.002

# Weights of docs/controller.md's tuned table (inputs of the test, not results).
TUNED_MMAM = LqrWeights(q1=1.0, q2=1.74, q3=0.356, q4=0.537, r1=1.54, r2=0.0632)
TUNED_BASE_INTEGRAL = LqrWeights(q1=1.0, q2=0.0, q3=0.00183, q4=0.00735, r1=1.0, r2=0.000194)


@pytest.fixture(scope="module")
def rig():
    return load_rig_parameters()


@pytest.fixture(scope="module")
def bound_1s(rig):
    return solve_rejection_bound(rig, 0.05, 1.0)


def _inputs(series, names):
    return np.column_stack([series[name] for name in names])[:-1]


def _within_limits(problem, y_stroke, u):
    _, stroke = y_stroke
    lim = np.asarray(problem.voltage_limits_v)
    return bool(np.all(np.abs(stroke) <= problem.stroke_limit_m * (1 + 1e-9)) and np.all(np.abs(u) <= lim + 1e-12))


def test_the_bound_is_feasible_and_its_dual_certifies_it(rig, bound_1s):
    b = bound_1s
    problem = bound_problem(rig)
    assert b.series["t"].size == 501 and b.horizon_s == pytest.approx(1.0)
    assert np.max(np.abs(b.series["stroke"])) <= rig.stroke_limit * (1 + 1e-6)
    assert np.max(np.abs(b.series["V_m"])) <= rig.coil_command_limit
    assert np.max(np.abs(b.series["V_b"])) <= rig.base_command_limit
    assert b.lower_bound_m2 <= b.cost_m2
    assert (b.cost_m2 - b.lower_bound_m2) / b.cost_m2 < 1e3 * BOUND_TOLERANCE
    assert b.rms_y_m == pytest.approx(np.sqrt(b.cost_m2 / 501), rel=1e-12)
    # The constraints act at 0.05 N s: the stroke reaches its limit.
    assert np.max(np.abs(b.series["stroke"])) > 0.999 * rig.stroke_limit
    y, _ = simulate_inputs(problem, _inputs(b.series, problem.input_names), 0.05)
    assert trajectory_cost(y) == pytest.approx(b.cost_m2, rel=1e-12)


def test_the_optimal_inputs_replay_on_the_plant_core(rig, bound_1s):
    """Open loop through PlantSimulator (linear): the same y, so the bound is reachable there."""
    from mmam_experiments.simulation import plant_options
    from mmam_plant_sim.simulator import PlantSimulator

    sim = PlantSimulator(rig, n_modes=3, options=plant_options("linear"), clamp_proof_mass=False)
    y0 = sim.outputs().tip_position
    y, s = [0.0], [0.0]
    for k in range(500):
        out = sim.step(PERIOD, bound_1s.series["V_m"][k], bound_1s.series["V_b"][k], 0.05 / PERIOD if k == 0 else 0.0)
        y.append(out.tip_position - y0)
        s.append(out.stroke)
    np.testing.assert_allclose(y, bound_1s.series["y"], rtol=0, atol=1e-9 * np.max(np.abs(y)))
    assert trajectory_cost(np.asarray(y)) == pytest.approx(bound_1s.cost_m2, rel=1e-6)
    assert np.max(np.abs(s)) <= rig.stroke_limit * (1 + 1e-6)


@pytest.mark.parametrize(
    ("plant", "mode", "weights", "impulse"),
    [
        ("mmam", "mmam", paper_weights("mmam"), 0.05),
        ("mmam", "mmam", TUNED_MMAM, 0.05),
        ("mmam", "mmam", TUNED_MMAM, 0.04),
        ("clamped", "base", paper_weights("base"), 0.05),
        ("clamped", "base_integral", TUNED_BASE_INTEGRAL, 0.06),
    ],
)
def test_no_lqr_design_within_the_limits_beats_the_bound(rig, plant, mode, weights, impulse):
    horizon = 1.0
    bound = solve_rejection_bound(rig, impulse, horizon, plant=plant)
    run = lqr_on_bound_plant(rig, mode, weights, impulse, horizon)
    problem = bound_problem(rig, plant)
    u = _inputs(run, problem.input_names)
    assert run["y"].size == bound.series["y"].size
    assert _within_limits(problem, (run["y"], run["stroke"]), u)  # the claim is about such controllers
    cost = trajectory_cost(run["y"])
    assert cost >= bound.lower_bound_m2 * (1 - COST_TOLERANCE)
    # Its inputs replayed open loop are one feasible point of the QP with the same cost.
    y, _ = simulate_inputs(problem, u, impulse)
    assert trajectory_cost(y) == pytest.approx(cost, rel=1e-9)


def test_feasible_mixtures_and_perturbations_cost_no_less(rig, bound_1s):
    """Any input sequence inside the limits (convex mixtures with the LQR's, and seeded random
    perturbations that stay feasible) costs at least the bound."""
    problem = bound_problem(rig)
    u_star = _inputs(bound_1s.series, problem.input_names)
    lqr = lqr_on_bound_plant(rig, "mmam", TUNED_MMAM, 0.05, 1.0)
    u_lqr = _inputs(lqr, problem.input_names)
    rng = np.random.default_rng(15)
    checked = 0
    candidates = [(1 - a) * u_star + a * u_lqr for a in (0.01, 0.1, 0.5, 0.9)]
    lim = np.asarray(problem.voltage_limits_v)
    for scale in (1e-3, 1e-2, 1e-1):
        for _ in range(4):
            candidates.append(np.clip(0.99 * u_star + scale * rng.standard_normal(u_star.shape), -lim, lim))
    for u in candidates:
        y, s = simulate_inputs(problem, u, 0.05)
        if not _within_limits(problem, (y, s), u):
            continue
        checked += 1
        assert trajectory_cost(y) >= bound_1s.lower_bound_m2 * (1 - COST_TOLERANCE)
    assert checked >= 6


def test_sparse_and_condensed_formulations_agree(rig):
    sparse = solve_rejection_bound(rig, 0.05, 0.2)
    condensed = solve_rejection_bound(rig, 0.05, 0.2, formulation="condensed")
    assert condensed.cost_m2 == pytest.approx(sparse.cost_m2, rel=1e-5)
    assert sparse.n_variables == 100 * (2 + 10) and condensed.n_variables == 100 * 2


def test_the_bound_is_homogeneous_and_its_limits_bind(rig):
    """The QP is homogeneous: impulse, stroke and voltage limits all scaled by c scale the cost
    by c^2 (closed form). Relaxing the stroke limit lowers the cost: the stroke binds."""
    problem = bound_problem(rig)
    base = solve_rejection_bound(rig, 0.05, 0.5, problem=problem)
    doubled = dataclasses.replace(problem, stroke_limit_m=2 * problem.stroke_limit_m,
                                  voltage_limits_v=tuple(2 * v for v in problem.voltage_limits_v))
    scaled = solve_rejection_bound(rig, 0.1, 0.5, problem=doubled)
    assert scaled.cost_m2 / base.cost_m2 == pytest.approx(4.0, rel=1e-5)
    relaxed = solve_rejection_bound(rig, 0.05, 0.5, problem=dataclasses.replace(
        problem, stroke_limit_m=3 * problem.stroke_limit_m))
    assert relaxed.cost_m2 < 0.9 * base.cost_m2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"impulse_Ns": 0.0}, "impulse_Ns: must be a finite number > 0"),
        ({"impulse_Ns": float("nan")}, "impulse_Ns: must be a finite number > 0"),
        ({"horizon_s": 0.002}, "horizon_s: must hold at least 2 periods"),
        ({"plant": "rigid"}, "plant: 'rigid' is not one of mmam, clamped"),
        ({"formulation": "dense"}, "formulation: 'dense' is not one of sparse, condensed"),
    ],
)
def test_bad_arguments_are_refused(rig, kwargs, match):
    with pytest.raises(ExperimentError, match=match):
        solve_rejection_bound(rig, **{"impulse_Ns": 0.05, "horizon_s": 0.1, **kwargs})


def test_command_line(capsys, usage_error):
    assert main(["--horizon", "0.3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bound"]["status"] == "Solved" and doc["bound"]["horizon_s"] == pytest.approx(0.3)
    assert doc["bound"]["lower_bound_m2"] <= doc["bound"]["cost_m2"]
    assert main(["--horizon", "0.3", "--compare", "x:mmam", "--plant", "clamped", "--plot", "/dev/null/x.png"]) == 2
    assert "runs another plant" in capsys.readouterr().err
    assert "argument --impulse: must be in" in usage_error(main, ["--impulse", "-1"])
