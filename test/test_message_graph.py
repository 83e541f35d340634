"""Custom messages travel between nodes on one executor in an isolated domain."""

import math

import pytest
from rclpy.node import Node

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_msgs.msg import ActuatorCommand, EndPointEstimate, PlantState


class _Talker(Node):
    def __init__(self, **kwargs):
        super().__init__("talker", **kwargs)
        self.command_pub = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self.truth_pub = self.create_publisher(PlantState, topics.TRUTH, qos.SENSOR_QOS)


class _Listener(Node):
    def __init__(self, **kwargs):
        super().__init__("listener", **kwargs)
        self.commands: list[ActuatorCommand] = []
        self.truths: list[PlantState] = []
        self.create_subscription(ActuatorCommand, topics.COMMAND, self.commands.append, qos.COMMAND_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self.truths.append, qos.SENSOR_QOS)


@pytest.mark.graph
def test_custom_messages_reach_another_node(graph):
    talker = graph.add(_Talker(**graph.node_kwargs))
    listener = graph.add(_Listener(**graph.node_kwargs))
    assert graph.wait_for_discovery(talker.command_pub)
    assert graph.wait_for_discovery(talker.truth_pub)

    for k in range(50):
        command = ActuatorCommand(coil_voltage=0.1 * k, base_voltage=-0.2 * k)
        set_stamp(command.header.stamp, k * 2_000_000)
        talker.command_pub.publish(command)
    truth = PlantState(tip_position=0.004, modal_coordinates=[1.0, -2.0, 3.0], stroke_at_stop=True)
    talker.truth_pub.publish(truth)

    assert graph.spin_until(lambda: len(listener.commands) == 50 and len(listener.truths) == 1)
    stamps = [stamp_to_ns(c.header.stamp) for c in listener.commands]
    assert stamps == [k * 2_000_000 for k in range(50)]
    assert math.isclose(listener.commands[49].coil_voltage, 4.9)
    assert list(listener.truths[0].modal_coordinates) == [1.0, -2.0, 3.0]
    assert listener.truths[0].stroke_at_stop is True


@pytest.mark.graph
def test_two_harnesses_are_isolated():
    from mmam_testing.graph_harness import GraphHarness

    with GraphHarness() as first, GraphHarness() as second:
        assert first.domain_id != second.domain_id
        talker = first.add(_Talker(**first.node_kwargs))
        other = second.add(_Listener(**second.node_kwargs))
        mine = first.add(_Listener(**first.node_kwargs))
        assert first.wait_for_discovery(talker.command_pub)
        talker.command_pub.publish(ActuatorCommand(coil_voltage=1.0))
        assert first.spin_until(lambda: len(mine.commands) == 1)
        for _ in range(20):
            second.spin_once(timeout_sec=0.01)
        assert other.commands == []
        assert talker.command_pub.get_subscription_count() == 1


def test_estimate_covariance_is_fixed_size():
    msg = EndPointEstimate(covariance=[1.0, 0.0, 0.0, 2.0])
    assert len(msg.covariance) == 4
