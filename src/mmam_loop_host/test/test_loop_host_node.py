"""The loop host node in a graph, on an in-memory transport: the topics of the three nodes it
replaces, their services and inputs (arm, e-stop service and topic, setpoint), /diagnostics with
the loop's counts, run-time parameters (design re-designed, the rest refused), the report and the
frame log."""

import json

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from replay import host_parameters, record
from std_srvs.srv import Trigger

from mmam_bridge.frame_log import HOST_TO_DEVICE, read_frame_log
from mmam_bridge.protocol import COMMAND_ARM, CommandFrame
from mmam_bridge.transport import QueueTransport
from mmam_common.ros import qos, services, topics
from mmam_loop_host.loop_host_node import LoopHostNode
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ControllerStatus,
    EndPointEstimate,
    EStop,
    LvdtStroke,
    Setpoint,
    TipAcceleration,
    VisionPosition,
)

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

TOPICS = {"lvdt": (LvdtStroke, topics.SENSOR_LVDT), "encoder": (BaseEncoder, topics.SENSOR_ENCODER),
          "accel": (TipAcceleration, topics.SENSOR_ACCEL), "vision": (VisionPosition, topics.SENSOR_VISION),
          "estimate": (EndPointEstimate, topics.ESTIMATE), "command": (ActuatorCommand, topics.COMMAND)}


class Peer(Node):
    def __init__(self, **kwargs):
        super().__init__("peer", **kwargs)
        self.got = {name: [] for name in (*TOPICS, "status", "diagnostics")}
        for name, (kind, topic) in TOPICS.items():
            self.create_subscription(kind, topic, self.got[name].append, qos.SENSOR_QOS)
        self.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, self.got["status"].append, qos.STATUS_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.got["diagnostics"].append, qos.STATUS_QOS)
        self.estop = self.create_publisher(EStop, topics.ESTOP, qos.COMMAND_QOS)
        self.setpoint = self.create_publisher(Setpoint, topics.SETPOINT, qos.SETPOINT_QOS)
        self.arm = self.create_client(Trigger, services.BRIDGE_ARM)
        self.stop = self.create_client(Trigger, services.BRIDGE_ESTOP)
        self.parameters = self.create_client(SetParameters, "/loop_host/set_parameters")


def _overrides(tmp_path):
    return host_parameters({"bridge.frame_log": str(tmp_path / "host.log"),
                            "bridge.report_file": str(tmp_path / "bridge.json"), "controller.mode": "mmam"})


def test_the_loop_host_node_replaces_bridge_estimator_and_controller(graph, tmp_path):
    records = [r for r in read_frame_log(record(tmp_path / "frames.log", "mmam", frames=120)) if r.direction != HOST_TO_DEVICE]
    transport = QueueTransport()
    host = graph.add(LoopHostNode(transport=transport, **graph.node_kwargs, parameter_overrides=_overrides(tmp_path)))
    peer = graph.add(Peer(**graph.node_kwargs))
    assert graph.wait_for_discovery(host._command) and graph.wait_for_discovery(peer.estop)
    assert graph.spin_until(lambda: host.loop is not None and host.loop.runner.running and host.counts, wall_timeout_s=30)
    assert host.loop.runner.scheduling == "normal" and host.in_process
    for r in records:
        transport.inbox.put(("device" if r.direction == 0 else "camera", r.data))
    n_frames = sum(1 for r in records if r.direction == 0)
    assert graph.spin_until(lambda: len(peer.got["command"]) == n_frames and len(peer.got["estimate"]) == n_frames,
                            wall_timeout_s=60)
    for name in ("lvdt", "encoder", "accel"):
        assert len(peer.got[name]) == n_frames
    assert peer.got["vision"] and peer.got["status"]
    assert [m.header.stamp for m in peer.got["command"]] == [m.header.stamp for m in peer.got["accel"]]
    # Disarmed start: every frame so far went out with zero and no ARM.
    sent = [f for f in transport.sent if isinstance(f, CommandFrame)]
    assert sent and all(f.flags == 0 and f.coil_v == 0.0 and f.base_v == 0.0 for f in sent)
    # The arm service works like the bridge's (the sensors are live only while frames arrive:
    # here the arrival times are the host's own clock, so frames just received count).
    response = graph.call(peer.arm, Trigger.Request())
    assert response.success, response.message
    # E-stop service: a zero, disarmed frame at once.
    before = len(transport.sent)
    assert graph.call(peer.stop, Trigger.Request()).success
    assert graph.spin_until(lambda: len(transport.sent) > before, wall_timeout_s=30)
    zero = transport.sent[-1]
    assert (zero.coil_v, zero.base_v, zero.flags & COMMAND_ARM) == (0.0, 0.0, 0)
    # E-stop topic held: arming refused.
    peer.estop.publish(EStop(engaged=True))
    assert graph.spin_until(lambda: host.loop.core.bridge._estop_held, wall_timeout_s=30)
    refused = graph.call(peer.arm, Trigger.Request())
    assert not refused.success and "e-stop" in refused.message
    # A setpoint of another frame is refused and counted.
    bad = Setpoint()
    bad.header.frame_id = "slide"
    peer.setpoint.publish(bad)
    assert graph.spin_until(lambda: host.loop.core.controller_stage.rejected_setpoints == 1, wall_timeout_s=30)
    # Run-time parameters: the design re-designs, everything else is refused.
    request = SetParameters.Request(parameters=[Parameter("controller.q1", value=2.0).to_parameter_msg()])
    assert graph.call(peer.parameters, request).results[0].successful
    assert host.loop.core.controller_stage.redesigns == 1
    request = SetParameters.Request(parameters=[Parameter("estimator.gate_threshold", value=9.0).to_parameter_msg()])
    result = graph.call(peer.parameters, request).results[0]
    assert not result.successful and "cannot be changed at run time" in result.reason
    # /diagnostics: the bridge, the estimator and the loop's counts.
    # (the publishing time has quantiles once a frame was published: a status of the first
    # second may come before, so the test waits for one that has them all)
    wanted = {"loop.late_answers", "loop.overruns", "channel.dropped", "scheduling", "publish_per_frame.p99_ms",
              "collector.passes_by_generation"}

    def loop_keys():
        return [{v.key for v in s.values} for d in peer.got["diagnostics"] for s in d.status if s.name.endswith(": loop")]

    assert graph.spin_until(lambda: any(wanted <= keys for keys in loop_keys()), wall_timeout_s=30), loop_keys()
    graph.remove(host)
    report = json.loads((tmp_path / "bridge.json").read_text())
    assert report["commands"]["commands_sent"] >= n_frames and report["loop_host"]["counts"]["sensor_frames"] == n_frames
    assert report["loop_host"]["channel"]["dropped"] == 0 and report["loop_host"]["process"] == "thread"
    assert report["loop_host"]["collector"]["passes_by_generation"] is not None
    logged = list(read_frame_log(tmp_path / "host.log"))
    assert sum(1 for r in logged if r.direction == 0) == n_frames
    assert sum(1 for r in logged if r.direction == HOST_TO_DEVICE) == len(transport.sent)
