"""The estimator node in a GraphHarness, fed step by step from a known trajectory."""

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos, topics
from mmam_estimator.estimator_node import ESTIMATOR_PARAMS, EstimatorNode, config_from_values
from mmam_estimator.kalman import MultirateKalman
from mmam_estimator.synthetic import simulate
from mmam_msgs.msg import EndPointEstimate, TipAcceleration, VisionPosition

T_NS = 2_000_000


class _Feeder(Node):
    def __init__(self, **kwargs):
        super().__init__("feeder", **kwargs)
        self.accel_pub = self.create_publisher(TipAcceleration, topics.SENSOR_ACCEL, qos.SENSOR_QOS)
        self.vision_pub = self.create_publisher(VisionPosition, topics.SENSOR_VISION, qos.SENSOR_QOS)
        self.estimates: list[EndPointEstimate] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(EndPointEstimate, topics.ESTIMATE, self.estimates.append, qos.SENSOR_QOS)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, qos.STATUS_QOS)

    def accel(self, t_ns, value):
        msg = TipAcceleration(acceleration=value)
        set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = "tip_accelerometer"
        self.accel_pub.publish(msg)

    def vision(self, t_ns, position, valid=True):
        msg = VisionPosition(position=position, valid=valid)
        set_stamp(msg.header.stamp, t_ns)
        msg.header.frame_id = "camera"
        self.vision_pub.publish(msg)


def test_parameters_validate_with_the_same_specs():
    values = validate_values(ESTIMATOR_PARAMS, {"accel_noise_std": 0.1, "vision_every": 10})
    config = config_from_values(values)
    assert config.accel_noise_var == pytest.approx(0.01) and config.vision_every == 10
    assert config.history_length >= config.max_latency_s / config.period_s + 2
    with pytest.raises(ParameterError, match="accel_noise_std: value -1.0 is below the minimum"):
        validate_values(ESTIMATOR_PARAMS, {"accel_noise_std": -1.0})
    with pytest.raises(ParameterError, match="vision_every: expected an integer"):
        validate_values(ESTIMATOR_PARAMS, {"vision_every": 1.5})
    with pytest.raises(ParameterError, match="gain: unknown parameter"):
        validate_values(ESTIMATOR_PARAMS, {"gain": 1.0})


@pytest.mark.graph
def test_out_of_range_override_is_a_parameter_error(graph):
    with pytest.raises(ParameterError, match="vision_noise_std"):
        EstimatorNode(**graph.node_kwargs, parameter_overrides=[Parameter("vision_noise_std", value=-0.1)])


