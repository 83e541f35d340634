"""The bridge's lifecycle: the pure state machine (RigLifecycle, BridgeCore's active gate) and
every transition of the node driven through lifecycle_msgs' change_state / get_state from a test
client, the bad ones included (activate before configure, a device that never answers, a
transport that fails)."""

import pytest
from lifecycle_msgs.msg import Transition
from rclpy.parameter import Parameter

from mmam_bridge.bridge_core import BridgeCore, SafetyState
from mmam_bridge.bridge_node import BridgeNode
from mmam_bridge.calibration import load_calibration
from mmam_bridge.lifecycle import (
    ACTIVE,
    ERROR,
    ERROR_PROCESSING,
    FAILURE,
    FINALIZED,
    INACTIVE,
    SUCCESS,
    UNCONFIGURED,
    LifecycleError,
    RigLifecycle,
    next_state,
)
from mmam_bridge.node_params import default_calibration_file
from mmam_bridge.protocol import COMMAND_ARM, CommandFrame, SensorFrame, decode, encode
from mmam_bridge.transport import QueueTransport
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_msgs.msg import ActuatorCommand, LvdtStroke
from mmam_testing.lifecycle import LifecycleTestClient

T = 2_000_000


# ---------------------------------------------------------------------- pure


def test_the_state_machine_follows_the_standard_transitions():
    assert next_state(UNCONFIGURED, "configure", SUCCESS) == INACTIVE
    assert next_state(UNCONFIGURED, "configure", FAILURE) == UNCONFIGURED
    assert next_state(INACTIVE, "activate", SUCCESS) == ACTIVE
    assert next_state(ACTIVE, "deactivate", SUCCESS) == INACTIVE
    assert next_state(ACTIVE, "deactivate", ERROR) == ERROR_PROCESSING
    assert next_state(INACTIVE, "cleanup", SUCCESS) == UNCONFIGURED
    for state in (UNCONFIGURED, INACTIVE, ACTIVE):
        assert next_state(state, "shutdown", SUCCESS) == FINALIZED
    with pytest.raises(LifecycleError, match="activate is not possible from unconfigured"):
        next_state(UNCONFIGURED, "activate", SUCCESS)
    with pytest.raises(LifecycleError, match="'launch' is not a transition"):
        next_state(UNCONFIGURED, "launch", SUCCESS)


def test_a_transport_failure_goes_through_error_processing_and_arming_needs_active():
    lc = RigLifecycle()
    assert "unconfigured" in lc.arm_refusal() and "configure, then activate" in lc.arm_refusal()
    assert lc.fail_transport("cable out") is None  # nothing open: nothing to do
    lc.finish("configure", SUCCESS, "ok", 1)
    assert "activate it" in lc.arm_refusal()
    lc.finish("activate", SUCCESS, "ok", 2)
    assert lc.arm_refusal() == "" and lc.level() == 0
    assert lc.fail_transport("transport failed: cable out") == "deactivate"
    assert lc.fail_transport("again") is None  # one pending failure at a time
    assert lc.level() == 2
    lc.finish("deactivate", ERROR, lc.transport_failure, 3)
    assert lc.state == ERROR_PROCESSING
    assert lc.clear_failure() == "transport failed: cable out"
    assert lc.error_processed(True, "transport closed", 4) == UNCONFIGURED
    assert [r.goal for r in lc.history] == [INACTIVE, ACTIVE, ERROR_PROCESSING, UNCONFIGURED]
    assert lc.level() == 2 and lc.report()["state"] == UNCONFIGURED
    # From inactive the node's own transition is cleanup.
    lc.finish("configure", SUCCESS, "ok", 5)
    assert lc.fail_transport("gone") == "cleanup"
    with pytest.raises(LifecycleError, match="not under way"):
        RigLifecycle().error_processed(True, "x", 0)


