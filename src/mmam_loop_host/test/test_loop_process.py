"""The loop host with its loop in a process of its own (the default), over real loopback UDP: the
commands answer the frames, arm and e-stop reach the loop process, the report comes back, and the
process ends with the node. Correctness only (every wait is for a condition)."""

import json
import socket
import sys
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

sys.path.insert(0, str(Path(__file__).parent))

from replay import PARTS, record  # noqa: E402

from mmam_bridge.frame_log import DEVICE_TO_HOST, read_frame_log  # noqa: E402
from mmam_bridge.protocol import CommandFrame, decode  # noqa: E402
from mmam_common.ros import qos, services, topics  # noqa: E402
from mmam_loop_host.loop_host_node import LoopHostNode  # noqa: E402
from mmam_msgs.msg import ActuatorCommand  # noqa: E402
from mmam_testing.ports import free_udp_ports

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


class Peer(Node):
    def __init__(self, **kwargs):
        super().__init__("peer", **kwargs)
        self.commands = []
        self.create_subscription(ActuatorCommand, topics.COMMAND, self.commands.append, qos.COMMAND_QOS)
        self.arm = self.create_client(Trigger, services.BRIDGE_ARM)
        self.stop = self.create_client(Trigger, services.BRIDGE_ESTOP)




def test_the_loop_process_answers_frames_and_requests(graph, tmp_path):
    frames = [r.data for r in read_frame_log(record(tmp_path / "frames.log", "base", frames=60))
              if r.direction == DEVICE_TO_HOST]
    listen, camera = free_udp_ports(2)
    device = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    device.bind(("127.0.0.1", 0))
    device.settimeout(0.0)
    values = {"fifo_priority": 0, "side_priority": 0, "loop_process": True,
              "bridge.listen_port": listen, "bridge.camera_port": camera,
              "bridge.device_port": device.getsockname()[1], "bridge.report_file": str(tmp_path / "bridge.json"),
              "bridge.sensor_timeout_s": 1.0, "bridge.command_timeout_s": 1.0, "controller.mode": "base"}
    for part, section in PARTS.items():
        values.update({f"{part}.{k}": v for k, v in section.items() if f"{part}.{k}" not in values})
    host = graph.add(LoopHostNode(**graph.node_kwargs,
                                  parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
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
    device.close()
