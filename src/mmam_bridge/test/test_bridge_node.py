"""The bridge node in a graph, on an in-memory transport: topics with one stamp, arm and
e-stop, commands out as frames, /diagnostics on a change of state."""

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from mmam_bridge.bridge_node import BridgeNode
from mmam_bridge.protocol import COMMAND_ARM, CommandFrame, SensorFrame, VisionFrame, encode
from mmam_bridge.transport import QueueTransport
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, services, topics
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EStop, LvdtStroke, TipAcceleration, VisionPosition

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

T = 2_000_000


class Collector(Node):
    def __init__(self, **kwargs):
        super().__init__("collector", **kwargs)
        self.got = {name: [] for name in ("lvdt", "encoder", "accel", "vision", "diagnostics")}
        for name, kind, topic in (("lvdt", LvdtStroke, topics.SENSOR_LVDT), ("encoder", BaseEncoder, topics.SENSOR_ENCODER),
                                  ("accel", TipAcceleration, topics.SENSOR_ACCEL),
                                  ("vision", VisionPosition, topics.SENSOR_VISION)):
            self.create_subscription(kind, topic, lambda m, n=name: self.got[n].append(m), qos.SENSOR_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.got["diagnostics"].append, qos.STATUS_QOS)
        self.command = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self.estop = self.create_publisher(EStop, topics.ESTOP, qos.COMMAND_QOS)
        self.arm = self.create_client(Trigger, services.BRIDGE_ARM)


def test_bridge_node_publishes_commands_and_guards(graph):
    fake = QueueTransport()
    bridge = graph.add(BridgeNode(transport=fake, **graph.node_kwargs, parameter_overrides=[
        Parameter("sensor_timeout_s", value=1.0), Parameter("command_timeout_s", value=1.0)]))
    c = graph.add(Collector(**graph.node_kwargs))
    assert graph.wait_for_discovery(bridge._lvdt) and graph.wait_for_discovery(c.command)
    # Not armed: a command goes out as zero, without ARM.
    for k in (1, 2, 3):
        fake.inbox.put(("device", encode(SensorFrame(k, k * T, 0.0031 + 0.0102 * 1.5, 0.042 + 1.0, 1000 + 20, 0))))
    fake.inbox.put(("device", b"junk"))
    fake.inbox.put(("camera", encode(VisionFrame(1, 3 * T, 320.0 + 2.0, 0.0, True))))
    assert graph.spin_until(lambda: all(len(c.got[n]) == 3 for n in ("lvdt", "encoder", "accel"))
                            and len(c.got["vision"]) == 1, wall_timeout_s=30)
    for i in range(3):
        stamps = {stamp_to_ns(c.got[n][i].header.stamp) for n in ("lvdt", "encoder", "accel")}
        assert len(stamps) == 1  # one stamp per sample
    assert c.got["accel"][0].acceleration == approx(1.5)
    assert c.got["lvdt"][0].stroke == approx(0.001)
    assert c.got["encoder"][0].counts == 20
    assert c.got["vision"][0].valid and c.got["vision"][0].position == approx(0.001)
    assert stamp_to_ns(c.got["vision"][0].header.stamp) == stamp_to_ns(c.got["accel"][2].header.stamp)  # exposure
    stamp = stamp_to_ns(c.got["accel"][2].header.stamp)

    def command(coil, base):
        msg = ActuatorCommand()
        set_stamp(msg.header.stamp, stamp)
        msg.coil_voltage, msg.base_voltage = coil, base
        before = len(fake.sent)
        c.command.publish(msg)
        assert graph.spin_until(lambda: len(fake.sent) > before, wall_timeout_s=30)
        return [f for f in fake.sent[before:] if isinstance(f, CommandFrame)][-1]

    first = command(3.0, 1.0)
    assert (first.coil_v, first.base_v, first.flags) == (0.0, 0.0, 0) and first.answers_seq == 3
    response = graph.call(c.arm)
    assert response.success, response.message
    armed = command(25.0, -1.0)
    assert (armed.coil_v, armed.base_v, armed.flags & COMMAND_ARM) == (10.0, -1.0, COMMAND_ARM)
    held = command(math.nan, 2.0)
    assert (held.coil_v, held.base_v) == (10.0, -1.0)
    # E-stop topic: disarmed at once, a zero frame out, /diagnostics says so, arming refused.
    before = len(fake.sent)
    c.estop.publish(EStop(engaged=True))
    assert graph.spin_until(lambda: bridge.core.state == "estop" and len(fake.sent) > before, wall_timeout_s=30)
    zero = fake.sent[-1]
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert graph.spin_until(lambda: any("estop" in s.message for d in c.got["diagnostics"] for s in d.status),
                            wall_timeout_s=30)
    refused = graph.call(c.arm)
    assert not refused.success and "e-stop" in refused.message
    report = bridge.report()
    assert report["sensor_drops"]["bad_magic"] == 1 and report["commands"]["commands_non_finite"] == 1


def approx(x):
    import pytest

    return pytest.approx(x, rel=1e-5, abs=1e-9)
