"""scripts/demo_summary.py: the demo's summary table and ratios from metrics files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "demo_summary.py"
RUNS = ("base", "base_integral", "mmam", "base_integral_tuned", "mmam_tuned")


def run_summary(out_dir: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), str(out_dir)], capture_output=True, text=True,
                          timeout=60, check=False)


def write_metrics(out_dir: Path, **per_run: dict) -> None:
    for run in RUNS:
        metrics = {"peak_y_m": 0.01, "rms_y_m": 0.002, "settling_s": 1.0, "steady_state_error_m": 0.0,
                   "peak_stroke_m": 1e-25, "peak_vm_v": 0.0, "peak_vb_v": 5.0, "settled": True,
                   "stroke_ok": True, "watchdog_steps": 0}
        metrics.update(per_run.get(run, {}))
        (out_dir / run).mkdir(parents=True)
        (out_dir / run / "metrics.json").write_text(json.dumps(metrics))


def test_ratios_table_and_explanation(tmp_path):
    write_metrics(
        tmp_path,
        base_integral={"peak_y_m": 0.03, "rms_y_m": 0.012, "peak_vb_v": 10.0},
        mmam={"peak_y_m": 0.008, "rms_y_m": 0.0016, "peak_stroke_m": 0.002},
        base_integral_tuned={"peak_y_m": 0.009, "rms_y_m": 0.0018},
        mmam_tuned={"peak_y_m": 0.006, "rms_y_m": 0.0015, "peak_stroke_m": 0.004, "peak_vm_v": 0.5},
    )
    result = run_summary(tmp_path)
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
    assert text.startswith("| mode | paper |")


@pytest.mark.parametrize("content", [None, "not json", "[1, 2]"])
def test_missing_or_bad_metrics_give_one_error_line(tmp_path, content):
    write_metrics(tmp_path)
    path = tmp_path / "mmam" / "metrics.json"
    if content is None:
        path.unlink()
    else:
        path.write_text(content)
    result = run_summary(tmp_path)
    assert result.returncode == 2
    assert result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1
    assert result.stderr.startswith("error: ") and "mmam/metrics.json" in result.stderr
