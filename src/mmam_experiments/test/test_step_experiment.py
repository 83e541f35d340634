"""The step-and-hold experiment (issue 15): a setpoint published to the real controller node,
the metrics on closed-form series, the tool.

The graph test runs the nodes in one process (lockstep): a ``setpoint_source`` node publishes
``mmam/setpoint`` (one refused setpoint, then the step) before the first step; the tip must
settle at the setpoint, and the run must equal the closed loop of the cores bit for bit.
Design and plant of that test are inputs, not results: the ``base`` mode with faster weights
(q3 = 0.1, r2 = 1e-4, paper units) on the linear plant settles a 0.5 in step in 1.2 s
(measured with the closed loop), so 2.5 s of run leave its last 0.5 s inside the +/-5 %
settling band (``analysis.SETTLE_FRACTION``) with 0.8 s to spare.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmam_common.rig.units import INCH_M
from mmam_controller.design import LqrWeights
from mmam_controller.reference import Reference
from mmam_experiments.analysis import SETTLE_FRACTION
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.step_experiment import DESIGNS, main, step_metrics, table

STEP_M = 0.5 * INCH_M
FAST_BASE = LqrWeights(q1=1.0, q2=0.0, q3=0.1, q4=0.0, r1=1.0, r2=1e-4)


@pytest.mark.graph
def test_a_setpoint_published_to_the_controller_node_is_tracked_and_a_bad_one_refused():
    from mmam_common.ros import topics
    from mmam_experiments.case import paper_case
    from mmam_experiments.closed_loop import run_case
    from mmam_experiments.runners.impulse_experiment import run_graph_experiment

    case = paper_case("base", impulse_Ns=0.0, strike_time_s=0.2, duration_s=2.5, linear_plant=True)
    case = case.replace(weights=FAST_BASE)
    step = (200_000_000, Reference(STEP_M, 0.0))
    graph = run_graph_experiment(case, setpoints=[(0, Reference(math.nan, 0.0)), step])
    assert graph["watchdog_steps"] == 0
    refused = [s.reason for s in graph["messages"][topics.CONTROLLER_STATUS] if "setpoint refused" in s.reason]
    assert refused == ["setpoint refused: position nan is not a finite number (previous setpoint kept)"]
    series = graph["series"]
    last = series["t"] >= series["t"][-1] - 0.5
    assert np.max(np.abs(series["y"][last] - STEP_M)) <= SETTLE_FRACTION * STEP_M
    core = run_case(case, setpoints=[step])
    for key in ("t", "y", "stroke", "base_position", "coil_voltage", "base_voltage", "estimate_y", "vision_y"):
        np.testing.assert_array_equal(core.series[key], series[key], err_msg=key)


def test_step_metrics_on_a_closed_form_response():
    t = np.arange(0.0, 3.0, 0.002)
    y = np.where(t < 1.0, 0.0, STEP_M * (1.0 - np.exp(-(t - 1.0) / 0.1)))  # first order, tau 0.1 s
    zeros = np.zeros_like(t)
    m = step_metrics(t, y, zeros, zeros, np.full_like(t, 2.0), 1.0, STEP_M)
    # into +/-5 %: exp(-t/tau) = 0.05 at t = tau ln 20 (within one sample)
    assert m["settling_s"] == pytest.approx(0.1 * math.log(20.0), abs=0.002)
    assert m["settled"] and m["overshoot"] == 0.0
    assert m["peak_vb_v"] == 2.0 and m["peak_stroke_m"] == 0.0
    after = t >= 1.0
    assert m["rms_error_m"] == pytest.approx(math.sqrt(np.mean((y[after] - STEP_M) ** 2)))
    assert abs(m["steady_state_error_m"]) < 1e-12 * STEP_M + STEP_M * math.exp(-1.5 / 0.1)


def test_step_metrics_overshoot_and_a_run_that_never_settles():
    t = np.arange(0.0, 2.0, 0.002)
    y = np.where(t < 0.5, 0.0, 1.3 * STEP_M)
    zeros = np.zeros_like(t)
    m = step_metrics(t, y, zeros, zeros, zeros, 0.5, STEP_M)
    assert m["overshoot"] == pytest.approx(0.3)
    assert not m["settled"] and m["settling_s"] == pytest.approx(t[-1] - 0.5)
    with pytest.raises(ExperimentError, match="must be finite and non-zero"):
        step_metrics(t, y, zeros, zeros, zeros, 0.5, 0.0)
    with pytest.raises(ExperimentError, match="no samples after the step"):
        step_metrics(t, y, zeros, zeros, zeros, 5.0, STEP_M)


def test_the_tool_prints_one_json_object_of_every_mode(tmp_path, capsys):
    code = main(["--n", "1", "--duration", "2", "--jobs", "1", "--quiet", "--json", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    document = json.loads(out)
    assert list(document["bands"]) == list(DESIGNS)
    assert (tmp_path / "step.png").stat().st_size > 0
    per_case = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))["per_case"]
    text = table(per_case, STEP_M)
    assert text.count("\n| ") == 1 + len(DESIGNS) and "| base_integral |" in text


def test_the_tool_refuses_a_step_beyond_the_travel(usage_error):
    assert "argument --step: must be in [0.01, 12] in, got 12.5" in usage_error(main, ["--step", "12.5", "--json"])
