"""The player node in a graph: lockstep replay into an echo node is complete, ordered, repeatable."""

from __future__ import annotations

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_bag.player_node import PARAMS, PlayerNode, check_values
from mmam_bag.writer import BagWriter
from mmam_common.rig.stamps import stamp_to_ns
from mmam_common.rig.validation import ParameterError, validate_values
from mmam_common.ros import qos, topics
from mmam_testing.graph_harness import GraphHarness

pytestmark = pytest.mark.graph  # every test here starts a graph or a process (conftest.py)

N_STEPS = 150


class EchoEstimator(Node):
    """A tiny stand-in for the estimator: on each accel sample, publish a running sum, same stamp."""

    def __init__(self, **kwargs) -> None:
        super().__init__("echo", **kwargs)
        from mmam_msgs.msg import EndPointEstimate, TipAcceleration

        self._out_cls = EndPointEstimate
        self.total = 0.0
        self.count = 0
        self.on_receive = lambda: None
        self.publisher = self.create_publisher(EndPointEstimate, topics.ESTIMATE, qos.SENSOR_QOS)
        self.create_subscription(TipAcceleration, topics.SENSOR_ACCEL, self._on_accel, qos.SENSOR_QOS)

    def _on_accel(self, message) -> None:
        self.on_receive()
        self.total += message.acceleration
        self.count += 1
        out = self._out_cls()
        out.header.stamp = message.header.stamp
        out.position = self.total
        out.velocity = float(self.count)
        self.publisher.publish(out)


