"""Every command-line tool: out-of-physics numbers refused by argparse, and ``--json`` never non-JSON.

Issue 13: ``impulse_experiment --impulse 1e300 --core --json`` once printed ``Infinity``. Here
every tool's parser is audited (no numeric option without a stated range), one out-of-range
value per tool is refused with ``error: argument --x: must be in [a, b] unit, got v`` (exit 2,
one line, nothing on stdout), and a non-finite result under ``--json`` is an error (exit 1,
nothing on stdout) instead of ``NaN``/``Infinity``.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import re
from pathlib import Path

import pytest

from mmam_common.cli import JsonOutputError, json_text, print_json

ROOT = Path(__file__).resolve().parents[2]

# Every tool with a --json option or JSON on stdout (test_every_json_tool_is_listed keeps this list complete).
TOOLS = {
    "bag_check": "mmam_bag.bag_check",
    "estimate_bag": "mmam_estimator.estimate_bag",
    "kalman_design": "mmam_estimator.kalman_design",
    "identify": "mmam_ident.identify",
    "frequency_response": "mmam_plant_sim.frequency_response",
    "modal_analysis": "mmam_plant_sim.modal_analysis",
    "impulse_experiment": "mmam_experiments.runners.impulse_experiment",
    "stress_shutdown": "mmam_experiments.checks.stress_shutdown",
    "smoke": "mmam_experiments.checks.smoke",
    "ensemble": "mmam_experiments.studies.ensemble",
    "identify_experiment": "mmam_experiments.studies.identify_experiment",
    "bench": "mmam_experiments.checks.bench",
    "reproduce": "mmam_experiments.reports.reproduce",
    "paper_claims": "mmam_experiments.reports.paper_claims",
    "base_prbs_study": "mmam_experiments.studies.base_prbs_study",
    "measure_kill_loss": "src/mmam_bag/tools/measure_kill_loss.py",
    "measure_recorder_queue": "src/mmam_bag/tools/measure_recorder_queue.py",
    "run_graph": "mmam_experiments.runners.run_graph",
    "bag_fuzz": "mmam_experiments.checks.bag_fuzz",
    "pareto_tune": "mmam_experiments.studies.pareto_tune",
    "pareto_compare": "mmam_experiments.studies.pareto_compare",
    "stroke_aware_grid": "mmam_experiments.studies.stroke_aware_grid",
    "rejection_bound": "mmam_experiments.studies.rejection_bound",
    "run_rig": "mmam_experiments.runners.run_rig",
    "rig_bench": "mmam_experiments.checks.rig_bench",
    "rig_soak": "mmam_experiments.checks.rig_soak",
    "sweep_bench": "mmam_experiments.checks.sweep_bench",
    "replay_loop": "mmam_loop_host.replay_loop",
    "step_experiment": "mmam_experiments.studies.step_experiment",
    "move_experiment": "mmam_experiments.studies.move_experiment",
}


def _module(name: str):
    if name.endswith(".py"):
        spec = importlib.util.spec_from_file_location(Path(name).stem, ROOT / name)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return importlib.import_module(name)


class _Parsed(BaseException):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__()
        self.parser = parser


def _parser_of(tool: str, monkeypatch) -> argparse.ArgumentParser:
    """The tool's real parser, caught at its parse_args call (whatever builds it)."""
    module = _module(TOOLS[tool])

    def capture(self, *args, **kwargs):
        raise _Parsed(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    try:
        module.main([])
    except _Parsed as parsed:
        return parsed.parser
    raise AssertionError(f"{tool}: main() did not parse its arguments")


def test_every_json_tool_is_listed():
    sources = [p for p in (ROOT / "src").glob("*/*/**/*.py") if "/test/" not in str(p)]
    sources += list((ROOT / "src").glob("*/tools/*.py"))
    with_json = set()
    for path in sources:
        if path.relative_to(ROOT).as_posix() == "src/mmam_common/mmam_common/bench.py":
            continue  # the parser of the scripts/bench_*.py benchmarks (scripts, not console tools)
        text = path.read_text(encoding="utf-8")
        declared = re.search(r"add_argument\(\s*\"--json\"", text) or re.search(r'add_standard_options\([^)]*"json"', text)
        # cli.py and analysis.py print the tools' JSON (print_json, print_table_report): not tools
        if declared or ("print_json(" in text and path.name not in ("cli.py", "analysis.py")):
            with_json.add(path)
    listed = {ROOT / m if m.endswith(".py") else None for m in TOOLS.values()} - {None}
    for name in TOOLS.values():
        if not name.endswith(".py"):
            listed.add(ROOT / "src" / name.split(".")[0] / (name.replace(".", "/") + ".py"))
    assert with_json == listed, f"tools with --json not listed here: {sorted(map(str, with_json - listed))}"
    for path in with_json:
        text = path.read_text(encoding="utf-8")
        assert "print(json.dumps" not in text, f"{path}: prints JSON without mmam_common.cli.print_json"
        assert "print_json(" in text or "print_table_report(" in text, (
            f"{path}: --json output not through mmam_common.cli.print_json (or analysis.print_table_report)")


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_no_numeric_option_without_a_stated_range(tool, monkeypatch):
    parser = _parser_of(tool, monkeypatch)
    unbounded = [action.option_strings[0] for action in parser._actions
                 if action.option_strings and action.type in (int, float)]
    assert not unbounded, f"{tool}: options without a range: {unbounded}"
    for action in parser._actions:
        if action.option_strings and action.type is not None and action.dest != "help" and not action.choices:
            # the range (or the rule) is written in the help, where a user reads it
            assert action.help and ("[" in action.help or "(" in action.help), (tool, action.option_strings)


# One out-of-physics value per tool (and a few non-finite ones): refused, naming the option and its range.
CASES = [
    ("impulse_experiment", ["--mode", "mmam", "--impulse", "1e300", "--core", "--json"],
     "argument --impulse: must be in [-10, 10] N*s, got 1e300"),
    ("impulse_experiment", ["--mode", "mmam", "--duration", "inf", "--core", "--json"],
     "argument --duration: must be finite, in (0, 600] s, got 'inf'"),
    ("impulse_experiment", ["--mode", "mmam", "--q1", "-1", "--core", "--json"],
     "argument --q1: must be in [0, 1e+12] 1/weight_units^2, got -1"),
    ("impulse_experiment", ["--mode", "mmam", "--tune-evaluations", "0", "--json"],
     "argument --tune-evaluations: must be in [1, 10000], got 0"),
    ("kalman_design", ["--vision-every", "100000000", "--json"],
     "argument --vision-every: must be in [1, 100000], got 100000000"),
    ("kalman_design", ["--accel-std", "nan", "--json"], "argument --accel-std: must be finite, in [1e-09, 10000] m/s^2"),
    ("estimate_bag", ["--bag", "b", "--out", "o", "--period", "5", "--json"],
     "argument --period: must be in [1e-05, 1] s, got 5"),
    ("bag_check", ["b", "--period", "1e300", "--json"], "argument --period: must be in (0, 1] s, got 1e300"),
    ("identify", ["--bag", "b", "--duration", "1e300", "--json"], "argument --duration: must be in [0.002, 3600] s"),
    ("identify", ["--bag", "b", "--na", "21", "--json"], "argument --na: must be in [0, 20], got 21"),
    ("frequency_response", ["--input", "coil", "--output", "tip_accel", "--amplitude", "11", "--json"],
     "argument --amplitude: must be in (0, 10] V, got 11"),
    ("frequency_response", ["--input", "coil", "--output", "tip_accel", "--dwell-hz", "250", "--json"],
     "argument --dwell-hz: must be in (0, 250) Hz, got 250"),
    ("modal_analysis", ["--modes", "21", "--json"], "argument --modes: must be in [1, 20], got 21"),
    ("stress_shutdown", ["--cycles", "0", "--json"], "argument --cycles: must be in [1, 10000], got 0"),
    ("stress_shutdown", ["--seed", "-1", "--json"], "argument --seed: must be in [0, 4294967295], got -1"),
    ("smoke", ["--duration", "0.4", "--json"], "argument --duration: must be in (0.5, 60] s, got 0.4"),
    ("ensemble", ["--n", "0", "--json"], "argument --n: must be in [1, 100000], got 0"),
    ("ensemble", ["--duration", "1e300", "--json"], "argument --duration: must be in (1, 60] s, got 1e300"),
    ("ensemble", ["--jobs", "65", "--json"], "argument --jobs: must be in [1, 64], got 65"),
    ("identify_experiment", ["--amplitude", "1e300"], "argument --amplitude: must be in [1e-06, 10] V, got 1e300"),
    ("identify_experiment", ["--lvdt-noise", "1"], "argument --lvdt-noise: must be in [0, 0.01] m, got 1"),
    ("identify_experiment", ["--domain", "233"], "argument --domain: must be in [0, 232], got 233"),
    ("run_graph", ["--mode", "mmam", "--out", "o", "--impulse", "-11"], "argument --impulse: must be in [-10, 10] N*s"),
    ("run_graph", ["--mode", "mmam", "--out", "o", "--timeout", "0"], "argument --timeout: must be in (0, 86400] s"),
    ("bag_fuzz", ["--mutations", "0", "--json"], "argument --mutations: must be in [1, 100000], got 0"),
    ("bench", ["--load", "65", "--json"], "argument --load: must be in [0, 64], got 65"),
    ("reproduce", ["--jobs", "0", "--json"], "argument --jobs: must be in [1, 64], got 0"),
    ("paper_claims", ["--jobs", "0", "--json"], "argument --jobs: must be in [1, 64], got 0"),
    ("base_prbs_study", ["--bit-steps", "1001", "--json"], "argument --bit-steps: must be in [1, 1000], got 1001"),
    ("measure_kill_loss", ["--seconds=-inf", "--json"], "argument --seconds: must be finite, in (0, 600] s"),
    ("measure_recorder_queue", ["--messages=0", "--json"], "argument --messages: must be in [1, 1000000], got 0"),
    ("stroke_aware_grid", ["--impulse", "1", "--json"], "argument --impulse: must be in [0.001, 0.2] N*s, got 1"),
    ("stroke_aware_grid", ["--window", "0.1", "--json"], "argument --window: must be in [0.5, 20] s, got 0.1"),
    ("pareto_tune", ["--confirm-tolerance", "2", "--json"], "argument --confirm-tolerance: must be in [0, 1], got 2"),
    ("pareto_tune", ["--sampler", "cmaes", "--json"], "argument --sampler: invalid choice: 'cmaes'"),
    ("pareto_tune", ["--sampler-seed", "-1", "--json"], "argument --sampler-seed: must be in [0, 4294967295], got -1"),
    ("pareto_compare", ["--samplers", "random,cmaes", "--json"],
     "argument --samplers: samplers: a comma-separated list of random, nsga2, tpe, got 'random,cmaes'"),
    ("pareto_compare", ["--confirm-cases", "1", "--json"], "argument --confirm-cases: must be in [2, 10000], got 1"),
    ("step_experiment", ["--step", "13", "--json"], "argument --step: must be in [0.01, 12] in, got 13"),
    ("step_experiment", ["--duration", "nan", "--json"], "argument --duration: must be finite, in [2, 60] s"),
    ("move_experiment", ["--n", "0", "--json"], "argument --n: must be in [1, 100000], got 0"),
    ("move_experiment", ["--tune", "--candidates", "0", "--json"], "argument --candidates: must be in [1, 10000], got 0"),
    ("sweep_bench", ["--n", "0", "--json"], "argument --n: must be in [1, 100000], got 0"),
]


@pytest.mark.parametrize(("tool", "argv", "message"), CASES, ids=[f"{c[0]}{c[1][-2:]}" for c in CASES])
def test_out_of_range_options_are_refused_naming_option_and_range(tool, argv, message, usage_error):
    assert usage_error(_module(TOOLS[tool]).main, argv).startswith(f"error: {message}")


def test_json_text_refuses_non_finite_numbers_naming_where():
    assert json.loads(json_text({"a": [1.0, {"b": 2}]})) == {"a": [1.0, {"b": 2}]}
    with pytest.raises(JsonOutputError, match=r"non-finite number at metrics\.rms\[1\] = inf"):
        json_text({"metrics": {"rms": [0.0, math.inf]}})
    with pytest.raises(JsonOutputError, match=r"non-finite number at \(top level\) = nan"):
        json_text(math.nan)
    with pytest.raises(JsonOutputError, match="not representable in JSON"):
        json_text({"a": object()})


def test_print_json_prints_nothing_on_stdout_for_a_non_finite_result(capsys):
    assert print_json({"x": -math.inf}, "tool") == 1
    out, err = capsys.readouterr()
    assert out == "" and err == "error: tool: the result holds a non-finite number at x = -inf: not representable in JSON\n"
    assert print_json({"x": 1.5}) == 0
    assert json.loads(capsys.readouterr().out) == {"x": 1.5}


# A non-finite figure deep inside a tool's result: exit 1, stdout empty, stderr names it.
def _nan_steady_state(*_args, **_kwargs):
    import numpy as np

    from mmam_estimator.equations import PeriodicSteadyState

    return PeriodicSteadyState(np.full((2, 2), np.nan), np.eye(2), np.zeros(2))


JSON_FAULTS = [
    ("kalman_design", "mmam_estimator.kalman_design", "periodic_steady_state", _nan_steady_state, ["--json"],
     "std_y_prior_m = nan"),
    ("modal_analysis", "mmam_plant_sim.modal_analysis", "analyse", lambda *a, **k: {"modes": [{"freq_hz": math.inf}]},
     ["--json"], "modes[0].freq_hz = inf"),
    ("frequency_response", "mmam_plant_sim.frequency_response", "compute", lambda *a, **k: {"peaks_hz": [math.nan]},
     ["--input", "coil", "--output", "tip_accel", "--json"], "peaks_hz[0] = nan"),
    ("estimate_bag", "mmam_estimator.estimate_bag", "run", lambda *a, **k: {"final": {"std_y_m": math.inf}},
     ["--bag", "b", "--out", "o", "--json"], "final.std_y_m = inf"),
    ("bag_check", "mmam_bag.bag_check", "report_dict", lambda *a, **k: {"duration_s": math.nan, "ok": True},
     ["b", "--json"], "duration_s = nan"),
    ("bench", "mmam_experiments.checks.bench", "run_bench", lambda *a, **k: {"rtf": math.inf}, ["--json"], "rtf = inf"),
]


@pytest.mark.parametrize(("tool", "module_name", "attribute", "fake", "argv", "where"), JSON_FAULTS,
                         ids=[f[0] for f in JSON_FAULTS])
def test_a_non_finite_result_under_json_is_an_error_not_infinity(tool, module_name, attribute, fake, argv, where,
                                                               monkeypatch, capsys):
    module = importlib.import_module(module_name)
    monkeypatch.setattr(module, attribute, fake)
    if tool == "bag_check":
        monkeypatch.setattr(module, "inspect_bag", lambda *_a, **_k: None)
        monkeypatch.setattr(module, "check_bag_completeness", lambda *_a, **_k: None)
    assert module.main(argv) in (1, 2)
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith(f"error: {tool}: the result holds a non-finite number at {where}"), err
