"""``player``: replay a bag into the graph, with its original (wall) timing or in lockstep.

Parameters (ROS): ``bag`` (directory), ``mode`` (``wall`` | ``lockstep``), ``rate`` (wall
speed factor), ``topics`` (comma-separated selection; empty: all but ``/clock``),
``topic_remap`` (``from:=to,...``), ``lockstep_topic`` (acknowledgement topic, e.g.
``mmam/estimate``), ``trigger_topics`` (steps holding one of these need an ack; empty: all),
``lockstep_timeout`` [s], ``publish_clock``, ``start_timeout`` [s], ``recover``,
``exit_when_done``. Steps, modes and the lockstep rule: :mod:`mmam_bag.playback` and
docs/bags.md. Messages are published as the recorded CDR bytes.
"""

from __future__ import annotations

import time
from typing import Any, cast

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock

from mmam_bag.graph_types import GRAPH_TOPIC_TYPES, message_class
from mmam_bag.playback import (
    LockstepPlayback,
    PlaybackError,
    Step,
    WallPlayback,
    build_steps,
    parse_remap,
    parse_topic_list,
    prepare_items,
)
from mmam_bag.reader import BagError, read_bag
from mmam_bag.typestore import get_typestore
from mmam_common.rig.stamps import set_stamp, stamp_to_ns
from mmam_common.rig.validation import ParameterError, ParamSpec
from mmam_common.ros import qos, topics
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read

PARAMS = (
    ParamSpec("bag", "", description="bag directory to play"),
    ParamSpec("mode", "wall", description="wall (original timing x rate) or lockstep", choices=("wall", "lockstep")),
    ParamSpec("rate", 1.0, 0.01, 100.0, "1", "wall-mode speed factor"),
    ParamSpec("topics", "", description="comma-separated topics to play (empty: all except /clock)"),
    ParamSpec("topic_remap", "", description="comma-separated from:=to topic remappings"),
    ParamSpec("lockstep_topic", topics.ESTIMATE, description="lockstep: topic whose stamp acknowledges a step"),
    ParamSpec("trigger_topics", "", description="lockstep: steps with one of these topics wait for an ack (empty: all)"),
    ParamSpec("lockstep_timeout", 5.0, 0.001, 3600.0, "s", "lockstep: longest wait for an ack"),
    ParamSpec("publish_clock", True, description="publish /clock = step stamp before each step"),
    ParamSpec("start_timeout", 10.0, 0.0, 3600.0, "s", "longest wait for subscribers before starting"),
    ParamSpec("recover", False, description="play the intact part of a damaged bag"),
    ParamSpec("exit_when_done", True, description="shut down when the bag is played"),
)

_TICK_S = 0.001
_QOS_BY_TOPIC = {
    "/" + topics.COMMAND: qos.COMMAND_QOS,
    "/" + topics.EXTERNAL_FORCE: qos.COMMAND_QOS,
    "/" + topics.CONTROLLER_STATUS: qos.STATUS_QOS,
    topics.DIAGNOSTICS: qos.STATUS_QOS,
}


def check_values(values: dict[str, Any]) -> dict[str, Any]:
    """Checks beyond the ranges of :data:`PARAMS` (pure; raises ParameterError)."""
    if not values["bag"]:
        raise ParameterError("bag: no bag directory given (--ros-args -p bag:=DIR)")
    try:
        parse_remap(values["topic_remap"])
    except PlaybackError as exc:
        raise ParameterError(str(exc)) from None
    return values


def _first_field_types() -> dict[str, str | None]:
    result = {}
    for name, (_consts, fields) in get_typestore().fielddefs.items():
        first = fields[0][1] if fields else None
        result[name] = first[1] if first and isinstance(first[1], str) else None
    return result


