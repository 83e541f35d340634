"""Plant + accelerometer + vision + estimator in lockstep sim time: the estimate tracks the truth."""

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_msgs.msg import ActuatorCommand, EndPointEstimate, PlantState
from mmam_testing.graph_harness import GraphHarness

plant_sim = pytest.importorskip("mmam_plant_sim.plant_node")
from mmam_estimator.estimator_node import EstimatorNode  # noqa: E402
from mmam_plant_sim.accelerometer_node import AccelerometerNode  # noqa: E402
from mmam_plant_sim.vision_node import VisionNode  # noqa: E402

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

T_NS = 2_000_000


class _SineCommander(Node):
    """Answers every plant step with a coil/base sine command stamped t_k; records truth and estimates.

    The coil amplitude (0.5 V) keeps the proof mass off its end stops: an end-stop impact
    changes the tip velocity within one step, which a point-sampled accelerometer misses.
    """

    def __init__(self, **kwargs):
        super().__init__("sine_commander", **kwargs)
        self.answered = -1
        self.truth: dict[int, PlantState] = {}
        self.estimates: dict[int, EndPointEstimate] = {}
        self.command_pub = self.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
        self.create_subscription(PlantState, topics.TRUTH, self._on_truth, qos.SENSOR_QOS)
        self.create_subscription(EndPointEstimate, topics.ESTIMATE, self._on_estimate, qos.SENSOR_QOS)

    def _on_estimate(self, msg):
        self.estimates[stamp_to_ns(msg.header.stamp)] = msg

    def _on_truth(self, truth):
        t_ns = stamp_to_ns(truth.header.stamp)
        self.truth[t_ns] = truth
        if t_ns // T_NS <= self.answered:
            return
        self.answered = t_ns // T_NS
        msg = self._command(t_ns * 1e-9)
        set_stamp(msg.header.stamp, t_ns)
        self.command_pub.publish(msg)

    def _command(self, t):
        return ActuatorCommand(coil_voltage=0.5 * math.sin(2 * math.pi * 7.0 * t),
                               base_voltage=1.5 * math.sin(2 * math.pi * 1.0 * t))


def _run_lockstep_graph(graph, commander, stop_s, accel=(), vision=(), estimator=()):
    """Plant + accelerometer + vision + estimator + ``commander`` in lockstep until ``stop_s``.

    ``accel``, ``vision``, ``estimator``: parameter overrides of those nodes. Returns the
    (accelerometer, vision, estimator, plant) nodes after the run.
    """
    graph.add(commander)
    accel_node = graph.add(AccelerometerNode(**graph.node_kwargs, parameter_overrides=list(accel)))
    vision_node = graph.add(VisionNode(**graph.node_kwargs, parameter_overrides=list(vision)))
    estimator_node = graph.add(EstimatorNode(**graph.node_kwargs, parameter_overrides=list(estimator)))
    plant = plant_sim.PlantNode(**graph.node_kwargs, parameter_overrides=[
        Parameter("stop_after_s", value=stop_s), Parameter("lockstep_timeout_s", value=5.0)])
    pairs = [(plant._truth_pub, 3), (commander.command_pub, 1), (accel_node._pub, 1), (vision_node._pub, 1),
             (estimator_node.estimate_pub, 1)]
    assert graph.spin_until(lambda: all(pub.get_subscription_count() >= n for pub, n in pairs), wall_timeout_s=30)
    graph.add(plant)
    stop_ns = round(stop_s * 1e9)
    assert graph.spin_until(lambda: plant.stepper.stopped and stop_ns in commander.estimates, wall_timeout_s=90)
    return accel_node, vision_node, estimator_node, plant


