"""Fault suite, SIGKILL: the graph as separate processes (mmam_experiments.runners.processes), one killed
at a time, in lockstep and in wall_clock mode (docs/reliability.md "Fault suite").

Lockstep: a killed controller stalls simulated time by design; the plant says so (WARN, then
ERROR naming what it waits for) and goes on when a new controller comes. A killed estimator is
answered by the controller's watchdog. Wall clock: the plant applies zero. A killed plant kills
no other node. The wall timeouts are safety nets only.
"""

from __future__ import annotations

import signal

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from mmam_common.ros import qos, topics
from mmam_common.ros.in_process import InProcessGraph
from mmam_experiments.case import GRAPH_NODES, node_parameters, paper_case
from mmam_experiments.runners.processes import ProcessGraph

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

NODES = [n for n in GRAPH_NODES if n != "recorder"]


def _graph(tmp_path, wall_clock: bool) -> ProcessGraph:
    params = node_parameters(paper_case("mmam", strike_time_s=0.5, duration_s=5.0), separate_processes=True,
                             wall_clock=wall_clock)
    params["plant"].update(stop_after_s=0.0, exit_on_stop=False, lockstep_timeout_s=0.5, stall_error_s=1.5)
    return ProcessGraph(tmp_path / "run", params)


def _kill(graph: ProcessGraph, name: str) -> None:
    exits = graph.stop([name], signum=signal.SIGKILL)
    assert exits[name].returncode == -signal.SIGKILL


@pytest.fixture()
def observer(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # as the node processes
    made = []

    def make(domain_id):
        graph = InProcessGraph(domain_id=domain_id)
        node = graph.add(__import__("rclpy.node", fromlist=["Node"]).Node("observer", **graph.node_kwargs))
        statuses: list = []

        def on_diagnostics(array):
            statuses.extend(s for s in array.status if "plant simulator" in s.name)

        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.STATUS_QOS)
        made.append(graph)
        return graph, statuses

    yield make
    for graph in made:
        graph.close()


def test_sigkill_in_lockstep(tmp_path, observer):
    graph = _graph(tmp_path, wall_clock=False)
    try:
        graph.start_all(NODES)
        assert graph.wait_for_log("plant", "step 0 published", 120)
        watch, plant_statuses = observer(graph.domain_id)
        assert watch.spin_until(lambda: any(s.level == DiagnosticStatus.OK for s in plant_statuses), wall_timeout_s=60)
        _kill(graph, "controller")
        assert watch.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for s in plant_statuses),
                                wall_timeout_s=60)
        error = next(s for s in plant_statuses if s.level == DiagnosticStatus.ERROR)
        assert "lockstep stalled" in error.message and "waiting for mmam/command" in error.message
        assert any(s.level == DiagnosticStatus.WARN and "stalled" in s.message for s in plant_statuses)
        graph.start("controller")
        assert graph.wait_for_log("plant", "lockstep goes on", 120)
        _kill(graph, "estimator")
        assert graph.wait_for_log("controller", "watchdog: no estimate", 60)
        _kill(graph, "plant")
        assert not watch.spin_until(lambda: not all(graph.alive(n) for n in ("accelerometer", "vision", "controller")),
                                    wall_timeout_s=2.0)
    finally:
        graph.stop()
        graph.close()


def test_sigkill_in_wall_clock(tmp_path):
    graph = _graph(tmp_path, wall_clock=True)
    try:
        graph.start_all(NODES)
        assert graph.wait_for_log("plant", "step 0 published", 120)
        assert graph.wait_for_log("plant", "first command received", 60)
        _kill(graph, "controller")
        assert graph.wait_for_log("plant", "applying zero until the next command", 60), graph.log_text("plant")[-3000:]
        graph.start("controller")
        assert graph.wait_for_log("plant", "commands are back", 60)
        _kill(graph, "estimator")
        assert graph.wait_for_log("controller", "watchdog", 60), graph.log_text("controller")[-3000:]
        _kill(graph, "plant")
        for name in ("accelerometer", "vision", "controller"):
            assert graph.wait_exit(name, 2.0) is None, f"{name} exited after the plant was killed"
    finally:
        graph.stop()
        graph.close()
