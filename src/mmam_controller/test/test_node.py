"""The controller node on its own in a GraphHarness: parameters, run-time changes, watchdogs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.plausibility import FRAMES
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_controller.controller_node import CONTROLLER_PARAMS, ControllerNode
from mmam_msgs.msg import ControllerStatus


@pytest.mark.parametrize(
    "values, match",
    [
        ({"q1": -1.0}, r"q1: value -1.0 is below the minimum 0.0"),
        ({"r1": 0.0}, r"r1: value 0.0 is below the minimum"),
        ({"input_timeout_s": float("nan")}, r"input_timeout_s: value nan is not finite"),
        ({"q9": 1.0}, r"q9: unknown parameter"),
    ],
)
def test_param_specs_reject_bad_values(values, match):
    with pytest.raises(ParameterError, match=match):
        validate_values(CONTROLLER_PARAMS, values)


@pytest.mark.graph
@pytest.mark.parametrize(
    "params, match",
    [
        ([Parameter("mode", value="both")], r"mode: 'both' is not one of base, base_integral, mmam"),
        ([Parameter("sync_mode", value="fast")], r"sync_mode: 'fast' is not one of lockstep, wall_clock"),
        ([Parameter("weight_units", value="mm")], r"weight_units: 'mm' is not one of paper, si"),
        ([Parameter("mode", value="base"), Parameter("q1", value=0.0), Parameter("q3", value=0.0)],
         r"not detectable"),
    ],
)
def test_node_rejects_bad_parameters(graph, params, match):
    with pytest.raises(ParameterError, match=match):
        ControllerNode(**graph.node_kwargs, parameter_overrides=params)


@pytest.mark.graph
def test_runtime_change_redesigns_or_is_refused(graph):
    node = graph.add(ControllerNode(**graph.node_kwargs))
    old_gain = node.core.gain.lqr.K.copy()
    result = node.set_parameters([Parameter("r1", value=3.0)])[0]
    assert result.successful
    assert node.redesigns == 1 and not np.allclose(node.core.gain.lqr.K, old_gain)
    good_gain = node.core.gain.lqr.K.copy()
    # q1 = q2 = q3 = q4 = 0: the cost sees nothing, the design fails -> refused, gain kept.
    result = node.set_parameters_atomically(
        [Parameter(name, value=0.0) for name in ("q1", "q2", "q3", "q4")]
    )
    assert not result.successful and "not detectable" in result.reason
    np.testing.assert_array_equal(node.core.gain.lqr.K, good_gain)
    assert node.get_parameter("q1").value == 1.0
    result = node.set_parameters([Parameter("sync_mode", value="wall_clock")])[0]
    assert not result.successful and "cannot be changed at run time" in result.reason
    result = node.set_parameters([Parameter("mode", value="base")])[0]
    assert result.successful and node.core.mode == "base" and node.core.plant.n_states == 6


@pytest.mark.graph
def test_wall_clock_mode_waits_runs_then_trips_on_silence(graph):
    from mmam_common.ros import qos, topics
    from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EndPointEstimate, LvdtStroke

    params = [Parameter("sync_mode", value="wall_clock"), Parameter("input_timeout_s", value=0.1)]
    graph.add(ControllerNode(**graph.node_kwargs, parameter_overrides=params))
    feeder = graph.add(Node("feeder", **graph.node_kwargs))
    pubs = {
        "estimate": feeder.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS),
        "lvdt": feeder.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS),
        "encoder": feeder.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS),
    }
    statuses, commands = [], []
    feeder.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, statuses.append, qos.STATUS_QOS)
    feeder.create_subscription(ActuatorCommand, topics.COMMAND, commands.append, qos.COMMAND_QOS)
    assert graph.spin_until(lambda: any(s.state == ControllerStatus.STATE_WAITING for s in statuses))
    assert all(c.coil_voltage == 0.0 and c.base_voltage == 0.0 for c in commands)

    fed = {"k": 0}

    def feed():
        fed["k"] += 1  # a new stamp each time: the time rule takes a repeated stamp for a re-send
        stamp = {"sec": 0, "nanosec": 2_000_000 * fed["k"]}
        for kind, msg in (("estimate", EndPointEstimate(position=0.005, velocity=0.0)),
                          ("lvdt", LvdtStroke(stroke=0.0)), ("encoder", BaseEncoder(position=0.0))):
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp["sec"], stamp["nanosec"]
            msg.header.frame_id = FRAMES[kind]
            pubs[kind].publish(msg)

    feed_timer = feeder.create_timer(0.005, feed)
    assert graph.spin_until(lambda: any(c.base_voltage != 0.0 for c in commands))  # 5 mm off: it acts
    # The status is another topic: its sample may be taken after the command's.
    assert graph.spin_until(lambda: any(s.state == ControllerStatus.STATE_OK for s in statuses))
    feed_timer.cancel()
    # Inputs stop: after the timeout the commands go to zero and the status says why.
    n_before = len(statuses)
    assert graph.spin_until(lambda: any(s.state == ControllerStatus.STATE_WATCHDOG for s in statuses[n_before:]))
    tripped = [s for s in statuses[n_before:] if s.state == ControllerStatus.STATE_WATCHDOG]
    # All three fell silent at once; the first trip names whichever crossed the timeout first.
    assert tripped[0].reason.startswith("no ") and "for more than 0.1 s" in tripped[0].reason
    assert graph.spin_until(lambda: any("no estimate, lvdt, encoder" in s.reason for s in statuses[n_before:]))
    assert tripped[-1].coil_voltage == 0.0 and tripped[-1].base_voltage == 0.0


@pytest.mark.graph
def test_non_finite_inputs_are_reported_and_commands_stay_finite(graph):
    import math

    from rclpy.node import Node

    from mmam_common.ros import qos, topics
    from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EndPointEstimate, LvdtStroke

    node = graph.add(ControllerNode(**graph.node_kwargs))  # lockstep
    feeder = graph.add(Node("feeder", **graph.node_kwargs))
    pub_e = feeder.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS)
    pub_l = feeder.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
    pub_n = feeder.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS)
    statuses, commands = [], []
    feeder.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, statuses.append, qos.STATUS_QOS)
    feeder.create_subscription(ActuatorCommand, topics.COMMAND, commands.append, qos.COMMAND_QOS)
    for pub in (pub_e, pub_l, pub_n):
        assert graph.wait_for_discovery(pub)
    for k, y in enumerate([0.004, float("nan"), float("inf"), 0.004]):
        stamp = {"sec": 0, "nanosec": 2_000_000 * (k + 1)}
        e = EndPointEstimate(position=y, velocity=0.0)
        e.header.stamp.sec, e.header.stamp.nanosec = stamp["sec"], stamp["nanosec"]
        e.header.frame_id = FRAMES["estimate"]
        lv = LvdtStroke(stroke=0.0)
        lv.header.stamp = e.header.stamp
        lv.header.frame_id = FRAMES["lvdt"]
        en = BaseEncoder(position=0.0)
        en.header.stamp = e.header.stamp
        en.header.frame_id = FRAMES["encoder"]
        pub_l.publish(lv)
        pub_n.publish(en)
        pub_e.publish(e)
        assert graph.spin_until(lambda n=k + 1: len(statuses) >= n and len(commands) >= n)
    assert [s.state for s in statuses] == [ControllerStatus.STATE_OK, ControllerStatus.STATE_INVALID_INPUT,
                                           ControllerStatus.STATE_INVALID_INPUT, ControllerStatus.STATE_OK]
    assert "non-finite input ignored: y" in statuses[1].reason
    assert all(math.isfinite(c.coil_voltage) and math.isfinite(c.base_voltage) for c in commands)
    assert statuses[-1].rejected_inputs == 2
    assert node.steps == 4


@pytest.mark.graph
def test_lockstep_watchdog_zeroes_within_timeout_plus_two_periods(graph):
    # Steady time is injected (the node's clock read is replaced), the poll timer's callback is
    # called at the timer's own period: the first zero answer must come no later than
    # input_timeout_s + 2 periods after the step's first input.
    from mmam_msgs.msg import BaseEncoder, LvdtStroke

    timeout_s, period_s = 0.1, 0.002
    params = [Parameter("input_timeout_s", value=timeout_s), Parameter("period_s", value=period_s)]
    node = graph.add(ControllerNode(**graph.node_kwargs, parameter_overrides=params))
    poll_ns = node._timer.timer_period_ns
    assert 0 < poll_ns <= period_s * 1e9
    now = {"ns": 5_000_000_000}
    node._steady_ns = lambda: now["ns"]
    start_ns = now["ns"]
    lvdt, encoder = LvdtStroke(stroke=0.0), BaseEncoder(position=0.0)
    lvdt.header.stamp.nanosec = encoder.header.stamp.nanosec = 2_000_000
    node._on_lvdt(lvdt)
    node._on_encoder(encoder)  # the estimate for this step never comes
    while node.watchdog_steps == 0:
        now["ns"] += poll_ns
        node._on_watchdog_poll()
        assert now["ns"] - start_ns <= (timeout_s + 2 * period_s) * 1e9, "no zero answer in time"
    assert now["ns"] - start_ns > timeout_s * 1e9  # and not before the timeout
    assert node.lockstep.missing == ("estimate",)


@pytest.mark.graph
@pytest.mark.parametrize("subscribed", [True, False])
def test_status_every_step_while_subscribed_else_decimated(graph, subscribed):
    from mmam_common.ros import qos, topics
    from mmam_controller.controller_node import STATUS_IDLE_EVERY
    from mmam_msgs.msg import ActuatorCommand, BaseEncoder, EndPointEstimate, LvdtStroke

    node = graph.add(ControllerNode(**graph.node_kwargs))  # lockstep
    feeder = graph.add(Node("feeder", **graph.node_kwargs))
    pubs = [feeder.create_publisher(t, name, qos.SENSOR_QOS) for t, name in (
        (EndPointEstimate, topics.ESTIMATE), (LvdtStroke, topics.SENSOR_LVDT), (BaseEncoder, topics.SENSOR_ENCODER))]
    commands: list = []
    feeder.create_subscription(ActuatorCommand, topics.COMMAND, commands.append, qos.COMMAND_QOS)
    if subscribed:
        feeder.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, lambda _m: None, qos.STATUS_QOS)
        assert graph.spin_until(lambda: node._status_pub.get_subscription_count() > 0)
    for pub in pubs:
        assert graph.wait_for_discovery(pub)
    steps = 2 * STATUS_IDLE_EVERY + 3
    for k in range(steps):
        msgs = [EndPointEstimate(position=0.0, velocity=0.0), LvdtStroke(stroke=0.0), BaseEncoder(position=0.0)]
        for pub, msg, kind in zip(pubs, msgs, ("estimate", "lvdt", "encoder")):
            msg.header.stamp.nanosec = 2_000_000 * (k + 1)
            msg.header.frame_id = FRAMES[kind]
            pub.publish(msg)
        assert graph.spin_until(lambda n=k + 1: len(commands) >= n)
    assert node.steps == steps
    # Unsubscribed: the first step (a change of state, from none), then steps 50 and 100.
    assert node.status_published == (steps if subscribed else 3)


def _feed_step(node, k, stroke=0.0, position=0.002, frame=None):
    """Feed step k's three inputs straight into the node's callbacks (no executor)."""
    from mmam_msgs.msg import BaseEncoder, EndPointEstimate, LvdtStroke

    msgs = {"estimate": EndPointEstimate(position=position, velocity=0.0, covariance=[1e-12, 0.0, 0.0, 1e-12]),
            "lvdt": LvdtStroke(stroke=stroke), "encoder": BaseEncoder(position=0.0)}
    for kind, msg in msgs.items():
        msg.header.stamp.nanosec = 2_000_000 * k
        msg.header.frame_id = frame or FRAMES[kind]
    node._on_lvdt(msgs["lvdt"])
    node._on_encoder(msgs["encoder"])
    node._on_estimate(msgs["estimate"])


def _commands_with(graph, bad_stroke, steps=60, bad_steps=range(10, 15)):
    node = graph.add(ControllerNode(**graph.node_kwargs))
    commands = []
    node._command_pub.publish = lambda m: commands.append((m.coil_voltage, m.base_voltage))
    statuses = []
    node._status_pub.publish = statuses.append
    for k in range(1, steps + 1):
        _feed_step(node, k, stroke=bad_stroke if k in bad_steps else 0.0)
    graph.remove(node)
    return commands, statuses, node


@pytest.mark.graph
@pytest.mark.parametrize("bad", [1e300, 1.0, -0.01])
def test_implausible_lvdt_never_drives_a_command(graph, bad):
    """The issue's case: five LVDT samples of 1e300 (or +1 m) left both amplifiers at +-10 V with STATE_OK.

    Now they are ignored exactly as a missing (NaN) sample: the same commands, bit for bit.
    """
    commands, statuses, node = _commands_with(graph, bad)
    reference, _, _ = _commands_with(graph, math.nan)
    assert commands == reference
    assert node.implausible["lvdt"] == 5
    assert node.rejected_inputs_total == 5  # each counted once (the core ignored its NaN)
    states = [s.state for s in statuses]
    assert ControllerStatus.STATE_INVALID_INPUT in states and "beyond the plausible" in statuses[
        states.index(ControllerStatus.STATE_INVALID_INPUT)].reason
    assert max(abs(c) for pair in commands for c in pair) < 10.0


@pytest.mark.graph
def test_plausible_lvdt_is_used(graph):
    commands, statuses, node = _commands_with(graph, 0.004)  # within the 4.57 mm end stops
    reference, _, _ = _commands_with(graph, math.nan)
    assert node.implausible["lvdt"] == 0 and commands != reference


@pytest.mark.graph
def test_a_re_sent_step_is_answered_with_the_same_command_again(graph):
    from mmam_controller.controller_node import RESEND_MIN_INTERVAL_NS

    node = graph.add(ControllerNode(**graph.node_kwargs))
    now = {"ns": 10**9}
    node._steady_ns = lambda: now["ns"]  # steady time injected
    commands = []
    node._command_pub.publish = commands.append
    _feed_step(node, 1)
    now["ns"] += RESEND_MIN_INTERVAL_NS
    _feed_step(node, 1)  # the plant re-sent step 1 (its command was lost)
    assert len(commands) == 2 and commands[1] is commands[0] and node.resent_commands == 1
    assert node.steps == 1  # computed once
    _feed_step(node, 1)  # a burst of repeats: at most one answer per RESEND_MIN_INTERVAL_NS
    assert len(commands) == 2 and node.resends_skipped == 1


@pytest.mark.graph
def test_setpoints_are_applied_from_their_stamp_and_bad_ones_refused_and_counted(graph):
    from mmam_common.rig.units import INCH_M
    from mmam_common.ros import qos, topics
    from mmam_controller.reference import Reference
    from mmam_msgs.msg import BaseEncoder, EndPointEstimate, LvdtStroke, Setpoint

    node = graph.add(ControllerNode(**graph.node_kwargs, parameter_overrides=[
        Parameter("engage_position_std", value=0.0)]))  # lockstep, acting at once
    feeder = graph.add(Node("feeder", **graph.node_kwargs))
    pub_s = feeder.create_publisher(Setpoint, topics.SETPOINT, qos.SETPOINT_QOS)
    pubs = {"estimate": feeder.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS),
            "lvdt": feeder.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS),
            "encoder": feeder.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, qos.SENSOR_QOS)}
    statuses = []
    feeder.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, statuses.append, qos.STATUS_QOS)
    for pub in (pub_s, *pubs.values()):
        assert graph.wait_for_discovery(pub)
    for position, frame, nanosec in ((13 * INCH_M, "world", 0), (0.01, "base_encoder", 0),
                                     (0.01, "world", 4_000_000)):
        msg = Setpoint(position=position, velocity=0.0)
        msg.header.frame_id = frame
        msg.header.stamp.nanosec = nanosec
        pub_s.publish(msg)
    assert graph.spin_until(lambda: node.rejected_setpoints == 2 and node.setpoints.pending == 1)
    applied = []
    for k in (1, 2, 3):
        msgs = {"estimate": EndPointEstimate(position=0.0, velocity=0.0, covariance=[1e-8, 0.0, 0.0, 1e-6]),
                "lvdt": LvdtStroke(stroke=0.0), "encoder": BaseEncoder(position=0.0)}
        for kind, msg in msgs.items():
            msg.header.stamp.nanosec = 2_000_000 * k
            msg.header.frame_id = FRAMES[kind]
            pubs[kind].publish(msg)
        assert graph.spin_until(lambda k=k: node.steps == k)
        applied.append(node.setpoints.current)
    assert applied == [Reference(), Reference(0.01), Reference(0.01)]
    assert graph.spin_until(lambda: len(statuses) >= 3)
    reasons = [s.reason for s in statuses if s.state == ControllerStatus.STATE_INVALID_INPUT]
    assert reasons == ["setpoint refused: position 0.3302 m is outside the slide's travel +/-0.3048 m; "
                       "setpoint refused: frame 'base_encoder' is not 'world' (previous setpoint kept)"]
    assert statuses[-1].rejected_inputs == 2
