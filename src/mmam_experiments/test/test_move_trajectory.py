"""The two-degree-of-freedom tracker of the moves: its near-time-optimal feed-forward respects its
margins and is the design model's own trajectory; the controller core applies it; the tracked
move on the linear plant arrives with its plan, and no earlier than the certified bound."""

import dataclasses

import numpy as np
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.controller import Measurement
from mmam_controller.designs import build_controller, default_weights
from mmam_controller.reference import Reference, ReferenceModel, SetpointError, check_setpoint
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies import moves
from mmam_experiments.studies.bound import bound_problem
from mmam_experiments.studies.move_bound import earliest_arrival, move_tolerance_m, solve_move_bound
from mmam_experiments.studies.move_trajectory import (
    DEFAULT_MARGINS,
    TrajectoryMargins,
    design_problem,
    plan_optimal_move,
)

RIG = load_rig_parameters()
DESIGN = moves.DESIGNS["lqr_move_optimal"]
PLANT = build_controller(RIG, DESIGN.mode, DESIGN.weights).plant
TRAVEL_M = 12 * INCH_M
SHORT = dataclasses.replace(DEFAULT_MARGINS, horizon_s=1.2)
"""A 1.2 s horizon for the 0.5 in move (planned arrival 0.35 s): the same problem, smaller LPs."""


def _plan(distance_m, margins=SHORT):
    return plan_optimal_move(PLANT, distance_m, coil_limit_v=RIG.coil_command_limit,
                             base_limit_v=RIG.base_command_limit, stroke_limit_m=RIG.stroke_limit,
                             travel_m=TRAVEL_M, margins=margins)


@pytest.fixture(scope="module")
def half_inch():
    return _plan(0.5 * INCH_M)


def test_the_feed_forward_respects_its_margins_and_is_the_design_models_trajectory(half_inch):
    move, d = half_inch, 0.5 * INCH_M
    m = SHORT
    assert np.max(np.abs(move.inputs)) <= m.voltage_fraction * 10.0 * (1 + 1e-6)
    assert np.max(np.abs(move.stroke_m)) <= m.stroke_fraction * RIG.stroke_limit * (1 + 1e-6)
    # Slew: a full swing over the margin range takes at least slew_s (from 0 V and back to 0 V).
    swing = np.abs(np.diff(move.inputs, axis=0, prepend=0.0, append=0.0))
    assert np.max(swing) <= 2 * m.voltage_fraction * 10.0 * move.period_s / m.slew_s * (1 + 1e-6)
    # Inside the narrowed band from the arrival on; at rest at the distance at the end.
    assert np.max(np.abs(move.y_m[move.arrive_index:] - d)) <= m.band_fraction * move_tolerance_m(d) * (1 + 1e-6)
    assert np.abs(move.y_m[move.arrive_index - 1] - d) > m.band_fraction * move_tolerance_m(d) * (1 - 1e-6)
    rest = np.zeros(PLANT.n_states)
    rest[PLANT.state_names.index("X")] = d
    assert np.max(np.abs(move.states[-1] - rest)) < 1e-8
    # x*(k+1) = A x*(k) + B u*(k) from rest, and the tip is the model's output row.
    assert np.all(move.states[0] == 0.0)
    np.testing.assert_allclose(move.states[1:], move.states[:-1] @ PLANT.A.T + move.inputs @ PLANT.B.T, atol=1e-15)
    np.testing.assert_allclose(move.y_m, move.states @ PLANT.output_row("y"), atol=1e-15)


def test_the_margins_cost_time_the_unmargined_design_model_does_not(half_inch):
    # Wider limits can only arrive earlier: the same bisection on the same model without margins
    # (full voltage, stroke and band, no slew) is a lower bound of the margined plan's arrival.
    full = dataclasses.replace(SHORT, voltage_fraction=1.0, stroke_fraction=1.0, band_fraction=1.0)
    problem = design_problem(PLANT, coil_limit_v=RIG.coil_command_limit, base_limit_v=RIG.base_command_limit,
                             stroke_limit_m=RIG.stroke_limit, margins=full)
    d = 0.5 * INCH_M
    unmargined, *_ = earliest_arrival(problem, d, half_inch.inputs.shape[0], move_tolerance_m(d))
    assert unmargined < half_inch.arrive_index


def test_the_feed_forward_alone_moves_the_three_mode_plant_into_the_band(half_inch):
    # The design model keeps 2 of the 3 modes (the third carries 0.14 % of the tip, Section 6):
    # open loop on the 3-mode plant the plan stays inside the full band, which is twice its own.
    problem = bound_problem(RIG, "mmam")
    x = np.zeros(problem.A.shape[0])
    y = [0.0]
    for u in half_inch.inputs:
        x = problem.A @ x + problem.B @ u
        y.append(problem.c_y @ x)
    d = 0.5 * INCH_M
    assert np.max(np.abs(np.array(y)[half_inch.arrive_index:] - d)) <= move_tolerance_m(d)