def test_the_core_arms_only_while_active_and_deactivating_disarms_with_a_zero_frame():
    core = BridgeCore(load_calibration(default_calibration_file()), active=False)
    core.on_sensor_frame(SensorFrame(1, T, 0.0031, 0.042, 1000, 0), 10 * T)
    ok, message = core.arm(10 * T)
    assert not ok and "not active" in message
    assert core.set_active(True, 10 * T, "activated") is None
    assert core.arm(10 * T)[0] and core.state == SafetyState.ARMED
    zero = decode(core.set_active(False, 11 * T, "deactivated"))
    assert isinstance(zero, CommandFrame) and (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert core.state == SafetyState.DISARMED and core.reason == "deactivated: disarmed"
    assert core.report()["deactivated_from"] == {"state": "armed", "reason": "armed by request"}
    assert core.device_answered


# ---------------------------------------------------------------------- the node


class Client(LifecycleTestClient):
    def __init__(self, **kwargs):
        super().__init__("bridge", **kwargs)
        self.lvdt = []
        self.create_subscription(LvdtStroke, topics.SENSOR_LVDT, self.lvdt.append, qos.SENSOR_QOS)
        self.command = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)


def _arm(graph, client):
    return client.arm(graph)


def _frames(fake, first, n=3):
    for k in range(first, first + n):
        fake.inbox.put(("device", encode(SensorFrame(k, k * T, 0.0031, 0.042, 1000, 0))))


def _command(graph, client, fake, stamp_ns):
    msg = ActuatorCommand()
    set_stamp(msg.header.stamp, stamp_ns)
    msg.coil_voltage, msg.base_voltage = 3.0, 1.0
    before = len(fake.sent)
    client.command.publish(msg)
    assert graph.spin_until(lambda: len(fake.sent) > before, wall_timeout_s=30)
    return [f for f in fake.sent[before:] if isinstance(f, CommandFrame)][-1]


@pytest.mark.graph
def test_every_transition_through_the_lifecycle_services(graph):
    fake = QueueTransport()
    bridge = graph.add(BridgeNode(transport=fake, **graph.node_kwargs, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("device_timeout_s", value=0.3),
        Parameter("sensor_timeout_s", value=1.0), Parameter("command_timeout_s", value=1.0)]))
    c = graph.add(Client(**graph.node_kwargs))
    lc = c.lifecycle
    spin = graph.spin_until
    assert lc.state(spin) == "unconfigured" and bridge.transport is None
    refused = _arm(graph, c)
    assert not refused.success and "unconfigured" in refused.message
    # Activate before configure: refused, by label and by id; the node lives on.
    assert not lc.change("activate", spin)
    assert not lc.change(Transition.TRANSITION_ACTIVATE, spin)
    assert lc.state(spin) == "unconfigured"
    # A device that never answers: configure fails back to unconfigured with the reason.
    assert not lc.change("configure", spin)
    assert lc.state(spin) == "unconfigured" and bridge.transport is None and fake.closes == 1
    assert "did not answer within 0.3 s" in bridge.lifecycle.reason
    assert spin(lambda: any("did not answer within 0.3 s" in m for m in c.lifecycle_messages()), wall_timeout_s=30)
    # The device answers: inactive publishes the sensors and sends zero; arming is refused.
    _frames(fake, 1)
    assert graph.wait_for_discovery(bridge._lvdt)
    assert lc.change("configure", spin) and lc.state(spin) == "inactive"
    assert spin(lambda: len(c.lvdt) >= 1, wall_timeout_s=30)
    _frames(fake, 4)
    assert spin(lambda: len(c.lvdt) >= 3, wall_timeout_s=30)
    stamp = stamp_to_ns(c.lvdt[-1].header.stamp)
    assert graph.wait_for_discovery(c.command)
    frame = _command(graph, c, fake, stamp)
    assert (frame.coil_v, frame.base_v, frame.flags) == (0.0, 0.0, 0)
    refused = _arm(graph, c)
    assert not refused.success and "inactive" in refused.message
    # Active: arming allowed, commands go out.
    assert lc.change("activate", spin) and lc.state(spin) == "active"
    armed = _arm(graph, c)
    assert armed.success, armed.message
    frame = _command(graph, c, fake, stamp)
    assert (frame.coil_v, frame.flags & COMMAND_ARM) == (3.0, COMMAND_ARM)
    # Deactivate: a zero, disarmed frame at once; arming refused again.
    assert lc.change("deactivate", spin) and lc.state(spin) == "inactive"
    zero = fake.sent[-1]  # sent by the deactivate itself (the command timer's frames come before it)
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert bridge.core.state == SafetyState.DISARMED and "deactivated" in bridge.core.reason
    assert not _arm(graph, c).success
    # Cleanup: the transport closed; configure again works.
    closes = fake.closes
    assert lc.change("cleanup", spin) and lc.state(spin) == "unconfigured"
    assert fake.closes == closes + 1 and bridge.transport is None
    _frames(fake, 7)
    assert lc.change("configure", spin) and lc.change("activate", spin)
    assert _arm(graph, c).success
    # A transport failure: zero commands, error processing, unconfigured, the reason on /diagnostics.
    fake.fail(OSError(5, "the cable is out"))
    assert spin(lambda: bridge.lifecycle.state == "unconfigured", wall_timeout_s=30)
    assert lc.state(spin) == "unconfigured"
    zero = fake.sent[-1]  # the last frame: sent on the failure, before the transport closed
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    assert spin(lambda: any("the cable is out" in m for m in c.lifecycle_messages()), wall_timeout_s=30)
    assert spin(c.went_through_error_processing, wall_timeout_s=30)
    assert bridge.transport is None
    # Shutdown from unconfigured: finalized.
    assert lc.change("shutdown", spin) and lc.state(spin) == "finalized"
    report = bridge.report()
    transitions = [(t["transition"], t["goal"]) for t in report["lifecycle"]["transitions"]]
    assert transitions == [
        ("configure", "unconfigured"), ("configure", "inactive"), ("activate", "active"),
        ("deactivate", "inactive"), ("cleanup", "unconfigured"), ("configure", "inactive"), ("activate", "active"),
        ("deactivate", "errorprocessing"), ("error_processing", "unconfigured"), ("shutdown", "finalized")]
    assert [(a.transition, a.success) for a in lc.log][:3] == [("activate", False), ("3", False), ("configure", False)]


