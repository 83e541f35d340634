"""The closed loop of the node cores against the graph, and what the ensemble shows.

The graph comparisons are bitwise: the stamp-order rule of the estimator and the start-up
handshake make a lockstep run repeatable, so the same case gives the same numbers whichever way
it runs. Properties of the sensitive saturated loops are asserted over seeded families of cases
(medians, counts), never on one trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from mmam_controller.design import paper_weights
from mmam_experiments.analysis import series_from_messages
from mmam_experiments.case import ImpulseCase, paper_case
from mmam_experiments.closed_loop import run_case
from mmam_experiments.studies.ensemble import Variant, sample_cases

COMPARED = ("t", "y", "y_dot", "stroke", "base_position", "coil_voltage", "base_voltage",
            "estimate_t", "estimate_y", "estimate_y_dot", "vision_t", "vision_y")


def assert_same_series(core, other):
    for key in COMPARED:
        np.testing.assert_array_equal(core[key], other[key], err_msg=key)


@pytest.mark.graph
@pytest.mark.parametrize("mode", ["base_integral", "mmam"])
def test_closed_loop_equals_the_in_process_graph_bit_for_bit(mode):
    from mmam_experiments.runners.impulse_experiment import run_graph_experiment

    case = paper_case(mode, strike_time_s=0.2, duration_s=0.6)
    graph = run_graph_experiment(case)
    assert graph["watchdog_steps"] == 0
    core = run_case(case)
    assert_same_series(core.series, graph["series"])
    assert core.metrics["peak_y_m"] == graph["metrics"]["peak_y_m"] > 1e-3


@pytest.mark.graph
@pytest.mark.slow
def test_closed_loop_equals_the_six_process_graph_bit_for_bit(tmp_path):
    from mmam_bag.reader import read_messages
    from mmam_experiments.runners.run_graph import run_graph_case

    case = paper_case("mmam", strike_time_s=0.2, duration_s=0.6, lvdt_seed=11, accel_seed=12, vision_seed=13)
    result = run_graph_case(case, tmp_path / "run", log=lambda _line: None)
    assert result.ok, result.errors
    grouped: dict[str, list] = {}
    for record in read_messages(result.bag):
        grouped.setdefault(record.topic, []).append(record.message)
    series = series_from_messages(grouped["/mmam/truth"], grouped["/mmam/command"], vision=grouped["/mmam/vision"],
                                  estimates=grouped["/mmam/estimate"])
    assert_same_series(run_case(case).series, series)


@pytest.mark.slow
def test_integral_action_reduces_the_stiction_steady_state_error_over_the_family(tmp_path):
    # Section 6.1: stiction and the dead zone leave the base-only loop off target; the
    # integral of y (Eq. 34) removes most of it. Ten cases of the seeded family (strike time,
    # impulse, friction and sensor noise varied), 2.5 s each, the paper's base weights with
    # q4 = 1. Measured: median |error| 2.8 mm (base) and 0.8 mm (integral).
    weights = paper_weights("base")
    base = Variant("base", "base", weights)
    integral = Variant("base_integral", "base_integral", weights.replace(q4=1.0))
    errors = {v.label: [abs(run_case(s.case(v, tmp_path, 2.5)).metrics["steady_state_error_m"])
                        for s in sample_cases(10, seed=7)] for v in (base, integral)}
    base_errors, integral_errors = np.array(errors["base"]), np.array(errors["base_integral"])
    assert np.median(base_errors) > 2e-3
    assert np.median(integral_errors) < 0.5 * np.median(base_errors)
    assert np.count_nonzero(integral_errors < base_errors) >= 8


@pytest.mark.slow
def test_bumpless_start_keeps_the_slide_still_before_the_strike():
    # The estimator starts at rest from the first vision sample and the controller engages
    # once the estimate has converged: no start-up transient reaches the actuators. What is
    # left before the strike is the loop's answer to sensor noise (docs/controller.md).
    seeds = [s.seeds for s in sample_cases(12, seed=3)]
    moved = {}
    for mode in ("base", "mmam"):
        peaks = []
        for lvdt, accel, vision in seeds:
            run = run_case(paper_case(mode, strike_time_s=1.0, duration_s=1.2, lvdt_seed=lvdt, accel_seed=accel,
                                      vision_seed=vision))
            before = run.series["t"] < 1.0
            peaks.append(np.max(np.abs(run.series["base_position"][before])))
            assert run.metrics["waiting_steps"] > 0  # it did wait for the estimate
            assert np.max(np.abs(run.series["estimate_y_dot"][run.series["estimate_t"] < 1.0])) < 0.01
        moved[mode] = np.array(peaks)
    assert np.all(moved["mmam"] < 1e-4)  # within 0.1 mm, every seed
    assert np.median(moved["base"]) < 1e-4


def test_engaging_at_once_brings_back_the_start_up_transient():
    # The same run with engagement at once (engage_position_std = 0) and the estimator's old
    # start (a Kalman update of the initial guess): the base loop answers the start transient.
    from mmam_experiments import closed_loop

    case = paper_case("base", strike_time_s=1.0, duration_s=1.2)
    original = closed_loop.node_parameters

    def old_start(c, **kwargs):
        params = original(c, **kwargs)
        params["controller"]["engage_position_std"] = 0.0
        params["estimator"]["initialise_at_rest"] = False
        return params

    closed_loop.node_parameters = old_start
    try:
        old = run_case(case)
    finally:
        closed_loop.node_parameters = original
    new = run_case(case)
    before = new.series["t"] < 1.0
    old_peak = np.max(np.abs(old.series["estimate_y_dot"][old.series["estimate_t"] < 1.0]))
    new_peak = np.max(np.abs(new.series["estimate_y_dot"][new.series["estimate_t"] < 1.0]))
    assert old_peak > 3 * new_peak
    assert np.max(np.abs(old.series["base_position"][before])) > np.max(np.abs(new.series["base_position"][before]))


def test_a_case_is_validated():
    with pytest.raises(ValueError, match="duration_s: must exceed strike_time_s"):
        paper_case("mmam", duration_s=0.3)
    with pytest.raises(ValueError, match="mode: 'fast' is not one of"):
        ImpulseCase(mode="fast", weights=paper_weights("mmam"))
    with pytest.raises(ValueError, match="impulse_Ns: .* is not finite"):
        paper_case("mmam", impulse_Ns=float("nan"))


def test_the_weights_carry_their_units_and_the_old_keyword_still_works():
    weights = paper_weights("mmam")
    case = ImpulseCase(mode="mmam", weights=weights.replace(units="si"))
    assert case.as_dict()["weight_units"] == "si" and set(case.as_dict()["weights"]) == {"q1", "q2", "q3", "q4", "r1", "r2"}
    assert case.replace(duration_s=2.0).weights.units == "si"
    with pytest.warns(DeprecationWarning, match="ImpulseCase: the weight_units argument is deprecated"):
        old = ImpulseCase(mode="mmam", weights=weights, weight_units="si")
    assert old == case
    with pytest.warns(DeprecationWarning, match="Variant: the weight_units argument is deprecated"):
        assert Variant("m", "mmam", weights, "si").weights == weights.replace(units="si")
