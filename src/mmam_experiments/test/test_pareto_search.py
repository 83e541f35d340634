"""The Pareto search's samplers (issue 24): the 2-D hypervolume in closed form, the constraints
Optuna sees, each sampler on a tiny budget (on the real closed loop and on a synthetic one),
the study's storage (resume, a study of other settings, a corrupt file) and the options."""

from __future__ import annotations

import argparse
import math

import numpy as np
import optuna
import pytest

from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import paper_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies import pareto_compare, pareto_tune
from mmam_experiments.studies.pareto import (
    GAIN_MARGIN_DB,
    LOG_RANGES,
    SPECTRAL_RADIUS_MAX,
    STROKE_PICK_FRACTION,
    Candidate,
    run_pareto,
    search_budget,
)
from mmam_experiments.studies.pareto_search import (
    CONSTRAINTS,
    SAMPLERS,
    constraint_violations,
    hypervolume_2d,
    make_search,
    open_study,
)

RIG = load_rig_parameters()


def test_hypervolume_in_closed_form():
    r = (10.0, 10.0)
    assert hypervolume_2d([(2.0, 3.0)], r) == pytest.approx(8.0 * 7.0, rel=1e-12)
    # A staircase: (1, 8), (4, 4), (7, 1): strips 9*2 + 6*4 + 3*3.
    stairs = [(7.0, 1.0), (1.0, 8.0), (4.0, 4.0)]
    assert hypervolume_2d(stairs, r) == pytest.approx(18.0 + 24.0 + 9.0, rel=1e-12)
    # A dominated point, a point on the reference's edge and one beyond it add nothing.
    assert hypervolume_2d(stairs + [(5.0, 5.0), (10.0, 0.0), (0.0, 12.0)], r) == pytest.approx(51.0, rel=1e-12)
    assert hypervolume_2d([], r) == 0.0
    with pytest.raises(ExperimentError, match="reference point must be finite"):
        hypervolume_2d(stairs, (math.inf, 1.0))


def test_hypervolume_equals_optunas_on_seeded_points():
    from optuna._hypervolume import compute_hypervolume

    rng = np.random.default_rng(24)
    pts = rng.uniform(0.0, 1.0, size=(40, 2))
    ref = np.array([1.1, 1.2])
    assert hypervolume_2d([tuple(p) for p in pts], (1.1, 1.2)) == pytest.approx(compute_hypervolume(pts, ref), rel=1e-12)


def _checked(**fields):
    base = dict(spectral_radius=0.99, gain_margins_db=(20.0, 30.0), peak_demand_v=5.0, median_rms_m=0.001,
                peak_stroke_m=0.5 * RIG.stroke_limit, n_cases=4)
    base.update(fields)
    return Candidate("x", paper_weights("mmam"), **base)


def test_constraint_violations_are_met_exactly_when_feasible():
    ok = _checked()
    assert ok.feasible and all(v <= 0 for v in constraint_violations(ok, RIG)) and len(CONSTRAINTS) == 4
    cases = [
        (_checked(spectral_radius=0.9995, reason="spectral radius"), 0, 0.5),
        (_checked(gain_margins_db=(3.0, 30.0), reason="gain margin"), 1, 0.5),
        (_checked(peak_demand_v=15.0, reason="command"), 2, 0.5),
        (_checked(peak_stroke_m=1.1 * RIG.stroke_limit, reason="stroke"), 3, 0.1),
        (_checked(peak_stroke_m=RIG.stroke_limit, end_stop_steps=7, reason="stop"), 3, 0.07),
    ]
    for c, index, value in cases:
        v = constraint_violations(c, RIG)
        assert v[index] == pytest.approx(value, rel=1e-9), (c.reason, v)
        assert not c.feasible and max(v) > 0
    # A design that failed to build, and checks not reached, count 1.
    assert constraint_violations(Candidate("d", paper_weights("mmam"), reason="design: singular"), RIG) == [1.0] * 4
    unstable = _checked(gain_margins_db=(-math.inf,), reason="gain margin", n_cases=0, peak_demand_v=math.nan)
    assert constraint_violations(unstable, RIG)[1:] == [100.0, 1.0, 1.0]


