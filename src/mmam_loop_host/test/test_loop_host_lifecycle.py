"""The loop host's lifecycle through lifecycle_msgs' change_state / get_state from a test client:
in a thread on an in-memory transport (every transition, a transport failure), and in its loop
process on UDP (a device that never answers: configure fails, the loop process ends)."""

import pytest
from replay import device_frames, host_parameters

from mmam_bridge.protocol import COMMAND_ARM, CommandFrame
from mmam_bridge.transport import QueueTransport
from mmam_common.ros import qos, topics
from mmam_loop_host.loop_host_node import LoopHostNode
from mmam_msgs.msg import LvdtStroke
from mmam_testing.lifecycle import LifecycleTestClient
from mmam_testing.ports import free_udp_ports

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)


class Client(LifecycleTestClient):
    def __init__(self, **kwargs):
        super().__init__("loop_host", **kwargs)
        self.lvdt = []
        self.create_subscription(LvdtStroke, topics.SENSOR_LVDT, self.lvdt.append, qos.SENSOR_QOS)


def _overrides(extra):
    return host_parameters({"autostart": False, "device_timeout_s": 0.5, **extra})


def test_the_loop_host_goes_through_every_transition_and_a_transport_failure(graph, tmp_path):
    frames = device_frames(tmp_path / "frames.log", "base", 40)
    fake = QueueTransport()
    host = graph.add(LoopHostNode(transport=fake, **graph.node_kwargs, parameter_overrides=_overrides({
        "controller.mode": "base", "bridge.report_file": str(tmp_path / "bridge.json")})))
    c = graph.add(Client(**graph.node_kwargs))
    lc, spin = c.lifecycle, graph.spin_until
    assert lc.state(spin) == "unconfigured" and host.loop is None
    refused = c.arm(graph)
    assert not refused.success and "unconfigured" in refused.message
    assert not lc.change("activate", spin) and lc.state(spin) == "unconfigured"
    # No device: configure fails back to unconfigured, the loop stopped, the reason said.
    assert not lc.change("configure", spin) and lc.state(spin) == "unconfigured"
    assert "did not answer within 0.5 s" in host.lifecycle.reason and not host.loop.runner.running
    assert spin(lambda: any("did not answer" in m for m in c.lifecycle_messages()), wall_timeout_s=30)
    # Configure with the device: inactive publishes the sensors, every frame zero, arming refused.
    for data in frames[:10]:
        fake.inbox.put(("device", data))
    assert graph.wait_for_discovery(host._lvdt)
    assert lc.change("configure", spin) and lc.state(spin) == "inactive"
    assert spin(lambda: len(c.lvdt) >= 10, wall_timeout_s=30)
    sent = [f for f in fake.sent if isinstance(f, CommandFrame)]
    assert sent and all(f.flags == 0 and f.coil_v == 0.0 and f.base_v == 0.0 for f in sent)
    refused = c.arm(graph)
    assert not refused.success and "inactive" in refused.message
    # Active: armed by request, the next answers carry ARM.
    assert lc.change("activate", spin) and lc.state(spin) == "active"
    for data in frames[10:20]:
        fake.inbox.put(("device", data))
    assert spin(lambda: len(c.lvdt) >= 20, wall_timeout_s=30)
    armed = c.arm(graph)
    assert armed.success, armed.message
    before = len(fake.sent)
    for data in frames[20:30]:
        fake.inbox.put(("device", data))
    assert spin(lambda: len(fake.sent) >= before + 10, wall_timeout_s=30)
    assert any(f.flags & COMMAND_ARM for f in fake.sent[before:])
    # Deactivate: disarmed, a zero frame, arming refused.
    assert lc.change("deactivate", spin) and lc.state(spin) == "inactive"
    assert spin(lambda: host.counts.get("state") == "disarmed", wall_timeout_s=30)
    zero = fake.sent[-1]
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert "deactivated" in host.counts["reason"]
    assert not c.arm(graph).success
    # A transport failure while inactive: error processing (its own cleanup), unconfigured.
    fake.fail(OSError(5, "the cable is out"))
    assert spin(lambda: host.lifecycle.state == "unconfigured", wall_timeout_s=30)
    assert lc.state(spin) == "unconfigured" and not host.loop.runner.running
    assert spin(lambda: any("the cable is out" in m for m in c.lifecycle_messages()), wall_timeout_s=30)
    assert spin(c.went_through_error_processing, wall_timeout_s=30)
    # Configure again, then shut down from active: finalized, the loop stopped.
    for data in frames[30:]:
        fake.inbox.put(("device", data))
    assert lc.change("configure", spin) and lc.change("activate", spin)
    assert lc.change("shutdown", spin) and lc.state(spin) == "finalized"
    assert not host.loop.runner.running and host.final is not None
    goals = [(t.transition, t.goal) for t in host.lifecycle.history]
    assert goals == [("configure", "unconfigured"), ("configure", "inactive"), ("activate", "active"),
                     ("deactivate", "inactive"), ("cleanup", "errorprocessing"), ("error_processing", "unconfigured"),
                     ("configure", "inactive"), ("activate", "active"), ("shutdown", "finalized")]


def test_in_its_loop_process_a_device_that_never_answers_fails_configure(graph, device):
    listen, camera = free_udp_ports(2)
    host = graph.add(LoopHostNode(**graph.node_kwargs, parameter_overrides=_overrides({
        "loop_process": True, "bridge.listen_port": listen, "bridge.camera_port": camera,
        "bridge.device_port": device.getsockname()[1], "controller.mode": "base"})))  # the pinned device: never sends
    c = graph.add(Client(**graph.node_kwargs))
    assert not c.lifecycle.change("configure", graph.spin_until, timeout_s=90)
    assert c.lifecycle.state(graph.spin_until) == "unconfigured"
    assert f"no sensor frame from 127.0.0.1:{device.getsockname()[1]}" in host.lifecycle.reason
    assert host.child is not None and host.child.poll() is not None  # the loop process ended