class PlayerNode(Node):
    """Publishes a bag's messages (raw CDR) on a wall schedule or in lockstep."""
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("player", **kwargs)
        values = check_values(declare_and_read(self, PARAMS))
        self.values = values
        try:
            contents = read_bag(values["bag"], recover=values["recover"])
            selection = parse_topic_list(values["topics"]) or [t for t in contents.topics if t != topics.CLOCK]
            items = prepare_items(
                contents.messages,
                _first_field_types(),
                topics=selection,
                remap=parse_remap(values["topic_remap"]),
                available=contents.topics,
            )
        except (BagError, PlaybackError) as exc:
            raise ParameterError(f"bag: {exc}") from None
        triggers = parse_topic_list(values["trigger_topics"]) or None
        self.steps = build_steps(items, triggers)
        self._outputs: dict[str, Publisher] = {}
        for item in items:
            if item.topic not in self._outputs:
                try:
                    cls = message_class(item.msgtype)
                except ValueError as exc:
                    raise ParameterError(f"bag: {item.source_topic}: {exc}") from None
                profile = _QOS_BY_TOPIC.get(item.topic, qos.SENSOR_QOS)
                self._outputs[item.topic] = self.create_publisher(cls, item.topic, profile)
        self._clock_publisher = self.create_publisher(Clock, topics.CLOCK, qos.CLOCK_QOS) if values["publish_clock"] else None
        self.lockstep = values["mode"] == "lockstep"
        if self.lockstep and any(i.topic.lstrip("/") == values["lockstep_topic"].lstrip("/") for i in items):
            raise ParameterError(
                f"lockstep_topic: {values['lockstep_topic']} is also played from the bag (it would "
                "acknowledge itself); leave it out with the topics parameter"
            )
        self.machine: LockstepPlayback | WallPlayback
        if self.lockstep:
            self.machine = LockstepPlayback(self.steps, values["lockstep_timeout"])
            ack_type = contents.topics.get("/" + values["lockstep_topic"].lstrip("/"))
            ack_cls = message_class(ack_type) if ack_type else _ack_class(values["lockstep_topic"])
            self._ack_subscription = self.create_subscription(
                ack_cls, values["lockstep_topic"], self._on_ack, qos.SENSOR_QOS
            )
        else:
            self.machine = WallPlayback(self.steps, values["rate"])
        self.published = 0
        self.started = False
        self._created = time.monotonic()
        self._timer: Timer | None = self.create_timer(_TICK_S, self._tick)
        self.get_logger().info(
            f"playing {len(items)} messages in {len(self.steps)} steps from {values['bag']} ({values['mode']})"
        )

    @property
    def done(self) -> bool:
        """Whether every step is published (and, in lockstep, acknowledged or timed out)."""
        return self.started and self.machine.done

    def _ready_to_start(self) -> bool:
        if time.monotonic() - self._created >= self.values["start_timeout"]:
            self.get_logger().warning("start_timeout reached: starting without every subscriber")
            return True
        if any(p.get_subscription_count() < 1 for p in self._outputs.values()):
            return False
        return not self.lockstep or self._ack_subscription.get_publisher_count() >= 1

    def _publish_step(self, step: Step) -> None:
        if self._clock_publisher is not None:
            clock = Clock()
            set_stamp(clock.clock, step.stamp_ns)
            self._clock_publisher.publish(clock)
        for item in step.items:
            self._outputs[item.topic].publish(item.rawdata)
            self.published += 1

    def _tick(self) -> None:
        now_ns = time.monotonic_ns()
        if not self.started:
            if not self._ready_to_start():
                return
            self.started = True
            if not self.lockstep:
                cast(WallPlayback, self.machine).start(now_ns)
        if self.lockstep:
            if cast(LockstepPlayback, self.machine).poll(now_ns):
                self.get_logger().warning(f"no ack on {self.values['lockstep_topic']} in time; moving on")
            self._advance(now_ns)
        else:
            for step in cast(WallPlayback, self.machine).due(now_ns):
                self._publish_step(step)
        self._finish_if_done()

    def _advance(self, now_ns: int) -> None:
        while True:
            step = cast(LockstepPlayback, self.machine).take_step(now_ns)  # lockstep only
            if step is None:
                return
            self._publish_step(step)

    def _on_ack(self, message: Any) -> None:
        stamp = getattr(getattr(message, "header", None), "stamp", None)
        if stamp is None or not self.started:
            return
        if cast(LockstepPlayback, self.machine).on_ack(stamp_to_ns(stamp)):  # subscribed in lockstep only
            self._advance(time.monotonic_ns())
            self._finish_if_done()

    def _finish_if_done(self) -> None:
        if self.machine.done and self._timer is not None:
            self._timer.cancel()
            self._timer = None
            summary = f"played {self.published} messages"
            if self.lockstep:
                machine = cast(LockstepPlayback, self.machine)
                summary += f" ({machine.acks} acks, {machine.timeouts} timeouts)"
            self.get_logger().info(summary)
            if self.values["exit_when_done"]:
                self.context.try_shutdown()


def _ack_class(topic: str) -> type:
    msgtype = GRAPH_TOPIC_TYPES.get(topic.lstrip("/")) or GRAPH_TOPIC_TYPES.get(topic)
    if msgtype is None:
        raise ParameterError(f"lockstep_topic: type of {topic!r} unknown (not a graph topic nor in the bag)")
    return message_class(msgtype)


main = node_script(PlayerNode, "player")


if __name__ == "__main__":
    raise SystemExit(main())