@pytest.mark.parametrize(("latency_s", "dropout_probability"), [(0.0, 0.0), (0.011, 0.3)])
def test_estimate_tracks_the_simulated_plant_within_three_sigma(graph, latency_s, dropout_probability):
    stop_s = 1.0
    commander = _SineCommander(**graph.node_kwargs)
    _, _, estimator, _ = _run_lockstep_graph(
        graph, commander, stop_s,
        vision=[Parameter("latency_s", value=latency_s),
                Parameter("dropout_probability", value=dropout_probability)],
        estimator=[Parameter("accel_noise_std", value=0.05), Parameter("vision_noise_std", value=0.0005),
                   Parameter("vision_latency_s", value=latency_s),
                   # the sine commands move the tip from t = 0: no start at rest
                   Parameter("initialise_at_rest", value=False)],
    )
    stop_ns = round(stop_s * 1e9)

    stamps = sorted(commander.estimates)
    assert stamps == list(range(0, stop_ns + 1, T_NS))
    truth = np.array([commander.truth[t].tip_position for t in stamps])
    truth_velocity = np.array([commander.truth[t].tip_velocity for t in stamps])
    est = commander.estimates
    position = np.array([est[t].position for t in stamps])
    velocity = np.array([est[t].velocity for t in stamps])
    sigma = np.sqrt([est[t].covariance[0] for t in stamps])
    # Measured (docs/estimator.md): 96.7 % inside 3 sigma, RMS errors 0.41 mm and 5.3 mm/s
    # (the held-sample discretization of Eq. 22 costs a little against the continuous plant).
    settled = slice(50, None)  # after 0.1 s
    inside = np.abs(position - truth)[settled] < 3 * sigma[settled]
    gate = estimator.kalman.gate_statistics()
    invalid = estimator.kalman.events["vision_invalid"]
    print(f"latency {latency_s} s, dropout {dropout_probability}: {100 * inside.mean():.1f} % inside 3 sigma, "
          f"rms {1e3 * np.sqrt(np.mean((position - truth)[settled] ** 2)):.2f} mm, "
          f"{1e3 * np.sqrt(np.mean((velocity - truth_velocity)[settled] ** 2)):.2f} mm/s, "
          f"sigma {1e3 * np.median(sigma[settled]):.3f} mm (median), fused {gate.fused + gate.forced}, "
          f"gated {gate.gated}, invalid {invalid}, mean NIS {gate.mean_nis_fused:.2f}, "
          f"replayed steps {estimator.kalman.events['replayed_steps']}")
    # The discretization of Eq. 22 against the continuous plant: the velocity increment per
    # step against T a_k (held sample, the paper's model) and T (a_k + a_{k+1}) / 2 (noise-free).
    acceleration = np.array([commander.truth[t].tip_acceleration for t in stamps])
    increment = np.diff(truth_velocity) / (T_NS * 1e-9)
    print(f"  (v_(k+1) - v_k)/T - a_k: rms {np.sqrt(np.mean((increment - acceleration[:-1]) ** 2)):.2f} m/s^2; "
          f"- (a_k + a_(k+1))/2: {np.sqrt(np.mean((increment - 0.5 * (acceleration[:-1] + acceleration[1:])) ** 2)):.2f}")
    assert inside.mean() > 0.9
    assert np.sqrt(np.mean((position - truth)[settled] ** 2)) < 1e-3
    assert np.sqrt(np.mean((velocity - truth_velocity)[settled] ** 2)) < 0.02
    # 34 exposures in 1 s (67 exposures with latency 11 ms: the last one published after 1 s),
    # each taken by the stamp-order rule at its step t_e + L, none lost or timed out
    exposures = 33 if latency_s else 34
    assert gate.fused + gate.forced + gate.gated + invalid == exposures
    assert estimator.order.counts["vision_wait_timeouts"] == estimator.order.counts["vision_late"] == 0
    assert gate.fused + gate.forced >= (30 if dropout_probability == 0 else 15)
    if latency_s:
        assert estimator.kalman.events["replays"] == gate.fused + gate.forced + gate.gated
        assert 0 < invalid < 20
    assert estimator.kalman.rejected["numerical"] == 0


class _HardCommander(_SineCommander):
    """A 2 V, 7 Hz coil command: the proof mass hits its end stops every cycle."""

    coil_amplitude_v = 2.0

    def _command(self, t):
        return ActuatorCommand(coil_voltage=self.coil_amplitude_v * math.sin(2 * math.pi * 7.0 * t))


def _end_stop_run(graph, sampling):
    commander = _HardCommander(**graph.node_kwargs)
    _run_lockstep_graph(graph, commander, 1.0, accel=[Parameter("sampling", value=sampling)])
    stamps = sorted(commander.estimates)[50:]
    at_stop = sum(commander.truth[t].stroke_at_stop for t in stamps)
    error = np.array([commander.estimates[t].position - commander.truth[t].tip_position for t in stamps])
    sigma = np.sqrt([commander.estimates[t].covariance[0] for t in stamps])
    return at_stop, float(np.mean(np.abs(error) < 3 * sigma)), float(np.sqrt(np.mean(error**2)))


def test_period_mean_accelerometer_keeps_the_estimate_consistent_through_end_stop_impacts():
    # Point samples miss the tip's velocity jumps at each impact; the period mean keeps them.
    with GraphHarness() as graph:
        at_stop, inside_point, rms_point = _end_stop_run(graph, "instantaneous")
    assert at_stop > 0  # the proof mass does hit its stops
    with GraphHarness() as graph:
        _, inside_mean, rms_mean = _end_stop_run(graph, "period_mean")
    print(f"inside 3 sigma: point {inside_point:.3f}, mean {inside_mean:.3f}; "
          f"rms {rms_point * 1e3:.3f} mm vs {rms_mean * 1e3:.3f} mm")
    # Measured (docs/estimator.md): 47 % vs 95 % inside 3 sigma, rms 1.17 mm vs 0.50 mm.
    assert inside_point < 0.8 and inside_mean > 0.9
    assert rms_mean < 0.7 * rms_point
