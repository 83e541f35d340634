"""Measure the recorder's reader queue under a backlog (docs/bags.md, "Format": the recorder's queue).

Starts a :class:`~mmam_bag.recorder_node.RecorderNode` on ``mmam/lvdt`` in this process, with its
subscription either ``RECORDER_QOS`` (KEEP_LAST 5000) or KEEP_ALL, publishes ``--messages``
LvdtStroke samples from a KEEP_LAST ``SENSOR_QOS`` publisher (the graph's) while the recorder's
executor does not spin, then lets it catch up, and prints the resident memory before, with the
backlog queued, and after, and how many samples the recorder got.

    python src/mmam_bag/tools/measure_recorder_queue.py [--messages 4900] [--history depth|all] [--json]
"""

from __future__ import annotations

import sys
import tempfile
import time

import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile

import mmam_bag.recorder_node as recorder_node
from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json
from mmam_common.ros import qos, topics
from mmam_testing.graph_harness import GraphHarness


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as status:
        return int(next(line.split()[1] for line in status if line.startswith("VmRSS:"))) / 1024.0


def measure(messages: int, history: str) -> dict[str, float | int | str]:
    """One backlog of ``messages`` samples: RSS [MB] before / queued / caught up, samples recorded."""
    from mmam_msgs.msg import LvdtStroke

    if history == "all":
        recorder_node.qos.RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                                    reliability=qos.SENSOR_QOS.reliability,
                                                    durability=qos.SENSOR_QOS.durability)
    graph = GraphHarness()
    try:
        with tempfile.TemporaryDirectory() as scratch:
            recorder = graph.add(recorder_node.RecorderNode(**graph.node_kwargs, parameter_overrides=[
                Parameter("output", value=f"{scratch}/bag"), Parameter("topics", value=topics.SENSOR_LVDT)]))
            source = rclpy.create_node("backlog_source", **graph.node_kwargs)
            publisher = source.create_publisher(LvdtStroke, topics.SENSOR_LVDT, qos.SENSOR_QOS)
            graph.spin_until(lambda: publisher.get_subscription_count() >= 1, wall_timeout_s=30)
            before = _rss_mb()
            message = LvdtStroke()
            for k in range(messages):
                message.stroke = float(k)
                publisher.publish(message)
                if k % 1000 == 999:
                    time.sleep(0.05)  # let the DDS threads deliver: the recorder's queue, not the writer's, decides
            time.sleep(1.0)
            queued = _rss_mb()
            graph.spin_until(lambda: False, wall_timeout_s=5.0)
            after = _rss_mb()
            recorded = recorder.message_count
            recorder.close()
            source.destroy_node()
    finally:
        graph.close()
    return {"history": "KEEP_ALL" if history == "all" else f"KEEP_LAST {qos.RECORDER_QOS.depth}",
            "messages": messages, "recorded": recorded, "rss_before_mb": round(before, 1),
            "rss_queued_mb": round(queued, 1), "rss_after_mb": round(after, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="measure_recorder_queue", description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=number_in(1, 10**6, integer=True), default=4900, metavar="N",
                        help="samples published while the recorder does not spin (4900)")
    parser.add_argument("--history", choices=("depth", "all"), default="depth",
                        help="depth: RECORDER_QOS as shipped; all: KEEP_ALL (default depth)")
    add_standard_options(parser, "json")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    result = measure(args.messages, args.history)
    if args.json:
        return 1 if print_json(result, "measure_recorder_queue") else 0
    print(f"{result['history']}: {result['recorded']} of {result['messages']} recorded; RSS {result['rss_before_mb']} "
          f"-> {result['rss_queued_mb']} (queued) -> {result['rss_after_mb']} MB (caught up)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
