"""``recorder``: record graph topics into a crash-safe rosbag2 bag (MCAP by default).

Parameters (ROS): ``output`` (bag directory; empty: ``mmam_<UTC date-time>``), ``storage``
(``mcap`` | ``sqlite3``), ``topics`` (comma-separated; empty: every topic of
``mmam_common.ros.topics.ALL_GRAPH_TOPICS``), ``include_clock``, ``flush_period`` [s],
``overwrite``, ``compression`` (MCAP chunks: ``zstd`` | ``lz4`` | ``none``), ``max_bag_duration`` [s]
and ``max_bag_size`` [bytes] (rosbag2's ``--max-bag-duration`` / ``--max-bag-size``: split the bag
into ``<bag>_0.mcap``, ``<bag>_1.mcap``, ...; 0: no split).

``max_bag_duration`` is 600 s by default, where rosbag2's is 0 (never split): an MCAP file's
chunk index stays in memory until the file is closed (about 1 KB per chunk, a chunk every
``flush_period``: 14 MB an hour), so without a split the recorder's memory grows with the run;
with a file per 600 s it is bounded by 2.3 MB of index (docs/bags.md, "Split bags").

Messages are stored as received (raw CDR), stamped with the node clock's receive time (system
time, or ``/clock`` with ``use_sim_time``). SIGINT/SIGTERM close the bag cleanly; after a
SIGKILL at most ``flush_period`` of messages is lost (see docs/bags.md).
"""

from __future__ import annotations

import datetime
import sys
from collections.abc import Callable
from typing import Any, cast

from rclpy.node import Node

from mmam_bag.graph_types import GRAPH_TOPIC_TYPES, message_class
from mmam_bag.playback import parse_topic_list
from mmam_bag.writer import STORAGES, BagWriteError, BagWriter
from mmam_common.rig.validation import ParameterError, ParamSpec
from mmam_common.ros import qos, topics
from mmam_common.ros.clock_guard import guard_clock
from mmam_common.ros.endpoint_reporter import EndpointReporter
from mmam_common.ros.node_main import node_script
from mmam_common.ros.ros_params import declare_and_read

PARAMS = (
    ParamSpec("output", "", description="bag directory to create (empty: mmam_<UTC date-time> in the working directory)"),
    ParamSpec("storage", "mcap", description="storage format: mcap or sqlite3", choices=STORAGES),
    ParamSpec("topics", "", description="comma-separated topics to record (empty: all graph topics)"),
    ParamSpec("include_clock", False, description="also record /clock"),
    ParamSpec("flush_period", 0.25, 0.01, 5.0, "s", "longest time a message stays only in memory"),
    ParamSpec("overwrite", False, description="replace an existing output directory"),
    ParamSpec("compression", "zstd", description="MCAP chunk compression: zstd, lz4 or none",
              choices=("zstd", "lz4", "none")),
    ParamSpec("discovery_period", 0.2, 0.01, 10.0, "s", "how often to look up types of topics not yet typed"),
    ParamSpec("max_bag_duration", 600.0, 0.0, 86400.0, "s",
              "start the next storage file after this much record time (0: never; bounds the writer's memory)"),
    ParamSpec("max_bag_size", 0, 0, 2**62, "bytes", "start the next storage file at this size (0: never)"),
)

_TICK_S = 0.05



def default_output_name(now: datetime.datetime) -> str:
    """``mmam_YYYY_MM_DD-HH_MM_SS`` (UTC), like rosbag2's ``rosbag2_<date-time>``."""
    return now.strftime("mmam_%Y_%m_%d-%H_%M_%S")


class RecorderNode(Node):
    """Subscribes (raw) to the chosen topics and writes every message to a :class:`BagWriter`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        values = declare_and_read(self, PARAMS)
        wanted = parse_topic_list(values["topics"]) or list(topics.ALL_GRAPH_TOPICS)
        if values["include_clock"] and topics.CLOCK not in wanted:
            wanted.append(topics.CLOCK)
        output = values["output"] or default_output_name(datetime.datetime.now(datetime.UTC))
        try:
            self.writer = BagWriter(
                output,
                storage=values["storage"],
                flush_period_s=values["flush_period"],
                overwrite=values["overwrite"],
                compression=values["compression"],
                max_duration_s=values["max_bag_duration"],
                max_size_bytes=values["max_bag_size"],
            )
        except (BagWriteError, OSError) as exc:
            raise ParameterError(f"output: {exc}") from None
        self._recorded: dict[str, object] = {}
        self._pending: list[str] = []
        for topic in wanted:
            msgtype = GRAPH_TOPIC_TYPES.get(topic) or GRAPH_TOPIC_TYPES.get(topic.lstrip("/"))
            if msgtype is None:
                self._pending.append(topic)
            else:
                self._subscribe(topic, msgtype)
        self._flush_timer = self.create_timer(_TICK_S, self.writer.flush_if_due)
        self._discovery_timer = self.create_timer(values["discovery_period"], self._discover)
        self.endpoint_reporter = EndpointReporter(self)
        self.clock_guard = guard_clock(self)  # /clock rule: docs/reliability.md "Time"
        self.get_logger().info(
            f"recording {len(wanted)} topics to {self.writer.path} ({values['storage']}); "
            f"waiting for the type of: {', '.join(self._pending) or 'none'}"
        )

    def _subscribe(self, topic: str, msgtype: str) -> None:
        try:
            cls = message_class(msgtype)
        except ValueError as exc:
            self.get_logger().error(f"{topic}: not recorded: {exc}")
            return
        name = self.resolve_topic_name(topic)
        try:
            self.writer.add_topic(name, msgtype, qos.SENSOR_QOS)
        except BagWriteError as exc:
            self.get_logger().error(f"{topic}: not recorded: {exc}")
            return
        self._recorded[name] = self.create_subscription(
            cls, topic, cast(Callable[[bytes], None], lambda data, name=name: self._on_message(name, data)),
            qos.RECORDER_QOS, raw=True,
        )

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.writer.closed:
            return
        self.writer.write(topic, self.get_clock().now().nanoseconds, data)

    def _discover(self) -> None:
        if not self._pending:
            return
        known = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            resolved = self.resolve_topic_name(topic)
            types = known.get(resolved)
            if types:
                self._pending.remove(topic)
                self._subscribe(topic, types[0])
                self.get_logger().info(f"{resolved}: recording as {types[0]}")

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self.writer.message_count()

    def close(self) -> None:
        """Close the bag (footer/summary and metadata.yaml)."""
        if not self.writer.closed:
            self.writer.close()
            # print, not the ROS logger: close() runs after the context is shut down (no /rosout).
            print(f"recorder: closed {self.writer.path}: {self.writer.message_count()} messages", file=sys.stderr)


main = node_script(RecorderNode, "recorder")


if __name__ == "__main__":
    raise SystemExit(main())