@pytest.mark.graph
def test_node_publishes_the_core_estimate_at_every_accel_stamp(graph):
    # Arrival order: every input goes to the filter as it comes (late vision is replayed). The
    # synthetic trajectory moves from t = 0, so no start at rest.
    rng = np.random.default_rng(4)
    steps = 600  # 1.2 s of sample time
    run = simulate(rng, steps, accel_std=0.05, vision_std=0.0005)
    overrides = {"input_order": "arrival", "initialise_at_rest": False}
    estimator = graph.add(EstimatorNode(**graph.node_kwargs,
                                        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
    feeder = graph.add(_Feeder(**graph.node_kwargs))
    assert graph.spin_until(lambda: feeder.accel_pub.get_subscription_count() >= 1
                            and feeder.vision_pub.get_subscription_count() >= 1
                            and estimator.estimate_pub.get_subscription_count() >= 1, wall_timeout_s=30)
    reference = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, overrides)))
    expected = []
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    late = {}  # every third vision sample arrives two accel samples late
    nan_step, repeat_step = 100, 200

    def deliver_vision(t_ns, z):
        seen = estimator.kalman.events["vision_samples"]
        feeder.vision(t_ns, z)
        reference.vision_update(t_ns, z)
        assert graph.spin_until(lambda: estimator.kalman.events["vision_samples"] == seen + 1)

    for k in range(steps):
        t_ns = int(run.t_ns[k])
        if k in vision:
            if (k // 15) % 3 == 1:
                late[k + 2] = (t_ns, vision[k])
            else:
                deliver_vision(t_ns, vision[k])
        value = math.nan if k == nan_step else float(run.acceleration[k])
        feeder.accel(t_ns, value)
        expected.append(reference.accel_update(t_ns, value))
        assert graph.spin_until(lambda k=k: len(feeder.estimates) == k + 1)
        if k == repeat_step:
            rejected = estimator.kalman.rejected["accel_repeated_stamp"]
            feeder.accel(t_ns, 0.0)
            assert graph.spin_until(lambda n=rejected + 1: estimator.kalman.rejected["accel_repeated_stamp"] == n)
        if k in late:
            deliver_vision(*late.pop(k))
    assert graph.spin_until(lambda: len(feeder.diagnostics) >= 2)

    assert [stamp_to_ns(m.header.stamp) for m in feeder.estimates] == run.t_ns.tolist()
    for msg, ref in zip(feeder.estimates, expected):
        assert msg.position == ref.position and msg.velocity == ref.velocity
        assert list(msg.covariance) == ref.covariance.reshape(4).tolist()
        assert msg.vision_updated == ref.vision_updated and msg.vision_dropout == ref.vision_dropout
        assert msg.time_since_vision == pytest.approx(ref.time_since_vision_s, abs=1e-12)
        assert msg.header.frame_id == "tip_accelerometer"
    assert estimator.kalman.events["replays"] == len([k for k in vision if (k // 15) % 3 == 1])
    # tracks the truth within its own 3 sigma after the start
    errors = np.array([m.position for m in feeder.estimates]) - run.truth[:, 0]
    sigma = np.sqrt([m.covariance[0] for m in feeder.estimates])
    assert np.mean(np.abs(errors[50:]) < 3 * sigma[50:]) > 0.98

    stamps = [stamp_to_ns(d.header.stamp) for d in feeder.diagnostics]
    assert stamps == [0, 1_000_000_000]
    values = {kv.key: kv.value for kv in feeder.diagnostics[-1].status[0].values}
    assert values["rejected.accel_nonfinite"] == "1"
    assert values["rejected.accel_repeated_stamp"] == "1"
    assert int(values["gate.fused"]) >= 30 and float(values["time_since_vision_s"]) < 0.05
    assert values["vision_dropout"] == "false"


def test_diagnostic_status_warns_during_a_vision_dropout():
    from diagnostic_msgs.msg import DiagnosticStatus

    from mmam_estimator.estimator_node import diagnostic_status

    kalman = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, {"dropout_after_s": 0.05})))
    kalman.vision_update(0, 0.001)
    for k in range(20):
        kalman.accel_update(k * T_NS, 0.0)
    status = diagnostic_status(kalman, "estimator: multirate kalman")
    assert status.level == DiagnosticStatus.OK
    for k in range(20, 40):
        kalman.accel_update(k * T_NS, math.nan)
    status = diagnostic_status(kalman, "estimator: multirate kalman")
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN and values["vision_dropout"] == "true"
    assert values["rejected.accel_nonfinite"] == "20" and values["events.accel_samples"] == "40"
    assert float(values["time_since_vision_s"]) == pytest.approx(0.078)
    assert values["gate.fused"] == "1"


def test_diagnostic_status_counts_every_reason_and_reports_the_gate():
    from mmam_estimator.estimator_node import diagnostic_status
    from mmam_estimator.kalman import REJECT_REASONS

    kalman = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, {})))
    for k in range(151):  # vision (at zero) every 15 samples up to 0.3 s
        if k % 15 == 0:
            assert kalman.vision_update(k * T_NS, 0.0).status == "pending"  # fused at the accel stamp
        kalman.accel_update(k * T_NS, 0.0)
    for k in range(151, 156):
        kalman.accel_update(k * T_NS, 0.0)
    prior = kalman.accel_update(156 * T_NS, 0.0)
    S = prior.covariance[0, 0] + 0.0005**2
    outlier = 10.0 * math.sqrt(S)  # NIS = 100 > 16: gated
    assert kalman.vision_update(156 * T_NS, outlier).status == "gated"
    assert kalman.vision_update(155 * T_NS, math.nan).reason == "vision_nonfinite"
    assert kalman.vision_update(156 * T_NS, 0.0).reason == "vision_duplicate"
    assert kalman.vision_update(156 * T_NS + 200_000_000, 0.0).reason == "vision_too_early"
    assert kalman.vision_update(0, 0.0).reason == "vision_too_late"
    kalman.accel_update(156 * T_NS, 0.0)
    kalman.accel_update(155 * T_NS, 0.0)

    values = {kv.key: kv.value for kv in diagnostic_status(kalman, "estimator: multirate kalman").values}
    rejected = {key.removeprefix("rejected."): int(v) for key, v in values.items() if key.startswith("rejected.")}
    assert set(rejected) == set(REJECT_REASONS)
    expected = dict.fromkeys(REJECT_REASONS, 0)
    expected.update(vision_nonfinite=1, vision_duplicate=1, vision_too_early=1, vision_too_late=1,
                    accel_repeated_stamp=1, accel_backwards_stamp=1)
    assert rejected == expected
    assert values["gate.fused"] == "11" and values["gate.gated"] == "1" and values["gate.forced"] == "0"
    assert float(values["gate.max_nis"]) == pytest.approx(100.0, rel=1e-5)
    assert float(values["gate.last_nis"]) == pytest.approx(100.0, rel=1e-5)
    assert float(values["time_since_vision_s"]) == pytest.approx(156 * 0.002 - 150 * 0.002)
    assert values["events.vision_samples"] == "16" and values["vision_dropout"] == "false"


