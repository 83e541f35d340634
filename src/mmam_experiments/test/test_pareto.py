"""The Pareto tuner (issue 15): margins in closed form, the front and pick rules, the parameter
file the controller loads, and a small tuning whose pick meets its constraints through the graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from mmam_common.params import load_rig_parameters
from mmam_controller.design import DesignError, LqrWeights, paper_weights, pareto_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.pareto import (
    GAIN_MARGIN_DB,
    SPECTRAL_RADIUS_MAX,
    Candidate,
    design_checks,
    input_gain_margins,
    pareto_front,
    pick,
    run_pareto,
    write_parameter_file,
)

LIMIT = 0.18 * 0.0254


def test_gain_margins_of_scalar_loops_in_closed_form():
    """x+ = a x + b u, u = -k x: stable for g in ((a - 1)/(b k), (a + 1)/(b k))."""
    one = np.array([[1.0]])
    # a = 1, b = 1, k = 0.5: g in (0, 4): up 4, down capped at 1/100 -> 20 log10(4).
    assert input_gain_margins(one, one, np.array([[0.5]]))[0] == pytest.approx(20 * math.log10(4), rel=1e-9)
    # a = 0.5, k = 1: g in (-0.5, 1.5): 20 log10(1.5).
    assert input_gain_margins(0.5 * one, one, one)[0] == pytest.approx(20 * math.log10(1.5), rel=1e-9)
    # a = 1.5, k = 1: g in (0.5, 2.5): min(2.5, 1/0.5) = 2.
    assert input_gain_margins(1.5 * one, one, one)[0] == pytest.approx(20 * math.log10(2.0), rel=1e-9)
    # Two inputs: the other loop stays closed while one is scaled.
    a = np.diag([1.0, 1.0])
    b = np.eye(2)
    k = np.diag([0.5, 1.0])
    up = input_gain_margins(a, b, k)
    assert up == pytest.approx([20 * math.log10(4), 20 * math.log10(2)], rel=1e-9)


def test_design_checks_pass_the_tune_weights_and_name_a_failure():
    rig = load_rig_parameters()
    rho, margins, reason = design_checks(rig, LqrWeights(q1=1.0, q2=1.74, q3=0.356, q4=0.537, r1=1.54, r2=0.0632))
    assert reason == "" and rho <= SPECTRAL_RADIUS_MAX and min(margins) >= GAIN_MARGIN_DB
    _, _, reason = design_checks(rig, LqrWeights(q1=0.0, q2=0.0, q3=0.0, q4=0.0, r1=1.0, r2=1.0))
    assert reason.startswith("design: ")


def _c(label, rms, stroke, reason=""):
    return Candidate(label, paper_weights("mmam"), median_rms_m=rms, peak_stroke_m=stroke, reason=reason)


def test_front_and_pick_rules():
    cands = [_c("a", 1.0, 0.5 * LIMIT), _c("b", 0.8, 0.8 * LIMIT), _c("c", 0.9, 0.85 * LIMIT),
             _c("d", 0.7, 0.95 * LIMIT), _c("e", 0.1, 0.1 * LIMIT, reason="gain margin")]
    front = pareto_front(cands)
    assert [c.label for c in front] == ["a", "b", "d"]  # c is dominated by b; e is infeasible
    assert pick(front, LIMIT).label == "b"  # d is beyond 90 % of the stroke
    with pytest.raises(ExperimentError, match="no front point keeps the peak stroke within 90 %"):
        pick([_c("d", 0.7, 0.95 * LIMIT)], LIMIT)


def test_the_parameter_file_round_trips_and_the_node_loads_it(tmp_path, graph):
    from mmam_controller.controller_node import ControllerNode

    chosen = Candidate("c1", LqrWeights(q1=1.0, q2=0.5, q3=0.25, q4=0.125, r1=2.0, r2=0.03))
    path = tmp_path / "lqr_pareto.yaml"
    write_parameter_file(path, chosen, "test")
    assert pareto_weights(str(path)) == chosen.weights
    import yaml

    values = yaml.safe_load(path.read_text())["controller"]["ros__parameters"]
    node = graph.add(ControllerNode(**graph.node_kwargs,
                                    parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
    assert node.core.mode == "lqr_pareto" and node.core.gain.weights == chosen.weights
    (tmp_path / "bad.yaml").write_text("controller: {}\n")
    with pytest.raises(DesignError, match="lqr_pareto parameter file .*bad.yaml: cannot be read"):
        pareto_weights(str(tmp_path / "bad.yaml"))


def test_the_committed_pick_is_a_valid_design():
    rig = load_rig_parameters()
    _, _, reason = design_checks(rig, pareto_weights())
    assert reason == ""


def test_a_small_tuning_and_its_pick_through_the_graph(tmp_path):
    """Two sampled candidates and the two references on one case of 2 s; the pick re-simulated
    through the in-process node graph (mode lqr_pareto) keeps the stroke within 90 % of the limit
    it was picked for, off the stops, and the commands within 10 V."""
    from mmam_experiments.ensemble import Variant, sample_cases
    from mmam_experiments.impulse_experiment import run_graph_experiment

    result = run_pareto(2, 1, jobs=1, progress=False, duration_s=2.0)
    chosen = result["pick"]
    assert chosen.feasible and chosen in result["front"]
    assert chosen.spectral_radius <= SPECTRAL_RADIUS_MAX and min(chosen.gain_margins_db) >= GAIN_MARGIN_DB
    sample = sample_cases(1)[0]
    case = sample.case(Variant("pick", "lqr_pareto", chosen.weights), tmp_path, 2.0)  # the tuner's case
    run = run_graph_experiment(case)
    m, series = run["metrics"], run["series"]
    rig = load_rig_parameters()
    assert m["peak_stroke_m"] <= 0.9 * rig.stroke_limit
    assert np.max(np.abs(series["stroke"])) < rig.stroke_limit
    assert m["peak_vm_v"] <= rig.coil_command_limit and m["peak_vb_v"] <= rig.base_command_limit
    assert run["watchdog_steps"] == 0