@pytest.mark.graph
def test_autostart_configures_and_activates_without_waiting_for_the_device(graph):
    fake = QueueTransport()
    bridge = graph.add(BridgeNode(transport=fake, **graph.node_kwargs))
    c = graph.add(Client(**graph.node_kwargs))
    assert c.lifecycle.state(graph.spin_until) == "active"
    assert "not waiting for the device" in bridge.lifecycle.history[0].reason
    refused = _arm(graph, c)  # active, but no device yet: the bridge's own rule refuses
    assert not refused.success and "no live sensor frames" in refused.message


@pytest.mark.graph
def test_a_lost_device_is_no_lifecycle_error_the_node_stays_active_and_disarmed(graph):
    fake = QueueTransport()
    bridge = graph.add(BridgeNode(transport=fake, **graph.node_kwargs, parameter_overrides=[
        Parameter("sensor_timeout_s", value=0.5), Parameter("command_timeout_s", value=0.5)]))
    c = graph.add(Client(**graph.node_kwargs))
    _frames(fake, 1)
    assert graph.spin_until(lambda: bridge.core.device_answered, wall_timeout_s=30)
    assert _arm(graph, c).success
    # No frame for sensor_timeout_s: device_lost (disarmed, zero commands), still active.
    assert graph.spin_until(lambda: bridge.core.state == SafetyState.DEVICE_LOST, wall_timeout_s=30)
    assert c.lifecycle.state(graph.spin_until) == "active" and bridge.lifecycle.transport_failure == ""
    zero = fake.sent[-1]
    assert (zero.coil_v, zero.base_v, zero.flags) == (0.0, 0.0, 0)
    # The device comes back: disarmed until armed again, by request.
    _frames(fake, 4)
    assert graph.spin_until(lambda: bridge.core.state == SafetyState.DISARMED, wall_timeout_s=30)
    assert "device back" in bridge.core.reason and c.lifecycle.state(graph.spin_until) == "active"


@pytest.mark.graph
def test_destroying_a_managed_node_takes_it_out_of_the_graph_at_once(graph):
    """rclpy's LifecycleNode left its state machine, which holds the rcl node, to the garbage
    collector: the destroyed node stayed in the graph until interpreter exit (ManagedRigNode.destroy_node)."""
    bridge = graph.add(BridgeNode(transport=QueueTransport(), **graph.node_kwargs))
    c = graph.add(Client(**graph.node_kwargs))
    assert c.lifecycle.state(graph.spin_until) == "active"
    assert "bridge" in c.get_node_names() and c.count_services("/bridge/change_state") == 1
    graph.remove(bridge)  # the test still holds the Python object: nothing is left to the collector
    assert graph.spin_until(lambda: "bridge" not in c.get_node_names() and c.count_services("/bridge/change_state") == 0,
                            wall_timeout_s=30)  # the graph cache follows by discovery: seconds at load 15
