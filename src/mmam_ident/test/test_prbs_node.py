"""The prbs node answers each lockstep plant step with the PRBS command for that stamp."""

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos, topics
from mmam_ident.prbs import PrbsSignal
from mmam_ident.prbs_node import PRBS_PARAMS, PrbsNode, check_choices
from mmam_msgs.msg import ActuatorCommand, BaseEncoder, LvdtStroke
from mmam_testing.graph_harness import GraphHarness

PERIOD_NS = 2_000_000


class FakeLockstepPlant(Node):
    """Publishes the sensor message of step k, waits for the command stamped t_k, steps."""

    def __init__(self, msg_type, topic, start_ns=5_000_000_000, **kwargs):
        super().__init__("fake_plant", **kwargs)
        self.msg_type = msg_type
        self.t_ns = start_ns
        self.commands = []
        self._pub = self.create_publisher(msg_type, topic, qos.SENSOR_QOS)
        self.create_subscription(ActuatorCommand, topics.COMMAND, self._on_command, qos.COMMAND_QOS)

    def publish_step(self):
        msg = self.msg_type()
        set_stamp(msg.header.stamp, self.t_ns)
        self._pub.publish(msg)

    def _on_command(self, msg):
        t = stamp_to_ns(msg.header.stamp)
        if t != self.t_ns:
            return  # an answer to a re-published step
        self.commands.append((t, msg.coil_voltage, msg.base_voltage))
        self.t_ns += PERIOD_NS
        self.publish_step()


def _overrides(**values):
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.mark.graph
@pytest.mark.parametrize(("channel", "trigger", "msg_type", "topic"), [
    ("coil", "lvdt", LvdtStroke, topics.SENSOR_LVDT),
    ("base", "encoder", BaseEncoder, topics.SENSOR_ENCODER),
])
def test_lockstep_commands_follow_the_prbs(channel, trigger, msg_type, topic):
    with GraphHarness() as graph:
        prbs = graph.add(PrbsNode(**graph.node_kwargs, parameter_overrides=_overrides(
            channel=channel, trigger=trigger, amplitude=2.5, bit_steps=3, duration_s=0.1, zeros_after_s=0.02)))
        plant = graph.add(FakeLockstepPlant(msg_type, topic, **graph.node_kwargs))
        assert graph.wait_for_discovery(plant._pub)
        assert graph.wait_for_discovery(prbs._pub)
        plant.publish_step()
        assert graph.spin_until(lambda: prbs.finished, wall_timeout_s=60)
        expected = PrbsSignal(2.5, 50, bit_steps=3).samples()
        commands = plant.commands
        assert len(commands) >= 60
        assert [t for t, _, _ in commands[:60]] == [5_000_000_000 + k * PERIOD_NS for k in range(60)]
        active = [c if channel == "coil" else b for _, c, b in commands]
        idle = [b if channel == "coil" else c for _, c, b in commands]
        assert active[:50] == list(expected)
        assert active[50:] == [0.0] * (len(active) - 50)
        assert idle == [0.0] * len(idle)


@pytest.mark.graph
def test_republished_step_gets_the_same_answer():
    with GraphHarness() as graph:
        prbs = graph.add(PrbsNode(**graph.node_kwargs, parameter_overrides=_overrides(duration_s=0.05)))
        received = []
        listener = graph.add(Node("listener", **graph.node_kwargs))
        listener.create_subscription(ActuatorCommand, topics.COMMAND, received.append, qos.COMMAND_QOS)
        pub = listener.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
        assert graph.wait_for_discovery(pub)
        assert graph.wait_for_discovery(prbs._pub)
        for t in (0, PERIOD_NS, PERIOD_NS, 2 * PERIOD_NS):
            msg = LvdtStroke()
            set_stamp(msg.header.stamp, t)
            pub.publish(msg)
        assert graph.spin_until(lambda: len(received) == 4, wall_timeout_s=30)
        values = [m.coil_voltage for m in received]
        assert values[1] == values[2]
        assert values == [prbs.signal.value(k) for k in (0, 1, 1, 2)]


def test_parameter_specs_validate():
    values = validate_values(PRBS_PARAMS, {})
    assert values["amplitude"] == 1.0 and values["bit_steps"] == 1 and values["duration_s"] == 8.0
    with pytest.raises(ParameterError, match="amplitude"):
        validate_values(PRBS_PARAMS, {"amplitude": 20.0})
    with pytest.raises(ParameterError, match="bit_steps"):
        validate_values(PRBS_PARAMS, {"bit_steps": 1.5})
    with pytest.raises(ParameterError, match="channel"):
        check_choices(validate_values(PRBS_PARAMS, {"channel": "motor"}))
    with pytest.raises(ParameterError, match="trigger"):
        check_choices(validate_values(PRBS_PARAMS, {"trigger": "accel"}))
    with pytest.raises(ParameterError, match="order"):
        check_choices(validate_values(PRBS_PARAMS, {"order": 1}))


@pytest.mark.graph
def test_bad_parameter_refuses_to_build_the_node():
    with GraphHarness() as graph:
        with pytest.raises(ParameterError, match="channel"):
            PrbsNode(**graph.node_kwargs, parameter_overrides=_overrides(channel="motor"))
        with pytest.raises(ParameterError, match="lfsr_state: must be an integer in 1..7"):
            PrbsNode(**graph.node_kwargs, parameter_overrides=_overrides(order=3, lfsr_state=9))


@pytest.mark.graph
def test_wait_for_recorder_holds_the_start_until_a_recorder_subscribes():
    with GraphHarness() as graph:
        prbs = graph.add(PrbsNode(**graph.node_kwargs, parameter_overrides=_overrides(
            duration_s=0.05, wait_for_recorder=True, recorder_settle_s=0.0)))
        plant = graph.add(FakeLockstepPlant(LvdtStroke, topics.SENSOR_LVDT, **graph.node_kwargs))
        assert graph.wait_for_discovery(plant._pub)
        assert graph.wait_for_discovery(prbs._pub)
        assert not prbs.recorder_ready()
        plant.publish_step()
        for _ in range(20):
            graph.spin_once(0.01)
        assert prbs.published == 0 and prbs.t0_ns is None  # step 0 unanswered: the plant stays at rest
        recorder = graph.add(Node("recorder", **graph.node_kwargs))
        recorder.create_subscription(LvdtStroke, topics.SENSOR_LVDT, lambda m: None, qos.SENSOR_QOS)
        recorder.create_subscription(ActuatorCommand, topics.COMMAND, lambda m: None, qos.SENSOR_QOS)
        assert graph.spin_until(prbs.recorder_ready, wall_timeout_s=30)
        plant.publish_step()  # what the lockstep plant does after its timeout
        assert graph.spin_until(lambda: prbs.finished, wall_timeout_s=60)
        assert prbs.t0_ns == 5_000_000_000 and plant.commands[0][0] == 5_000_000_000