def _synthetic(calls):
    """A closed-form stand-in for the checks and the screening ensemble: rms falls and stroke
    rises with 1/r1; q3 > 1 fails the spectral radius."""
    def evaluate(batch, label):
        calls.append((label, [c.label for c in batch]))
        for c in batch:
            w = c.weights
            c.spectral_radius = 0.9995 if w.q3 > 1.0 else 0.99
            c.gain_margins_db = (20.0, 20.0)
            c.peak_demand_v = 2.0
            if c.spectral_radius > SPECTRAL_RADIUS_MAX:
                c.reason = "spectral radius"
                continue
            c.median_rms_m = 1e-3 * (1.0 + w.r1 ** 0.5 + abs(math.log10(w.q2)))
            c.peak_stroke_m = RIG.stroke_limit * 0.6 / (1.0 + w.r1) ** 0.3
            c.n_cases = 1
    return evaluate


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_each_sampler_spends_the_budget_seeded(sampler):
    budget = search_budget(6, 3)
    runs = []
    for _ in range(2):
        calls = []
        found = make_search(sampler, 6, 3, 5, RIG, n_cases=1, case_seed=0)(_synthetic(calls))
        assert len(found) == budget and [c.label for c in found[:2]] == ["paper", "tune"]
        assert len({c.label for c in found}) == budget
        runs.append([c.weights for c in found])
    assert runs[0] == runs[1]  # seeded: the same weights again
    for w in runs[0][2:]:
        for name, (lo, hi) in LOG_RANGES.items():
            if sampler != "random":  # the random search's log-normal half may leave the box
                assert 10.0 ** lo <= getattr(w, name) <= 10.0 ** hi


@pytest.mark.parametrize("sampler", ["nsga2", "tpe"])
def test_optuna_samplers_resume_a_stored_study_and_refuse_another(sampler, tmp_path):
    path = tmp_path / "study.journal"
    budget = search_budget(4, 3)

    class Stop(Exception):
        pass

    calls = []
    inner = _synthetic(calls)

    def stops_on_the_third_batch(batch, label):
        if len(calls) == 2:
            raise Stop
        inner(batch, label)

    search = make_search(sampler, 4, 3, 0, RIG, n_cases=1, case_seed=0, study_path=path)
    with pytest.raises(Stop):
        search(stops_on_the_third_batch)
    first = [label for _, labels in calls for label in labels]
    calls.clear()
    found = search(_synthetic(calls))
    again = [label for _, labels in calls for label in labels]
    assert len(found) == budget and not set(first) & set(again)  # nothing finished is run again
    assert [c.label for c in found[:len(first)]] == first
    study = optuna.load_study(study_name="pareto", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(path))))
    states = [t.state for t in study.trials]
    assert states.count(optuna.trial.TrialState.COMPLETE) == budget - 1  # the paper's is not a trial
    assert states.count(optuna.trial.TrialState.FAIL) == 2  # the batch that was stopped
    for t in study.trials:
        if t.state == optuna.trial.TrialState.COMPLETE:
            c = Candidate.from_dict(t.user_attrs["candidate"])
            assert (max(t.constraints.values()) <= 0) == c.feasible
    with pytest.raises(ExperimentError, match=r"a study of other settings: candidates 4 \(now 6\)"):
        make_search(sampler, 6, 3, 0, RIG, n_cases=1, case_seed=0, study_path=path)(_synthetic([]))


def test_a_corrupt_or_foreign_study_file_is_refused(tmp_path):
    bad = tmp_path / "bad.journal"
    bad.write_text("this is not a journal\n{", encoding="utf-8")
    with pytest.raises(ExperimentError, match=r"--study .*bad\.journal.*remove it or choose another --study"):
        open_study(bad, {"sampler": "tpe"}, optuna.samplers.RandomSampler(seed=0))
    foreign = tmp_path / "foreign.journal"
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(foreign)))
    optuna.create_study(storage=storage, study_name="pareto", directions=["minimize", "minimize"]).optimize(
        lambda t: (t.suggest_float("x", 0, 1), 0.0), n_trials=1)
    with pytest.raises(ExperimentError, match="holds trials but no settings: not a pareto_tune study"):
        open_study(foreign, {"sampler": "tpe"}, optuna.samplers.RandomSampler(seed=0))


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_each_sampler_on_the_closed_loop_respects_the_limits(sampler):
    """A tiny budget on the real checks and one 2 s case: every feasible candidate meets the
    limits, and the pick keeps 90 % of the stroke."""
    search = make_search(sampler, 2, 2, 1, RIG, n_cases=1, case_seed=0, duration_s=2.0)
    result = run_pareto(2, 1, jobs=1, progress=False, duration_s=2.0, search=search)
    assert len(result["candidates"]) == search_budget(2, 2)
    for c in result["candidates"]:
        if c.feasible:
            assert c.spectral_radius <= SPECTRAL_RADIUS_MAX and min(c.gain_margins_db) >= GAIN_MARGIN_DB
            assert c.peak_demand_v <= 10.0 and c.peak_stroke_m <= RIG.stroke_limit and c.end_stop_steps == 0
    assert result["pick"].peak_stroke_m <= STROKE_PICK_FRACTION * RIG.stroke_limit


