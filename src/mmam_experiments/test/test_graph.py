"""Graph tests: the controller node in the full lockstep graph (one executor, sim time).

Kept short in sim time: the full graph runs a few hundred steps per second here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmam_common.rig.units import INCH_M
from mmam_experiments.analysis import analyze_bag
from mmam_experiments.case import paper_case
from mmam_experiments.runners.impulse_experiment import REPORT_KEYS, main, run_graph_experiment
from mmam_msgs.msg import ControllerStatus

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


def test_estimator_killed_gives_zero_commands_and_the_plant_keeps_going():
    kill_s, duration_s, period_s = 0.3, 0.6, 0.002
    run = run_graph_experiment(
        paper_case("mmam", strike_time_s=0.15, duration_s=duration_s),
        # The watchdog's wall-clock timeout: above the stalls of a loaded CI machine (one of more than
        # 0.2 s fired it before the kill once), and the lockstep plant waits for it, so the simulated
        # times below do not depend on it.
        overrides={"controller": {"input_timeout_s": 1.0}}, kill_estimator_at_s=kill_s,
    )
    commands = run["messages"]["mmam/command"]
    statuses = run["messages"]["mmam/controller/status"]
    stamps = np.array([c.header.stamp.sec + c.header.stamp.nanosec * 1e-9 for c in commands])
    # The plant kept stepping to the end: every step was answered (the final state too).
    assert stamps[-1] == pytest.approx(duration_s)
    assert run["watchdog_steps"] > 0
    # Within 2 periods of the kill every command is zero and the status says why.
    late = stamps >= kill_s + 2 * period_s
    assert all(c.coil_voltage == 0.0 and c.base_voltage == 0.0 for c, s in zip(commands, late) if s)
    late_status = [s for s in statuses if s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 >= kill_s + 2 * period_s]
    assert late_status and all(s.state == ControllerStatus.STATE_WATCHDOG for s in late_status)
    assert "no estimate" in late_status[0].reason
    # Before the kill the loop ran normally: waiting for the estimate to converge, then acting.
    early = [s for s in statuses if s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 < kill_s - 2 * period_s]
    states = [s.state for s in early]
    engaged = states.index(ControllerStatus.STATE_OK)
    assert 0 < engaged and set(states[:engaged]) == {ControllerStatus.STATE_WAITING}
    assert set(states[engaged:]) == {ControllerStatus.STATE_OK}
    assert "waiting for the estimate to converge" in early[0].reason
    assert any(abs(c.base_voltage) > 0 for c, s in zip(commands, stamps) if s < kill_s)


def test_mmam_keeps_stroke_and_voltages_within_limits(tmp_path, capsys):
    bag = tmp_path / "impulse_bag"
    run = run_graph_experiment(paper_case("mmam", strike_time_s=0.2, duration_s=1.0), bag_dir=str(bag))
    metrics = run["metrics"]
    assert run["watchdog_steps"] == 0
    assert metrics["peak_stroke_m"] <= 0.18 * INCH_M
    assert metrics["peak_vm_v"] <= 10.0 and metrics["peak_vb_v"] <= 10.0
    assert metrics["peak_vm_v"] > 0.0 and metrics["peak_vb_v"] > 0.0
    assert metrics["peak_y_m"] > 1e-3  # the strike really moved the tip
    statuses = run["messages"]["mmam/controller/status"]
    assert all(s.mode == "mmam" and len(s.state_estimate) == 8 for s in statuses)
    # The recorded bag gives the same metrics (strike time found from the truth topic).
    from_bag = analyze_bag(bag, plot_dir=tmp_path / "figs")
    assert from_bag["mode"] == "mmam"
    assert from_bag["strike_time_s"] == pytest.approx(0.2)
    for key in REPORT_KEYS[1:]:
        assert from_bag[key] == pytest.approx(metrics[key], rel=1e-9, abs=1e-12), key
    assert (tmp_path / "figs" / "impulse_response.png").stat().st_size > 0
    assert main(["--from-bag", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["peak_y_m"] == pytest.approx(metrics["peak_y_m"])
