"""run_rig's layouts and its two new results (no run: the parser and the result functions)."""

import math

import pytest

from mmam_experiments.checks.rig_bench import VARIANTS
from mmam_experiments.runners import run_rig as rig_run


def test_run_rig_needs_no_arguments_and_runs_the_loop_host():
    args = rig_run.build_parser().parse_args([])
    assert args.mode == "mmam" and args.out == "" and args.layout is None and args.compose is None


def test_compose_belongs_to_the_node_layout(capsys):
    assert rig_run.main(["--layout", "loop_host", "--compose", "none"]) == 2
    assert "only with --layout nodes" in capsys.readouterr().err
    assert rig_run.main(["--loop-param", "fifo_priority=200"]) == 2
    assert "fifo_priority" in capsys.readouterr().err
    assert rig_run.main(["--loop-param", "nonsense"]) == 2


def test_the_loop_host_parameters_are_checked():
    assert rig_run.loop_host_params(["switch_interval_s=0.005", "publish=false"]) == {
        "switch_interval_s": 0.005, "publish": False}
    with pytest.raises(rig_run.ParameterError, match="--loop-param: expected NAME=VALUE"):
        rig_run.loop_host_params(["cpu"])


def test_deadline_miss_fraction_and_loop_latency():
    assert rig_run.deadline_miss_fraction({"deadline_ticks": 400, "deadline_misses": 3}) == pytest.approx(0.0075)
    assert rig_run.deadline_miss_fraction({"ticks": 10}) is None
    host = {"loop_host": {"latency": {"n": 5, "p50_ms": 0.1, "p99_ms": 0.4, "max_ms": 0.9}},
            "command_latency": {"n": 5, "p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0}}
    assert rig_run.loop_latency_ms(host) == {"p50": 0.1, "p99": 0.4, "max": 0.9, "n": 5}
    nodes = {"command_latency": {"n": 2, "p50_ms": 2.0, "p99_ms": 14.0, "max_ms": 20.0}}
    assert rig_run.loop_latency_ms(nodes)["p99"] == 14.0
    assert math.isnan(rig_run.loop_latency_ms({"command_latency": {"n": 0}})["p50"])


def test_the_bench_has_the_limit_the_loop_host_and_the_nodes():
    assert VARIANTS["bare"].layout == "bare" and VARIANTS["loop_host"].layout == "loop_host"
    assert VARIANTS["composed"].layout == "nodes" and VARIANTS["composed"].compose
    with pytest.raises(rig_run.ParameterError, match="layout"):
        rig_run.RigRun("mmam", "/nonexistent/x", layout="threads")


@pytest.mark.graph
def test_the_bare_loop_prints_the_bridges_report_line_without_importing_rclpy():
    import subprocess
    import sys

    from mmam_bridge.bridge_node import REPORT_PREFIX
    from mmam_loop_host import bare_loop

    assert bare_loop.REPORT_PREFIX == REPORT_PREFIX
    code = "import sys, mmam_loop_host.bare_loop, mmam_loop_host.loop_process; print('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_a_run_that_disarmed_is_a_failed_run_with_its_reason():
    from mmam_experiments.runners.run_rig import run_failure

    assert run_failure({"state": "armed", "reason": "armed by request"}) is None
    why = run_failure({"state": "device_lost", "reason": "no sensor frame for 51 ms: disarmed, commanding zero"})
    assert why is not None and "device_lost" in why and "51 ms" in why
    assert run_failure(None) == "no bridge report"
    # A managed run ends at the lifecycle's deactivate: the state it left active in counts.
    deactivated = {"state": "disarmed", "reason": "deactivated: disarmed",
                   "deactivated_from": {"state": "armed", "reason": "armed by request"}}
    assert run_failure(deactivated) is None
    lost = {**deactivated, "deactivated_from": {"state": "device_lost", "reason": "no sensor frame for 60 ms"}}
    assert "device_lost" in run_failure(lost)


@pytest.mark.parametrize("layout", ["loop_host", "nodes", "bare"])
def test_the_rig_node_waits_for_run_rig_to_manage_it_and_beam_view_draws(tmp_path, layout):
    import yaml

    run = rig_run.RigRun("mmam", tmp_path / "run", layout=layout)
    try:
        document = yaml.safe_load(run.graph.params_file.read_text())
    finally:
        run.close()
    if layout == "loop_host":
        section = document["loop_host"]["ros__parameters"]
        assert section["autostart"] is False and section["bridge"]["auto_arm"] is False
    elif layout == "nodes":
        section = document["bridge"]["ros__parameters"]
        assert section["autostart"] is False and section["auto_arm"] is False
    else:  # no ROS: the bare loop arms itself
        assert document["loop_host"]["ros__parameters"]["bridge"]["auto_arm"] is True
    assert ("beam_view" in run.nodes) == (layout != "bare")


def test_the_lifecycle_goes_into_the_summary():
    results = {"lifecycle": {"node": "loop_host", "arm": [], "transitions": [
        {"transition": "configure", "success": True, "state": "inactive", "t_ns": 1, "took_s": 1.0},
        {"transition": "activate", "success": False, "state": "inactive", "t_ns": 2, "took_s": 0.1}]}}
    assert rig_run.summary_lines(results) == [
        "lifecycle of loop_host: configure ok -> inactive, activate FAILED -> inactive"]
