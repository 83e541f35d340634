"""demo_summary: the demo's summary table and ratios from metrics files."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from mmam_experiments.reports import demo_summary

RUNS = ("base", "base_integral", "mmam", "base_integral_tuned", "mmam_tuned")


def run_summary(out_dir: Path, capsys) -> SimpleNamespace:
    code = demo_summary.main([str(out_dir)])
    captured = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=captured.out, stderr=captured.err)


def write_metrics(out_dir: Path, **per_run: dict) -> None:
    for run in RUNS:
        metrics = {"peak_y_m": 0.01, "rms_y_m": 0.002, "settling_s": 1.0, "steady_state_error_m": 0.0,
                   "peak_stroke_m": 1e-25, "peak_vm_v": 0.0, "peak_vb_v": 5.0, "settled": True,
                   "stroke_ok": True, "watchdog_steps": 0}
        metrics.update(per_run.get(run, {}))
        (out_dir / run).mkdir(parents=True)
        (out_dir / run / "metrics.json").write_text(json.dumps(metrics))


def test_ratios_table_and_explanation(tmp_path, capsys):
    write_metrics(
        tmp_path,
        base_integral={"peak_y_m": 0.03, "rms_y_m": 0.012, "peak_vb_v": 10.0},
        mmam={"peak_y_m": 0.008, "rms_y_m": 0.0016, "peak_stroke_m": 0.002},
        base_integral_tuned={"peak_y_m": 0.009, "rms_y_m": 0.0018},
        mmam_tuned={"peak_y_m": 0.006, "rms_y_m": 0.0015, "peak_stroke_m": 0.004, "peak_vm_v": 0.5},
    )
    result = run_summary(tmp_path, capsys)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "ratio base_integral / mmam of peak y: 3.75 (paper: about 2.5)" in text
    assert "ratio base_integral / mmam of rms y: 7.50" in text
    assert "tuned weights: ratio base_integral / mmam of peak y: 1.50" in text
    assert "base_integral: rms y with tuned weights / paper's weights: 0.15" in text
    # The clamped proof mass's round-off stroke prints as 0, the real one in mm.
    base_row = next(line for line in text.splitlines() if line.startswith("| base |"))
    assert base_row.split("|")[7].strip() == "0"
    assert "| mmam | Fig. 20 | 8 | 1.6 |" in text
    # The explanation uses the runs' numbers: saturated base_integral worse than base-only,
    # the stroke share of the tuned MMAM run (4 mm of 4.572 mm).
    assert "into the +/-10 V clip and its peak (30 mm) is worse than base-only's (10 mm)" in text
    assert "uses 4 mm of its 4.57 mm stroke (87%)" in text
    assert text.splitlines()[2].startswith("| mode | paper |")
    assert "ensemble" not in text  # no ensemble run in this directory


@pytest.mark.parametrize("content", [None, "not json", "[1, 2]"])
def test_missing_or_bad_metrics_give_one_error_line(tmp_path, content, capsys):
    write_metrics(tmp_path)
    path = tmp_path / "mmam" / "metrics.json"
    if content is None:
        path.unlink()
    else:
        path.write_text(content)
    result = run_summary(tmp_path, capsys)
    assert result.returncode == 2
    assert result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1
    assert result.stderr.startswith("error: ") and "mmam/metrics.json" in result.stderr


def test_the_ensemble_bands_join_the_discussion(tmp_path, capsys):
    write_metrics(tmp_path)
    (tmp_path / "ensemble").mkdir()
    band = {"p10": 1.2, "median": 1.26, "p90": 1.3}
    (tmp_path / "ensemble" / "bands.json").write_text(json.dumps(
        {"n": 50, "ratios": {"base_integral_tuned/mmam_tuned": {"peak_y_m": band, "rms_y_m": band}}}))
    (tmp_path / "ensemble" / "bands.md").write_text("| variant | peak y |\n|---|---|\n")
    result = run_summary(tmp_path, capsys)
    assert result.returncode == 0, result.stderr
    assert "Ensemble (50 cases" in result.stdout and "| variant | peak y |" in result.stdout
    assert "ensemble: ratio base_integral_tuned/mmam_tuned of peak y: 1.26 [1.20, 1.30]" in result.stdout
