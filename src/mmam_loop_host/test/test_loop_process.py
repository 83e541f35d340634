"""The loop host with its loop in a process of its own (the default), over real loopback UDP: the
commands answer the frames, arm and e-stop reach the loop process, the report comes back, and the
process ends with the node. Correctness only (every wait is for a condition)."""

import json

import pytest
from rclpy.node import Node
from replay import device_frames, host_parameters
from std_srvs.srv import Trigger

from mmam_bridge.protocol import CommandFrame, decode
from mmam_common.ros import qos, services, topics
from mmam_loop_host.loop_host_node import LoopHostNode
from mmam_msgs.msg import ActuatorCommand
from mmam_testing.ports import free_udp_ports

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


class Peer(Node):
    def __init__(self, **kwargs):
        super().__init__("peer", **kwargs)
        self.commands = []
        self.create_subscription(ActuatorCommand, topics.COMMAND, self.commands.append, qos.COMMAND_QOS)
        self.arm = self.create_client(Trigger, services.BRIDGE_ARM)
        self.stop = self.create_client(Trigger, services.BRIDGE_ESTOP)




def test_the_loop_process_answers_frames_and_requests(graph, tmp_path, device):
    frames = device_frames(tmp_path / "frames.log", "base", 60)
    listen, camera = free_udp_ports(2)
    host = graph.add(LoopHostNode(**graph.node_kwargs, parameter_overrides=host_parameters({
        "loop_process": True, "bridge.listen_port": listen, "bridge.camera_port": camera,
        "bridge.device_port": device.getsockname()[1], "bridge.report_file": str(tmp_path / "bridge.json"),
        "bridge.sensor_timeout_s": 1.0, "bridge.command_timeout_s": 1.0, "controller.mode": "base"})))
    peer = graph.add(Peer(**graph.node_kwargs))
    assert graph.spin_until(lambda: host.child is not None and host.counts, wall_timeout_s=60)
    assert not host.in_process and host.child.poll() is None
    got = []

    def drain():
        while True:
            try:
                got.append(decode(device.recv(256)))
            except BlockingIOError:
                return

    for data in frames:  # from the device's port: the host takes frames only from its pinned peer
        device.sendto(data, ("127.0.0.1", listen))
    def answered():
        drain()
        return {c.answers_seq for c in got if isinstance(c, CommandFrame)}

    assert graph.spin_until(lambda: answered() >= set(range(1, len(frames) + 1)), wall_timeout_s=60)
    assert graph.spin_until(lambda: len(peer.commands) >= len(frames), wall_timeout_s=60)
    assert all(c.flags == 0 for c in got)  # disarmed start
    response = graph.call(peer.arm)
    assert response.success, response.message
    assert graph.call(peer.stop).success
    assert graph.spin_until(lambda: drain() or host.counts.get("state") == "estop", wall_timeout_s=30)
    child = host.child
    graph.remove(host)
    assert child.poll() is not None and child.returncode == 0
    report = json.loads((tmp_path / "bridge.json").read_text())
    assert report["state"] == "estop" and report["loop_host"]["process"] == "process"
    assert report["loop_host"]["counts"]["sensor_frames"] == len(frames)
    assert report["commands"]["commands_sent"] >= len(frames)
