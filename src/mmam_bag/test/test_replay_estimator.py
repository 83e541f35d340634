"""Lockstep replay of accelerometer + vision into the real estimator node: same output twice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_bag.player_node import PlayerNode
from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriter
from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_testing.graph_harness import GraphHarness

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

estimator_node = pytest.importorskip("mmam_estimator.estimator_node")

N_STEPS = 300
VISION_EVERY = 15


class EstimateCollector(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("estimate_collector", **kwargs)
        from mmam_msgs.msg import EndPointEstimate

        self.rows: list[tuple] = []
        self.create_subscription(EndPointEstimate, topics.ESTIMATE, self._on_estimate, qos.SENSOR_QOS)

    def _on_estimate(self, m) -> None:
        self.rows.append((stamp_to_ns(m.header.stamp), m.position, m.velocity, tuple(m.covariance), m.vision_updated))


@pytest.fixture(scope="module")
def sensor_bag(tmp_path_factory):
    """A tip oscillating at 2 Hz: accel every 2 ms, vision every 15 samples (one delivered late)."""
    store = get_typestore()
    time_cls, header = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    accel, vision = store.types["mmam_msgs/msg/TipAcceleration"], store.types["mmam_msgs/msg/VisionPosition"]
    rng = np.random.default_rng(11)
    omega, amplitude = 2 * math.pi * 2.0, 0.01
    bag = tmp_path_factory.mktemp("estimator") / "sensors"
    late = None
    with BagWriter(bag) as writer:
        writer.add_topic("/mmam/accel", "mmam_msgs/msg/TipAcceleration")
        writer.add_topic("/mmam/vision", "mmam_msgs/msg/VisionPosition")
        for k in range(N_STEPS):
            t_ns = k * 2_000_000
            record = 1_000_000_000 + t_ns
            a = -(omega**2) * amplitude * math.sin(omega * t_ns / 1e9) + rng.normal(0, 0.05)
            writer.write_message("/mmam/accel", record, accel(header(time_cls(0, t_ns), "tip_accelerometer"), a))
            if k % VISION_EVERY == 0:
                y = amplitude * math.sin(omega * t_ns / 1e9) + rng.normal(0, 5e-4)
                sample = vision(header(time_cls(0, t_ns), "camera"), y, True)
                if k == 7 * VISION_EVERY:
                    late = (sample, k + 3)  # delivered 3 steps after its exposure
                else:
                    writer.write_message("/mmam/vision", record + 1000, sample)
            if late is not None and late[1] == k:
                writer.write_message("/mmam/vision", record + 2000, late[0])
    return bag


def replay(bag, played="mmam/accel,mmam/vision") -> list[tuple]:
    with GraphHarness() as graph:
        estimator = graph.add(estimator_node.EstimatorNode(**graph.node_kwargs))
        collector = graph.add(EstimateCollector(**graph.node_kwargs))
        assert graph.wait_for_discovery(estimator.estimate_pub, 1)
        player = graph.add(
            PlayerNode(
                **graph.node_kwargs,
                parameter_overrides=[
                    Parameter("bag", value=str(bag)),
                    Parameter("mode", value="lockstep"),
                    Parameter("topics", value=played),
                    Parameter("trigger_topics", value="mmam/accel"),
                    Parameter("exit_when_done", value=False),
                ],
            )
        )
        assert graph.spin_until(lambda: player.done and len(collector.rows) >= N_STEPS, wall_timeout_s=120)
        return list(collector.rows)


def test_estimator_replay_is_deterministic(sensor_bag):
    first = replay(sensor_bag)
    second = replay(sensor_bag)
    assert len(first) == N_STEPS
    assert [row[0] for row in first] == [k * 2_000_000 for k in range(N_STEPS)]
    assert second == first
    # The vision samples mattered: without them the estimates differ after the first one.
    accel_only = replay(sensor_bag, played="mmam/accel")
    assert len(accel_only) == N_STEPS and accel_only != first
    # and they help: the true initial velocity (A omega = 0.126 m/s) is unknown to the filter,
    # so the accelerometer alone drifts while vision pulls the estimate to the truth.
    def rms_error(rows):
        t = np.array([r[0] for r in rows[-100:]]) / 1e9
        return float(np.sqrt(np.mean((np.array([r[1] for r in rows[-100:]]) - 0.01 * np.sin(4 * math.pi * t)) ** 2)))

    assert rms_error(first) < 0.5 * rms_error(accel_only)
