"""``bare_graph``: the graph's message pattern with no work in any callback (the speed limit).

::
    bare_graph --node plant|accelerometer|vision|estimator|controller [--steps N] [--ros-args ...]

Each bare node publishes what its real counterpart publishes, with the same types, topics,
QoS and stamps, and does nothing else: the plant publishes ``/clock``, ``mmam/truth``,
``mmam/lvdt``, ``mmam/encoder`` for step k and steps on the command stamped ``t_k``; the
accelerometer answers each truth sample, the vision node every 15th; the estimator answers
each acceleration; the controller, once the estimate, LVDT and encoder of a stamp are in,
publishes the command and the status. With a recorder on the same topics, the time per step
of this graph is what the executor and the middleware cost: the limit the real graph is
compared with (``bench``, docs/benchmarks.md). :func:`run_in_process` runs all of them on one
executor; the command line runs one per process (the plant exits after N steps).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from mmam_common.cli import int_in_range
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.ros import qos, topics
from mmam_common.ros.in_process import InProcessGraph
from mmam_common.ros.node_main import spin_node
from mmam_experiments.runners.impulse_experiment import RECORDED_TOPICS, _make_recorder
from mmam_msgs.msg import (
    ActuatorCommand,
    BaseEncoder,
    ControllerStatus,
    EndPointEstimate,
    LvdtStroke,
    PlantState,
    TipAcceleration,
    VisionPosition,
)

__all__ = ["BARE_NODES", "PERIOD_NS", "VISION_EVERY", "BareVariant", "make_bare_node", "run_in_process", "main"]

PERIOD_NS = 2_000_000
VISION_EVERY = 15
BARE_NODES = ("accelerometer", "vision", "estimator", "controller", "plant")
STEPPING_REPORT = "bare_graph: plant:"
"""Start of the bare plant's last line: ``<n> steps in <s> s`` (from its step 0 answered)."""
BUNDLE_TOPIC = "mmam/bench/sensors"
"""The bundled variant's one sensor message per step (measured only: not a graph topic)."""


@dataclasses.dataclass(frozen=True)
class BareVariant:
    """A change to the message pattern, measured against the graph's own (``bench`` row 4).

    Attributes
    ----------
    bundled : bool
        The plant publishes one sensor message per step (LVDT and encoder in one, on
        :data:`BUNDLE_TOPIC`) instead of two; the controller waits for two inputs, not three.
    sensor_depth : int or None
        History depth of the 2 ms topics instead of ``SENSOR_QOS``'s.
    """

    bundled: bool = False
    sensor_depth: int | None = None

    def sensor_qos(self) -> Any:
        if self.sensor_depth is None:
            return qos.SENSOR_QOS

        return QoSProfile(history=qos.SENSOR_QOS.history, depth=self.sensor_depth,
                          reliability=qos.SENSOR_QOS.reliability, durability=qos.SENSOR_QOS.durability)


_GRAPH = BareVariant()


