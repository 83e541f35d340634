"""The tool layer of mmam_common.cli: the standard options, the `--` pass-through, the one
error-to-exit-code mapping, the one JSON policy for non-finite numbers."""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

import pytest

from mmam_common.cli import (
    EXIT_CONFIG,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    STANDARD_OPTIONS,
    ArgumentParser,
    JsonOutputError,
    add_standard_options,
    finite_or_null,
    run_tool,
    split_passthrough,
)
from mmam_common.rig.validation import ParameterError

ROOT = Path(__file__).resolve().parents[3]


def test_standard_options_have_one_help_and_one_range(usage_error):
    parser = ArgumentParser(prog="t")
    add_standard_options(parser, "json", "jobs", "seed", "out", "quiet", seed=13, out="output/t", out_holds="x.json")
    helps = {a.option_strings[0]: a.help for a in parser._actions if a.option_strings}
    assert helps["--json"] == STANDARD_OPTIONS["json"].help
    assert helps["--jobs"] == STANDARD_OPTIONS["jobs"].help
    assert helps["--seed"] == STANDARD_OPTIONS["seed"].help + " (13)"
    assert helps["--out"] == "output directory: x.json (output/t)"
    args = parser.parse_args([])
    assert (args.json, args.jobs, args.seed, args.out, args.quiet) == (False, None, 13, "output/t", False)
    assert "argument --jobs: must be in [1, 64], got 0" in usage_error(parser.parse_args, ["--jobs", "0"])


def test_the_pass_through_splits_at_the_first_double_dash():
    assert split_passthrough(["--a", "1", "--", "-p", "x:=1", "--", "y"]) == (["--a", "1"], ["-p", "x:=1", "--", "y"])
    assert split_passthrough(["--a"]) == (["--a"], [])


def _raises(exc: BaseException):
    def body() -> int:
        raise exc
    return body


def test_one_mapping_from_error_to_exit_code(capsys):
    assert run_tool("t", _raises(ParameterError("--x: must be > 0"))) == EXIT_CONFIG
    assert capsys.readouterr().err == "error: --x: must be > 0\n"
    assert run_tool("t", _raises(KeyError("k")), config_errors=(KeyError,)) == EXIT_CONFIG
    assert run_tool("t", _raises(RuntimeError("step 3 failed")), failures=(RuntimeError,)) == EXIT_FAILED
    assert capsys.readouterr().err.endswith("error: step 3 failed\n")
    assert run_tool("t", _raises(JsonOutputError("nan at x"))) == EXIT_FAILED
    assert capsys.readouterr().err == "error: t: nan at x\n"
    assert run_tool("t", _raises(KeyboardInterrupt())) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "t: interrupted\n"
    with pytest.raises(ZeroDivisionError):  # not a known error: a bug, with its traceback
        run_tool("t", _raises(ZeroDivisionError()))
    assert run_tool("t", lambda: 0) == 0


def test_non_finite_numbers_are_null_only_through_finite_or_null():
    assert finite_or_null({"a": [1.0, math.nan, {"b": -math.inf}], "c": "x", "d": 2}) == \
        {"a": [1.0, None, {"b": None}], "c": "x", "d": 2}


# The tools whose command line is still declared by hand (each is converted with its issue's merge).
_NOT_YET: set[str] = set()


def test_no_tool_declares_a_standard_option_or_an_exit_code_by_hand():
    sources = [p for p in (ROOT / "src").glob("*/*/**/*.py") if "/test/" not in str(p) and p.name != "cli.py"]
    sources += list((ROOT / "src").glob("*/tools/*.py"))
    declared = re.compile(r'add_argument\(\s*"--(json|jobs|seed|quiet)"')
    bad = []
    for path in sources:
        if path.stem in _NOT_YET:
            continue
        text = path.read_text(encoding="utf-8")
        if declared.search(text):
            bad.append(f"{path.relative_to(ROOT)}: declares a standard option (use cli.add_standard_options)")
        if re.search(r"return 130\b", text):
            bad.append(f"{path.relative_to(ROOT)}: returns 130 itself (use cli.run_tool)")
    assert bad == []


def test_add_standard_options_refuses_an_unknown_name():
    with pytest.raises(KeyError):
        add_standard_options(argparse.ArgumentParser(), "verbose")