class Collector(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("collector", **kwargs)
        from rosgraph_msgs.msg import Clock

        from mmam_msgs.msg import EndPointEstimate, LvdtStroke

        self.estimates: list[tuple[int, float, float]] = []
        self.clock: list[int] = []
        self.remapped_lvdt: list[float] = []
        self.create_subscription(LvdtStroke, "/replayed/lvdt", lambda m: self.remapped_lvdt.append(m.stroke), qos.SENSOR_QOS)
        self.create_subscription(EndPointEstimate, topics.ESTIMATE, self._on_estimate, qos.SENSOR_QOS)
        self.create_subscription(Clock, topics.CLOCK, lambda m: self.clock.append(stamp_to_ns(m.clock)), 10)

    def _on_estimate(self, message) -> None:
        self.estimates.append((stamp_to_ns(message.header.stamp), message.position, message.velocity))


@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    """A bag like a recorded run: accel at 2 ms stamps, an LVDT topic, jittery record times."""
    import numpy as np

    from mmam_bag.typestore import get_typestore, stamped_header

    store = get_typestore()
    accel = store.types["mmam_msgs/msg/TipAcceleration"]
    lvdt = store.types["mmam_msgs/msg/LvdtStroke"]
    rng = np.random.default_rng(5)
    bag = tmp_path_factory.mktemp("player") / "run"
    with BagWriter(bag) as writer:
        writer.add_topic("/mmam/accel", "mmam_msgs/msg/TipAcceleration")
        writer.add_topic("/mmam/lvdt", "mmam_msgs/msg/LvdtStroke")
        for k in range(N_STEPS):
            record = 5_000_000_000 + k * 2_000_000 + int(rng.integers(0, 500_000))
            writer.write_message("/mmam/lvdt", record, lvdt(stamped_header(k * 2_000_000, "lvdt"), 0.001 * k))
            writer.write_message("/mmam/accel", record + 1000, accel(stamped_header(k * 2_000_000, "tip"),
                                                                      float(rng.normal())))
    return bag


def expected_outputs(bag):
    from mmam_bag.reader import read_messages

    total, result = 0.0, []
    for count, message in enumerate(read_messages(bag, topics=["mmam/accel"]), start=1):
        total += message.message.acceleration
        result.append((count * 2_000_000 - 2_000_000, total, float(count)))
    return result


def echo_and_player(graph, bag, **parameters) -> tuple[EchoEstimator, Collector, PlayerNode]:
    """The echo estimator and the collector, discovered, then a player of ``bag`` with ``parameters``."""
    echo = graph.add(EchoEstimator(**graph.node_kwargs))
    collector = graph.add(Collector(**graph.node_kwargs))
    assert graph.wait_for_discovery(echo.publisher, 1)
    overrides = [Parameter("bag", value=str(bag)), *(Parameter(k, value=v) for k, v in parameters.items()),
                 Parameter("exit_when_done", value=False)]
    player = graph.add(PlayerNode(**graph.node_kwargs, parameter_overrides=overrides))
    return echo, collector, player


def replay_lockstep(bag) -> tuple[list, list, PlayerNode, list]:
    with GraphHarness() as graph:
        echo, collector, player = echo_and_player(graph, bag, mode="lockstep", topics="mmam/accel",
                                                  lockstep_topic=topics.ESTIMATE)
        published_when_received: list[int] = []
        echo.on_receive = lambda: published_when_received.append(player.published)
        assert graph.spin_until(lambda: player.done and len(collector.estimates) >= N_STEPS, wall_timeout_s=120)
        return list(collector.estimates), list(collector.clock), player, published_when_received


def test_lockstep_replay_is_complete_and_repeatable(recorded_bag):
    first, clock, player, published_when_received = replay_lockstep(recorded_bag)
    second, _clock, _player, _published = replay_lockstep(recorded_bag)
    # Lockstep: when the echo gets sample k, the player has published exactly k + 1 samples.
    assert published_when_received == list(range(1, N_STEPS + 1))
    assert first == expected_outputs(recorded_bag)
    assert second == first
    assert player.published == N_STEPS
    assert player.machine.acks + player.machine.timeouts == N_STEPS
    assert player.machine.timeouts <= 1  # only a first ack lost to discovery could time out
    # /clock carries every step stamp, in order (the collector may join a few steps late).
    assert clock == sorted(clock) and set(clock) <= {k * 2_000_000 for k in range(N_STEPS)}
    assert clock[-1] == (N_STEPS - 1) * 2_000_000


def test_wall_mode_delivers_everything_in_order(recorded_bag):
    with GraphHarness() as graph:
        _echo, collector, player = echo_and_player(graph, recorded_bag, mode="wall", rate=4.0,
                                                   topic_remap="mmam/lvdt:=/replayed/lvdt")
        assert graph.spin_until(lambda: player.done and len(collector.estimates) >= N_STEPS, wall_timeout_s=120)
        assert [s for s, _p, _v in collector.estimates] == [k * 2_000_000 for k in range(N_STEPS)]
        assert player.published == 2 * N_STEPS
        assert graph.spin_until(lambda: len(collector.remapped_lvdt) >= N_STEPS, wall_timeout_s=60)
        assert collector.remapped_lvdt == [0.001 * k for k in range(N_STEPS)]


def test_player_parameters_are_checked(tmp_path, recorded_bag):
    defaults = validate_values(PARAMS, {})
    with pytest.raises(ParameterError, match="bag: no bag directory given"):
        check_values(defaults)
    with pytest.raises(ParameterError, match="mode: 'fast' is not one of wall, lockstep"):
        validate_values(PARAMS, {"bag": "x", "mode": "fast"})
    with pytest.raises(ParameterError, match="topic_remap: bad entry"):
        check_values(dict(defaults, bag="x", topic_remap="a=b"))
    with pytest.raises(ParameterError, match="rate: value 0.0 is below the minimum"):
        validate_values(PARAMS, {"rate": 0.0})
    with GraphHarness() as graph:
        with pytest.raises(ParameterError, match=r"bag: .*no such bag directory"):
            PlayerNode(**graph.node_kwargs, parameter_overrides=[Parameter("bag", value=str(tmp_path / "none"))])
        with pytest.raises(ParameterError, match=r"not in the bag; it has: /mmam/accel, /mmam/lvdt"):
            PlayerNode(
                **graph.node_kwargs,
                parameter_overrides=[Parameter("bag", value=str(recorded_bag)), Parameter("topics", value="mmam/nope")],
            )