def test_bad_margins_distances_and_designs_are_refused():
    with pytest.raises(ExperimentError, match="voltage_fraction: value 1.5 is above the maximum 1.0"):
        TrajectoryMargins(voltage_fraction=1.5)
    with pytest.raises(ExperimentError, match="slew_s: value -0.1 is below the minimum 0.0 s"):
        TrajectoryMargins(slew_s=-0.1)
    with pytest.raises(ExperimentError, match="horizon_s: expected a number"):
        TrajectoryMargins(horizon_s=True)
    with pytest.raises(ExperimentError, match="distance_m: must be non-zero"):
        _plan(0.0)
    with pytest.raises(ExperimentError, match="distance_m: value nan is not finite"):
        _plan(float("nan"))
    with pytest.raises(ExperimentError, match="cannot arrive within"):
        _plan(4 * INCH_M, dataclasses.replace(SHORT, horizon_s=0.2))
    with pytest.raises(ExperimentError, match="not shaped"):
        moves.MoveDesign("x", "lqr_move", default_weights("lqr_move"), "optimal", "zvd")
    with pytest.raises(ExperimentError, match="reference: 'bang' is not one of"):
        moves.MoveDesign("x", "lqr_move", default_weights("lqr_move"), "bang")


def test_a_planned_reference_carries_the_state_and_feed_forward_into_the_core():
    model = ReferenceModel(PLANT)
    state = tuple(float(i) * 1e-3 for i in range(PLANT.n_states))
    ff = (1.5, -2.5)
    ref = check_setpoint(0.01, 0.0, travel_m=TRAVEL_M, state=state, feed_forward_v=ff)
    assert not ref.is_zero and not Reference(0.0, 0.0, state=(0.0,) * PLANT.n_states).is_zero
    np.testing.assert_array_equal(model.state(ref), state)
    np.testing.assert_array_equal(model.feed_forward(ref), ff)
    with pytest.raises(SetpointError, match="state has 3 entries, the design model 8"):
        model.state(Reference(0.0, 0.0, state=(0.0, 0.0, 0.0)))
    with pytest.raises(SetpointError, match=r"feed_forward_v\[1\] nan is not a finite number"):
        check_setpoint(0.0, 0.0, travel_m=TRAVEL_M, feed_forward_v=(0.0, float("nan")))
    with pytest.raises(SetpointError, match="state is empty"):
        check_setpoint(0.0, 0.0, travel_m=TRAVEL_M, state=())
    # On the trajectory itself (x(k|k) = x*(k), no integral yet) the command is the feed-forward:
    # u = u* - K (x* - x*) - K_I 0. The observer's estimate is set to x* before the update.
    controller = build_controller(RIG, DESIGN.mode, DESIGN.weights)
    plan_state = np.linspace(-1.0, 1.0, PLANT.n_states) * 1e-4
    controller.observer.reset(plan_state)
    z = PLANT.C @ plan_state
    names = dict(zip(PLANT.output_names, z))
    step = controller.update(Measurement(names["y"], names["y_dot"], names["s"], names["X"]), PLANT.dt,
                             Reference(float(PLANT.output_row("y") @ plan_state), 0.0, tuple(plan_state), ff))
    assert (step.coil_voltage, step.base_voltage) == pytest.approx(ff, abs=1e-9)


def test_the_setpoint_stream_is_the_plan_then_the_distance_held():
    d = 2 * INCH_M
    move = moves.design_trajectory(RIG, DESIGN, d)
    stream = moves.setpoints_for(RIG, DESIGN, d, 0.5)
    assert len(stream) == move.inputs.shape[0] + 1
    assert stream[0][0] == 500_000_000 and stream[1][0] - stream[0][0] == 2_000_000
    k = move.arrive_index
    assert stream[k][1].state == tuple(move.states[k]) and stream[k][1].feed_forward_v == tuple(move.inputs[k])
    assert stream[-1][1] == Reference(d, 0.0)


def test_the_tracked_move_arrives_with_its_plan_on_the_linear_plant_and_not_before_the_bound():
    # 2 in on the linear plant with sensor noise: the feedback keeps the tip within the half band
    # the plan leaves it, so the tip enters the full band no later than the plan enters its half
    # (plus a period for the interpolated entry); and no controller beats the certified bound.
    d = 2 * INCH_M
    move = moves.design_trajectory(RIG, DESIGN, d)
    m = moves.run_move_task((DESIGN, "2", None, "", False))[3]
    assert m["arrived"] and m["end_stop_steps"] == 0
    assert m["move_time_s"] <= move.move_time_s + move.period_s
    bound = solve_move_bound(bound_problem(RIG), d, horizon_s=2.0)
    if m["peak_stroke_m"] <= RIG.stroke_limit:
        assert m["move_time_s"] >= bound.move_time_s - 0.002