class _BarePlant(Node):
    def __init__(self, steps: int, exit_when_done: bool, variant: BareVariant = _GRAPH, **kwargs: Any) -> None:

        super().__init__("plant", **kwargs)
        self.steps, self.exit_when_done = steps, exit_when_done
        self.k = 0
        self.answered_s: float | None = None
        self.started_s: float | None = None
        self.finished_s: float | None = None
        sensor = variant.sensor_qos()
        self._messages = [(self.create_publisher(Clock, topics.CLOCK, qos.CLOCK_QOS), Clock(), "clock"),
                          (self.create_publisher(PlantState, topics.TRUTH, sensor), PlantState(), "header")]
        if variant.bundled:
            self._messages.append((self.create_publisher(PlantState, BUNDLE_TOPIC, sensor), PlantState(), "header"))
        else:
            self._messages += [(self.create_publisher(LvdtStroke, topics.SENSOR_LVDT, sensor), LvdtStroke(), "header"),
                               (self.create_publisher(BaseEncoder, topics.SENSOR_ENCODER, sensor), BaseEncoder(),
                                "header")]
        self.create_subscription(ActuatorCommand, topics.COMMAND, self._on_command, qos.COMMAND_QOS)

    @property
    def done(self) -> bool:
        return self.k >= self.steps

    def publish_step(self) -> None:
        if self.started_s is None:
            self.started_s = time.perf_counter()
        t_ns = self.k * PERIOD_NS
        for publisher, message, kind in self._messages:
            set_stamp(message.clock if kind == "clock" else message.header.stamp, t_ns)
            publisher.publish(message)

    def _on_command(self, msg: Any) -> None:
        if self.done or stamp_to_ns(msg.header.stamp) != self.k * PERIOD_NS:
            return
        if self.k == 0:
            self.answered_s = time.perf_counter()
        self.k += 1
        if self.done:
            self.finished_s = time.perf_counter()
            if self.exit_when_done:
                seconds = self.finished_s - (self.answered_s or self.finished_s)
                print(f"{STEPPING_REPORT} {self.steps - 1} steps in {seconds:.6f} s", file=sys.stderr, flush=True)
                self.context.try_shutdown()
            return
        self.publish_step()

    def republish(self) -> None:
        """Publish the current step again (discovery races at start: a sample sent too early)."""
        if not self.done and self.k == 0:
            self.publish_step()


def _relay(name: str, in_type: Any, in_topic: str, out_type: Any, out_topic: str, every: int, variant: BareVariant,
           **kwargs: Any) -> Node:
    node = Node(name, **kwargs)
    publisher = node.create_publisher(out_type, out_topic, variant.sensor_qos())
    out = out_type()
    count = [0]

    def callback(msg: Any) -> None:
        count[0] += 1
        if (count[0] - 1) % every == 0:
            out.header.stamp = msg.header.stamp
            publisher.publish(out)

    node.create_subscription(in_type, in_topic, callback, variant.sensor_qos())
    return node


def _bare_controller(variant: BareVariant, **kwargs: Any) -> Node:
    node = Node("controller", **kwargs)
    command_pub = node.create_publisher(ActuatorCommand, topics.COMMAND, qos.COMMAND_QOS)
    status_pub = node.create_publisher(ControllerStatus, topics.CONTROLLER_STATUS, qos.STATUS_QOS)
    command, status = ActuatorCommand(), ControllerStatus()
    seen: dict[int, int] = {}

    def on_input(msg: Any) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        seen[stamp] = seen.get(stamp, 0) + 1
        if seen[stamp] == len(inputs):
            del seen[stamp]
            command.header.stamp = msg.header.stamp
            status.header.stamp = msg.header.stamp
            command_pub.publish(command)
            status_pub.publish(status)

    inputs: list[tuple[Any, str]] = [(EndPointEstimate, topics.ESTIMATE)]
    if variant.bundled:
        inputs.append((PlantState, BUNDLE_TOPIC))
    else:
        inputs += [(LvdtStroke, topics.SENSOR_LVDT), (BaseEncoder, topics.SENSOR_ENCODER)]
    for msg_type, topic in inputs:
        node.create_subscription(msg_type, topic, on_input, variant.sensor_qos())
    return node


def make_bare_node(name: str, steps: int = 0, exit_when_done: bool = False, variant: BareVariant = _GRAPH,
                   **kwargs: Any) -> Node:
    """One bare node of :data:`BARE_NODES` (``steps``: the plant's run length)."""
    if name == "plant":
        return _BarePlant(steps, exit_when_done, variant, **kwargs)
    if name == "accelerometer":
        return _relay(name, PlantState, topics.TRUTH, TipAcceleration, topics.SENSOR_ACCEL, 1, variant, **kwargs)
    if name == "vision":
        return _relay(name, PlantState, topics.TRUTH, VisionPosition, topics.SENSOR_VISION, VISION_EVERY, variant,
                      **kwargs)
    if name == "estimator":
        return _relay(name, TipAcceleration, topics.SENSOR_ACCEL, EndPointEstimate, topics.ESTIMATE, 1, variant,
                      **kwargs)
    if name == "controller":
        return _bare_controller(variant, **kwargs)
    raise ValueError(f"node: {name!r} is not one of {', '.join(BARE_NODES)}")


