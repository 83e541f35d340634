"""The issue-15 table: ratios per case against base_integral and the bound, contacts counted."""

from __future__ import annotations

import pytest

from mmam_experiments.errors import ExperimentError
from mmam_experiments.reports.beyond_table import figure, main, table


def _run(rms, stops=0):
    return {"peak_y_m": 2 * rms, "rms_y_m": rms, "settling_s": 1.0, "peak_stroke_m": 0.001, "peak_vm_v": 1.0,
            "peak_vb_v": 10.0, "end_stop_steps": stops}


def _bound(rms):
    return {"peak_y_m": 2 * rms, "rms_y_m": rms, "settling_s": 0.5, "peak_stroke_m": 0.004572, "peak_vm_v": 10.0,
            "peak_vb_v": 10.0}


def test_table_ratios_and_contacts(tmp_path):
    bounds = [_bound(0.001), _bound(0.002)]
    per_case = {"base_integral": [_run(0.010), _run(0.010)], "stroke_aware": [_run(0.0012, 3), _run(0.0024)]}
    text = table(per_case, bounds)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    sa = rows["stroke_aware"].split(" | ")
    assert sa[-1].strip(" |") == "1.20 [1.20, 1.20]"  # 0.0012/0.001 and 0.0024/0.002
    assert sa[-3] == "1, 3"  # one case on a stop, 3 steps
    base = rows["base_integral"].split(" | ")
    assert base[-2] == "1.00 [1.00, 1.00]"
    assert rows["**bound** (linear plant, knows the strike)"].split(" | ")[-2] == "7.50 [5.50, 9.50]"  # 10, 5
    figure(per_case, bounds, tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 0
    with pytest.raises(ExperimentError, match="stroke_aware: 1 cases, but 2 bounds"):
        table({"stroke_aware": [_run(0.001)]}, bounds)


def test_command_line_refuses_a_missing_source(tmp_path, capsys):
    assert main(["--n", "2", "--from", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 2
    assert "no readable results.json" in capsys.readouterr().err
