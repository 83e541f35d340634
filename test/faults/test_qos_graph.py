"""Topics and QoS: the declared table (mmam_common.ros.qos_table) against the real graph (issue 13).

Every node of the graph (plant, sensors, estimator, controller, recorder, PRBS source, player)
is started in one process; for each graph topic the publishers and subscriptions the ROS graph
reports must be the declared ones, with the declared profiles, and every publisher /
subscription pair must be compatible (``rclpy.qos.qos_check_compatible``). Discovery carries
reliability, durability and deadline, not history and depth (local to an endpoint): those
are the declaration's. The table in
docs/interfaces.md is :func:`mmam_common.ros.qos_table.markdown` (checked by test/test_docs_and_scripts.py and by reproduce).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSCompatibility, qos_check_compatible

from mmam_common.ros import topics
from mmam_common.ros.qos_table import ENDPOINTS, PROFILES, Endpoint, describe

ROOT = Path(__file__).resolve().parents[2]
REPORTING = {"recorder", "controller", "estimator", "prbs", "accelerometer", "vision", "beam_view"}  # EndpointReporter
PLAYED = [topics.TRUTH, topics.SENSOR_LVDT, topics.SENSOR_ENCODER, topics.SENSOR_ACCEL, topics.SENSOR_VISION,
          topics.COMMAND, topics.EXTERNAL_FORCE, topics.CONTROLLER_STATUS, topics.DIAGNOSTICS]
# the conditions of ENDPOINTS' `when` that hold in the graph below
HOLDS = {"clocks lockstep, free_run", "publish_clock", "use_sim_time", "include_clock", "trigger lvdt",
         "when in the bag", "lockstep ack", "every node but plant and player", "when in topics", "wait_for_nodes"}


def _absolute(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def test_every_declared_publisher_subscriber_pair_is_compatible():
    for topic, endpoints in ENDPOINTS.items():
        for pub in (e for e in endpoints if e.role == "publisher"):
            for sub in (e for e in endpoints if e.role == "subscriber"):
                compatible, reason = qos_check_compatible(PROFILES[pub.profile], PROFILES[sub.profile])
                # the declarations leave liveliness at system_default, which only the graph can
                # check (it is compatible there: the next test requires OK)
                assert compatible == QoSCompatibility.OK or (
                    compatible == QoSCompatibility.WARNING and "system_default" in reason), (topic, pub, sub, reason)


def _player_bag(path: Path) -> Path:
    from rclpy.serialization import serialize_message

    from mmam_bag.graph_types import GRAPH_TOPIC_TYPES, message_class
    from mmam_bag.writer import BagWriter

    with BagWriter(path, fsync=False) as writer:
        for topic in PLAYED:
            writer.add_topic(_absolute(topic), GRAPH_TOPIC_TYPES[topic])
        for topic in PLAYED:
            message = message_class(GRAPH_TOPIC_TYPES[topic])()
            if topic == topics.TRUTH:  # rclpy and rosbags disagree on an empty float64[] (padding)
                message.modal_coordinates = message.modal_velocities = [0.0, 0.0, 0.0]
            writer.write(_absolute(topic), 1000, serialize_message(message))
    return path


@pytest.fixture
def whole_graph(graph, tmp_path):
    from mmam_bag.player_node import PlayerNode
    from mmam_bag.recorder_node import RecorderNode
    from mmam_controller.controller_node import ControllerNode
    from mmam_estimator.estimator_node import EstimatorNode
    from mmam_ident.prbs_node import PrbsNode
    from mmam_plant_sim.accelerometer_node import AccelerometerNode
    from mmam_plant_sim.beam_view_node import BeamViewNode
    from mmam_plant_sim.plant_node import PlantNode
    from mmam_plant_sim.vision_node import VisionNode

    sim = [Parameter("use_sim_time", value=True)]
    recorded = ",".join([*topics.ALL_GRAPH_TOPICS, topics.DIAGNOSTICS])
    nodes = [
        PlantNode(**graph.node_kwargs, parameter_overrides=[*sim, Parameter("wait_for_nodes", value="controller")]),
        AccelerometerNode(**graph.node_kwargs, parameter_overrides=sim),
        VisionNode(**graph.node_kwargs, parameter_overrides=sim),
        BeamViewNode(**graph.node_kwargs, parameter_overrides=sim),
        EstimatorNode(**graph.node_kwargs, parameter_overrides=sim),
        ControllerNode(**graph.node_kwargs, parameter_overrides=sim),
        RecorderNode(**graph.node_kwargs, parameter_overrides=[
            *sim, Parameter("output", value=str(tmp_path / "recorded")), Parameter("include_clock", value=True),
            Parameter("topics", value=recorded)]),
        PrbsNode(**graph.node_kwargs, parameter_overrides=sim),
        PlayerNode(**graph.node_kwargs, parameter_overrides=[
            *sim, Parameter("bag", value=str(_player_bag(tmp_path / "played"))), Parameter("mode", value="lockstep"),
            Parameter("exit_when_done", value=False)]),
    ]
    for node in nodes:
        graph.add(node)
    return graph, nodes


def _expected(endpoint: Endpoint, names: set[str]) -> set[str]:
    if endpoint.when and endpoint.when not in HOLDS:
        return set()
    if endpoint.node != "*":
        return {endpoint.node} & names
    return REPORTING if endpoint.profile == "READINESS_QOS" else names


def _discovered(cells: tuple[str, ...]) -> tuple[str, ...]:
    """What discovery tells of a profile: reliability, durability, deadline (history and depth are local)."""
    reliability, durability, _history, deadline = cells
    return reliability, durability, deadline


def _graph_endpoints(node, topic: str) -> set[tuple[str, str, tuple[str, ...]]]:
    found = set()
    for role, infos in (("publisher", node.get_publishers_info_by_topic(topic)),
                        ("subscriber", node.get_subscriptions_info_by_topic(topic))):
        for info in infos:
            found.add((info.node_name, role, _discovered(describe(info.qos_profile))))
    return found


@pytest.mark.graph
def test_the_graph_has_exactly_the_declared_endpoints_and_every_pair_is_compatible(whole_graph):
    graph, nodes = whole_graph
    names = {n.get_name() for n in nodes}
    probe = nodes[0]
    expected = {}
    for topic, endpoints in ENDPOINTS.items():
        wanted = set()
        for endpoint in endpoints:
            if endpoint.node == "player" and endpoint.role == "publisher" and endpoint.when == "when in the bag" \
                    and topic not in PLAYED:
                continue
            for name in _expected(endpoint, names):
                wanted.add((name, endpoint.role, _discovered(describe(PROFILES[endpoint.profile]))))
        expected[_absolute(topic)] = wanted
    # Local endpoints are in the graph cache at once; spin only to be sure (a condition, not a wait).
    graph.spin_until(lambda: all(expected[t] <= _graph_endpoints(probe, t) for t in expected), wall_timeout_s=20)
    for topic, wanted in expected.items():
        found = _graph_endpoints(probe, topic)
        ours = {e for e in found if e[0] in names}
        assert ours == wanted, (topic, "undeclared:", ours - wanted, "missing:", wanted - ours)
        publishers = probe.get_publishers_info_by_topic(topic)
        subscribers = probe.get_subscriptions_info_by_topic(topic)
        for pub in publishers:
            for sub in subscribers:
                compatible, reason = qos_check_compatible(pub.qos_profile, sub.qos_profile)
                assert compatible == QoSCompatibility.OK, (topic, pub.node_name, sub.node_name, reason)