def run_in_process(steps: int, executor: str | None = None, record: bool = True,
                   variant: BareVariant = _GRAPH) -> float:
    """Run the bare graph for ``steps`` steps on one executor; seconds of wall time per step.

    ``record``: a recorder node subscribed to every graph topic (as ``impulse_experiment``'s),
    keeping the messages in lists.
    """

    graph = InProcessGraph(executor=executor)
    kwargs = {**graph.node_kwargs, "start_parameter_services": False}
    try:
        for name in BARE_NODES[:-1]:
            graph.add(make_bare_node(name, variant=variant, **kwargs))
        if record:
            received: dict[str, list[Any]] = {topic: [] for topic in RECORDED_TOPICS}
            graph.add(_make_recorder(kwargs, received, None, lambda _m: b""))
        plant = make_bare_node("plant", steps, variant=variant, **kwargs)
        assert isinstance(plant, _BarePlant)
        publishers = [pub for node in (*graph.nodes, plant) for pub in node.publishers if pub.topic_name != "/rosout"]
        if not graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers
                                             if p.topic_name not in ("/clock", "/parameter_events")),
                                wall_timeout_s=30.0):
            raise RuntimeError("bare graph: discovery did not complete within 30 s")
        graph.add(plant)
        plant.publish_step()
        if not graph.spin_until(lambda: plant.done, wall_timeout_s=600.0):
            raise RuntimeError(f"bare graph stalled at step {plant.k}")
        assert plant.started_s is not None and plant.finished_s is not None
        return (plant.finished_s - plant.started_s) / steps
    finally:
        graph.close()


def _take_option(argv: list[str], name: str) -> str | None:
    if name not in argv:
        return None
    index = argv.index(name)
    if index + 1 >= len(argv):
        raise SystemExit(f"bare_graph: error: {name} needs a value")
    value = argv[index + 1]
    del argv[index:index + 2]
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``bare_graph``: one bare node per process.

    ``--node NAME`` and ``--steps N`` may stand anywhere on the command line (also after
    ``--ros-args``, where a process launcher appends them); the rest goes to rclpy.
    """

    args = list(sys.argv[1:] if argv is None else argv)
    name = _take_option(args, "--node")
    steps_text = _take_option(args, "--steps") or "2500"
    if name not in BARE_NODES:
        print(f"bare_graph: error: --node must be one of {', '.join(BARE_NODES)}, got {name!r}", file=sys.stderr)
        return 2
    try:
        steps = int_in_range(1)(steps_text)
    except argparse.ArgumentTypeError as exc:
        print(f"bare_graph: error: --steps: {exc}", file=sys.stderr)
        return 2

    def factory() -> Node:
        node = make_bare_node(name, steps, exit_when_done=True)
        if isinstance(node, _BarePlant):
            plant = node
            # Step 0 once the sensors' and the controller's subscriptions have matched; sent
            # again every 0.2 s until answered (a sample lost to discovery at start).
            def start() -> None:
                counts = [p.get_subscription_count() for p in plant.publishers
                          if p.topic_name in ("/mmam/truth", "/mmam/lvdt", "/mmam/encoder")]
                if plant.started_s is None and min(counts, default=0) >= 1:
                    plant.publish_step()
                elif plant.started_s is not None:
                    plant.republish()
                if plant.k > 0:
                    timer.cancel()

            # A steady timer: with use_sim_time the node's clock waits for the /clock it publishes.
            timer = plant.create_timer(0.2, start, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        return node

    return spin_node(factory, ["bare_graph", *args])


if __name__ == "__main__":
    raise SystemExit(main())