def test_the_sampler_options_parse_and_bad_values_are_refused(capsys):
    args = pareto_tune.build_parser().parse_args(["--sampler", "nsga2", "--sampler-seed", "3", "--study", "s.journal"])
    assert (args.sampler, args.sampler_seed, args.study) == ("nsga2", 3, "s.journal")
    assert pareto_tune.build_parser().parse_args([]).sampler in SAMPLERS
    with pytest.raises(SystemExit, match="2"):
        pareto_tune.build_parser().parse_args(["--sampler", "cmaes"])
    assert "argument --sampler: invalid choice: 'cmaes'" in capsys.readouterr().err
    with pytest.raises(ExperimentError, match=r"--sampler must be one of random, nsga2, tpe, got 'cmaes'"):
        make_search("cmaes", 2, 1, 0, RIG)
    assert pareto_compare.build_parser().parse_args(["--samplers", "tpe,random", "--seeds", "4,5"]).samplers == [
        "tpe", "random"]
    with pytest.raises(argparse.ArgumentTypeError, match="a comma-separated list of random, nsga2, tpe, got 'tpe,x'"):
        pareto_compare._names("tpe,x")
    with pytest.raises(argparse.ArgumentTypeError, match="distinct integers >= 0"):
        pareto_compare._seeds("1,1")
    with pytest.raises(ExperimentError, match="unknown sampler 'x'"):
        pareto_compare.compare_samplers(["x"])


def test_the_comparison_table_from_run_summaries(tmp_path):
    def row(sampler, seed, hv, pick):
        return {"settings": {"sampler": sampler, "sampler_seed": seed, "candidates": 4, "cases": 1, "generations": 2,
                             "confirm_cases": 2, "budget": 8},
                "hypervolume_in2": hv, "screening_hypervolume_in2": 2 * hv, "front": [{}] * 2,
                "pick": {"label": "c1", "median_rms_in": pick, "peak_stroke_in": 0.15} if pick else None,
                "feasible": 3, "candidates": 8, "screening_runs": 6, "confirmation_runs": 8}
    text = pareto_compare.markdown([row("random", 0, 1e-3, 0.07), row("random", 1, 3e-3, 0.06),
                                    row("random", 2, 2e-3, 0.08), row("tpe", 0, 4e-3, None)])
    assert "| random | 2.000 [1.000, 3.000] | 0.0700 [0.0600, 0.0800] |" in text
    assert "| tpe | 0 | 4.000 | 8.000 | 2 | none | – | – | 3 / 8 | 6 + 8 |" in text
    assert "| tpe | 4.000 [4.000, 4.000] | – |" in text
    (tmp_path / "random_seed0.json").write_text("{", encoding="utf-8")
    with pytest.raises(ExperimentError, match=r"random_seed0\.json: not a run summary"):
        pareto_compare.compare_samplers(["random"], [0], out=tmp_path)


@pytest.mark.parametrize("sampler", ["nsga2", "tpe"])
def test_a_budget_in_screening_simulations(sampler):
    """Trials go on until the screening has run the budget's cases: the synthetic loop runs one
    case per feasible candidate, so exactly 9; a trial that fails a check runs none."""
    found = make_search(sampler, 4, 1, 2, RIG, n_cases=1, case_seed=0, screening_runs=9)(_synthetic([]))
    assert sum(c.n_cases for c in found) == 9
    assert len(found) >= 9 and found[0].label == "paper" and found[0].n_cases == 1  # the reference counts


def test_pareto_tune_stores_its_study_and_resumes_it(tmp_path, capsys):
    """The default sampler on the closed loop (4 candidates, one case): the study is written in
    --out; the same command again searches nothing more (the trials come from the study) and
    finds the same pick; other settings in the same --out are refused with one line."""
    import json

    out = tmp_path / "out"
    argv = ["--candidates", "2", "--cases", "1", "--generations", "1", "--out", str(out), "--json", "--quiet",
            "--jobs", "1", "--sampler-seed", "1"]
    assert pareto_tune.main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["sampler"] == pareto_tune.DEFAULT_SAMPLER == "tpe" and doc["study"] == str(out / "pareto_study.journal")
    assert len(doc["candidates"]) == search_budget(2, 1)
    journal = out / "pareto_study.journal"
    assert pareto_tune.main(argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["pick"] == doc["pick"] and again["candidates"] == doc["candidates"]
    study = optuna.load_study(study_name="pareto", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(journal))))
    assert len(study.trials) == search_budget(2, 1) - 1  # no trial asked again
    assert pareto_tune.main(argv[:1] + ["3"] + argv[2:]) == 2
    err = capsys.readouterr().err
    assert "a study of other settings: candidates 2 (now 3)" in err and err.count("\n") == 1
    assert pareto_tune.main(["--sampler", "random", "--study", str(journal), "--out", str(out)]) == 2
    assert "--study is the journal of an Optuna search" in capsys.readouterr().err