def _stamp_order_run(graph, steps, run, vision_first: bool):
    """Feed ``run`` to a stamp-order estimator, each vision sample before or after its accel."""
    estimator = graph.add(EstimatorNode(**graph.node_kwargs))
    feeder = graph.add(_Feeder(**graph.node_kwargs))
    assert graph.spin_until(lambda: feeder.accel_pub.get_subscription_count() >= 1
                            and feeder.vision_pub.get_subscription_count() >= 1
                            and estimator.estimate_pub.get_subscription_count() >= 1, wall_timeout_s=30)
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    for k in range(steps):
        t_ns = int(run.t_ns[k])
        if k in vision and vision_first:
            feeder.vision(t_ns, vision[k])
        feeder.accel(t_ns, float(run.acceleration[k]))
        if k in vision and not vision_first:
            # The accel sample is held until the vision sample of its stamp is in.
            assert graph.spin_until(lambda: estimator.order.held == 1)
            assert len(feeder.estimates) == k
            feeder.vision(t_ns, vision[k])
        assert graph.spin_until(lambda k=k: len(feeder.estimates) == k + 1)
    graph.remove(feeder)
    graph.remove(estimator)
    return [(stamp_to_ns(m.header.stamp), m.position, m.velocity, tuple(m.covariance)) for m in feeder.estimates]


@pytest.mark.graph
def test_stamp_order_makes_the_estimates_independent_of_arrival_order(graph):
    steps = 120
    run = simulate(np.random.default_rng(11), steps, accel_std=0.05, vision_std=0.0005)
    before = _stamp_order_run(graph, steps, run, vision_first=True)
    after = _stamp_order_run(graph, steps, run, vision_first=False)
    assert before == after  # bit for bit
    reference = MultirateKalman(config_from_values(validate_values(ESTIMATOR_PARAMS, {})))
    vision = dict(zip(run.vision_steps.tolist(), run.vision.tolist()))
    expected = []
    for k in range(steps):
        if k in vision:
            reference.vision_update(int(run.t_ns[k]), vision[k])
        e = reference.accel_update(int(run.t_ns[k]), float(run.acceleration[k]))
        expected.append((e.t_ns, e.position, e.velocity, tuple(e.covariance.reshape(4))))
    assert before == expected


@pytest.mark.graph
def test_stamp_order_does_not_wait_for_ever_for_a_silent_camera(graph):
    estimator = graph.add(EstimatorNode(**graph.node_kwargs, parameter_overrides=[
        Parameter("vision_wait_timeout_s", value=0.05)]))
    feeder = graph.add(_Feeder(**graph.node_kwargs))
    assert graph.spin_until(lambda: feeder.accel_pub.get_subscription_count() >= 1
                            and estimator.estimate_pub.get_subscription_count() >= 1, wall_timeout_s=30)
    for k in range(40):
        feeder.accel(k * T_NS, 0.0)
    # Released by the wait timeout (not by a vision sample): steps 0-39, exposures at 0 and 30 due.
    assert graph.spin_until(lambda: len(feeder.estimates) == 40, wall_timeout_s=30)
    assert estimator.order.counts["vision_wait_timeouts"] == 1  # then the camera counts as silent
    assert estimator.order.counts["vision_skipped"] == 2


@pytest.mark.graph
@pytest.mark.parametrize(("depth", "taken"), [(200, 12), (2, 2)])
def test_a_burst_beyond_input_depth_is_shed_and_the_newest_samples_are_taken(graph, depth, taken):
    # Twelve samples published while the estimator cannot run (the executor is not spun): a
    # reader of depth 2 keeps the newest two (the wall-clock setting, qos.WALL_CLOCK_INPUT_DEPTH),
    # one of depth 200 keeps all. The stamps are one period apart, so the time rule (5 periods)
    # accepts the jump over the shed ones only with the wall-clock bound.
    overrides = {"input_order": "arrival", "input_depth": depth, "max_ahead_periods": 50}
    estimator = graph.add(EstimatorNode(**graph.node_kwargs,
                                        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
    feeder = graph.add(_Feeder(**graph.node_kwargs))
    assert graph.spin_until(lambda: feeder.accel_pub.get_subscription_count() >= 1
                            and estimator.estimate_pub.get_subscription_count() >= 1, wall_timeout_s=30)
    feeder.accel(T_NS, 0.0)
    assert graph.spin_until(lambda: len(feeder.estimates) == 1)
    for k in range(2, 14):
        feeder.accel(k * T_NS, 0.0)
    assert graph.spin_until(lambda: len(feeder.estimates) == 1 + taken)
    # The last taken is the newest: had the reader kept the oldest, it would be stamped 3 T.
    assert stamp_to_ns(feeder.estimates[-1].header.stamp) == 13 * T_NS
    assert estimator.kalman.events["accel_samples"] == 1 + taken
