"""The Pareto tuner (issue 15): margins in closed form, the front and pick rules, the parameter
file the controller loads, and a small tuning whose pick meets its constraints through the graph."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import DesignError, LqrWeights, paper_weights, pareto_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies import pareto
from mmam_experiments.studies.pareto import (
    GAIN_MARGIN_DB,
    SPECTRAL_RADIUS_MAX,
    Candidate,
    design_checks,
    input_gain_margins,
    near_front,
    pareto_front,
    pick,
    run_pareto,
)
from mmam_experiments.studies.pareto_io import write_parameter_file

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


@pytest.mark.graph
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


@pytest.mark.graph
def test_a_small_tuning_and_its_pick_through_the_graph(tmp_path):
    """Two sampled candidates and the two references on one case of 2 s; the pick re-simulated
    through the in-process node graph (mode lqr_pareto) keeps the stroke within 90 % of the limit
    it was picked for, off the stops, and the commands within 10 V."""
    from mmam_experiments.runners.impulse_experiment import run_graph_experiment
    from mmam_experiments.studies.ensemble import Variant, sample_cases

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


# --- The confirmation stage (--confirm-cases): synthetic ensembles, closed-form expectations ---

# Per candidate and case of a synthetic ensemble: (rms y [m], peak stroke as a fraction of the limit,
# end-stop steps). Case 0 is the screening case; the confirmation sees cases 0..2.
SYNTHETIC = {
    "a": [(1.0, 0.70, 0), (1.0, 0.95, 0), (1.0, 0.70, 0)],  # the screening pick; beyond 90 % over 3 cases
    "b": [(1.1, 0.60, 0), (1.1, 0.60, 0), (1.1, 0.60, 0)],  # on the screening front; stays
    "c": [(1.3, 0.70, 0), (0.5, 0.70, 0), (0.5, 0.70, 0)],  # beaten by b by > 5 % in both: not confirmed
    "d": [(1.12, 0.62, 0), (0.9, 0.62, 0), (0.9, 0.62, 0)],  # within 5 % of b: confirmed, and the new pick
    "f": [(1.03, 0.72, 0), (1.03, 1.10, 3), (1.03, 0.72, 0)],  # within 5 % of a; hits a stop over 3 cases
    "e": [(0.1, 0.10, 0)] * 3,  # failed a design check: never simulated
}


class _FakeEnsemble:
    def __init__(self, variants, n, calls):
        calls.append(([v.label for v in variants], n))
        self.metrics = {v.label: [{"rms_y_m": r, "peak_stroke_m": s * LIMIT, "end_stop_steps": k}
                                  for r, s, k in SYNTHETIC[v.label][:n]] for v in variants}


@pytest.fixture
def fake_ensemble(monkeypatch):
    calls: list = []
    monkeypatch.setattr(pareto, "run_ensemble", lambda variants, n, **_: _FakeEnsemble(variants, n, calls))
    return calls


def _screened(labels=("a", "b", "c", "d", "f", "e")):
    rig = load_rig_parameters()
    cands = [Candidate(x, LqrWeights(q1=1.0, q2=0.1 * (i + 1), q3=0.5, q4=0.5, r1=1.0, r2=0.01),
                       reason="gain margin < 6 dB" if x == "e" else "") for i, x in enumerate(labels)]
    pareto._simulate(rig, [c for c in cands if c.feasible], 1, seed=0, jobs=1, progress=False, duration_s=5.0)
    return cands


def test_near_front_keeps_the_front_and_the_points_within_the_tolerance():
    cands = [_c("a", 1.0, 0.5 * LIMIT), _c("b", 0.8, 0.8 * LIMIT), _c("b2", 0.8, 0.85 * LIMIT),
             _c("n", 0.83, 0.82 * LIMIT), _c("far", 0.9, 0.9 * LIMIT), _c("x", 0.1, 0.1, reason="radius")]
    assert [c.label for c in pareto_front(cands)] == ["a", "b"]
    # tolerance 0: the front plus b2 (tied with b in rms, so not beaten in both); n and far are beaten.
    assert [c.label for c in near_front(cands, 0.0)] == ["a", "b", "b2"]
    # 5 %: n is within 5 % of b in rms (0.83 < 0.84), so kept; far (0.9 > 0.84, 0.9 L > 0.84 L) is not.
    assert [c.label for c in near_front(cands, 0.05)] == ["a", "b", "n", "b2"]
    assert [c.label for c in near_front(cands, 0.2)] == ["a", "b", "n", "b2", "far"]
    with pytest.raises(ExperimentError, match="tolerance must be finite and >= 0"):
        near_front(cands, -0.1)


def test_the_confirmation_re_simulates_the_near_front_and_picks_on_it(fake_ensemble):
    screened = _screened()
    assert [c.label for c in pareto_front(screened)] == ["b", "a"]  # d, f, c dominated on the screening case
    assert pick(pareto_front(screened), LIMIT).label == "a"
    fake_ensemble.clear()
    result = run_pareto(n_cases=1, confirm_cases=3, screening=screened, jobs=1, progress=False,
                        confirm_tolerance=0.05)
    # One confirmation ensemble: the near-front (a, b, d, f), over 3 cases; c and e not re-run.
    assert fake_ensemble == [(["b", "d", "a", "f"], 3)]
    by = {c.label: c for c in result["confirmed"]}
    assert by["a"].median_rms_m == 1.0 and by["a"].peak_stroke_m == pytest.approx(0.95 * LIMIT)
    assert by["a"].feasible and by["a"].n_cases == 3
    assert by["d"].median_rms_m == 0.9 and by["d"].peak_stroke_m == pytest.approx(0.62 * LIMIT)
    assert by["f"].reason == "peak stroke 0.198 in, 3 steps on a stop over 3 cases"
    assert [c.label for c in result["front"]] == ["b", "d"]  # a is beaten by d; f is infeasible
    assert result["pick"].label == "d" and result["screening_pick"].label == "a"
    # The screened candidates keep their screening numbers.
    assert {c.label: c.median_rms_m for c in result["candidates"] if c.feasible}["d"] == 1.12
    assert result["pick_error"] == ""
    # Confirmed results of an earlier run are reused (same label, weights, cases): nothing re-run
    # but what is new; a 30 % margin now also takes c (beaten by b by 18 % and 17 %).
    fake_ensemble.clear()
    again = run_pareto(n_cases=1, confirm_cases=3, screening=screened, jobs=1, progress=False, confirm_tolerance=0.3,
                       reuse=result["confirmed"])
    assert fake_ensemble == [(["c"], 3)]
    assert {c.label: c.median_rms_m for c in again["confirmed"]} == {"b": 1.1, "d": 0.9, "a": 1.0, "f": 1.03, "c": 0.5}
    assert again["pick"].label == "c"  # over 3 cases c is best (median 0.5 at 70 % of the stroke)
    fake_ensemble.clear()
    run_pareto(n_cases=1, confirm_cases=3, screening=screened, jobs=1, progress=False, confirm_tolerance=0.05,
               reuse=[dataclasses.replace(c, n_cases=2) for c in result["confirmed"]])
    assert fake_ensemble == [(["b", "d", "a", "f"], 3)]  # other cases: not reused


def test_the_confirmation_says_when_no_confirmed_point_keeps_90_percent(fake_ensemble):
    screened = _screened(("a", "f"))  # a ends at 95 % of the limit, f on a stop
    result = run_pareto(n_cases=1, confirm_cases=3, screening=screened, jobs=1, progress=False,
                        confirm_tolerance=0.05)
    assert result["pick"] is None and [c.label for c in result["front"]] == ["a"]
    assert result["pick_error"].startswith("pareto: no front point keeps the peak stroke within 90 %")
    assert result["pick_error"].endswith("after the confirmation over 3 cases")
    with pytest.raises(ExperimentError, match="the confirmation needs more cases than the screening, got 1 <= 1"):
        run_pareto(n_cases=1, confirm_cases=1, screening=screened, jobs=1, progress=False)


def test_pareto_tune_confirms_a_screening_file_and_writes_strict_json(fake_ensemble, tmp_path, capsys):
    import json

    from mmam_experiments.studies.pareto_tune import main

    screened = _screened()
    screened[0].gain_margins_db = (-math.inf, 7.0)  # a non-finite value: null in the file, -inf read back
    path = tmp_path / "screen.json"
    path.write_text(json.dumps({"candidates": [c.to_dict() for c in screened], "n_cases": 1, "seed": 0,
                                "generations": 1}))
    assert main(["--screening", str(path), "--confirm-cases", "3", "--confirm-tolerance", "0.05",
                 "--out", str(tmp_path / "out"), "--json", "--quiet", "--jobs", "1"]) == 0
    doc = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert doc["pick"]["label"] == "d" and doc["screening_pick"]["label"] == "a"
    assert [c["label"] for c in doc["confirmed"]] == ["b", "d", "a", "f"] and doc["confirm_cases"] == 3
    assert pareto_weights(str(tmp_path / "out" / "lqr_pareto.yaml")) == screened[3].weights
    assert "--confirm-cases 3" in (tmp_path / "out" / "lqr_pareto.yaml").read_text().splitlines()[0]
    assert (tmp_path / "out" / "pareto.png").stat().st_size > 0
    again = Candidate.from_dict(doc["candidates"][0])
    assert again.gain_margins_db == (-math.inf, 7.0) and again.weights == screened[0].weights
    # Bad use is refused with one clear line.
    assert main(["--screening", str(path), "--out", str(tmp_path / "o2")]) == 2
    assert "--screening only makes sense with --confirm-cases" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text('{"candidates": [{"label": 1}]}')
    assert main(["--screening", str(tmp_path / "bad.json"), "--confirm-cases", "3", "--out", str(tmp_path / "o3")]) == 2
    assert "cannot be read as a pareto.json" in capsys.readouterr().err


def test_a_small_confirmation_on_the_real_closed_loop():
    """Two samples and the references, screened on one 2 s case, confirmed over two: the confirmed
    set is the screening's near front, and no peak stroke fell (case 0 is in both)."""
    result = run_pareto(2, 1, jobs=1, progress=False, duration_s=2.0, confirm_cases=2)
    screened = {c.label: c for c in result["candidates"]}
    assert [c.label for c in result["confirmed"]] == [c.label for c in near_front(result["candidates"], 0.15)]
    for c in result["confirmed"]:
        assert c.n_cases == 2 and c.peak_stroke_m >= screened[c.label].peak_stroke_m
    if result["pick"] is not None:
        assert result["pick"] in result["front"] and result["pick"].peak_stroke_m <= 0.9 * LIMIT
