#!/usr/bin/env python3
"""Benchmark: one rclpy publish of a small message, in a tight loop against one per 2 ms timer tick.

The loop's nodes publish once per sample and then wait; this measures what a publish costs
after such a wait (caches cold) against back to back, with no subscriber and with one in the
same process (the composed loop), on the events executor. Figures are of one process on this
machine, in the same run.

    source scripts/env.sh && python scripts/bench_publish.py [--seconds 3] [--json]
"""

from __future__ import annotations

import json
import statistics
import sys
import time


def _parse(argv):
    from mmam_common.cli import ArgumentParser, add_standard_options, number_in

    parser = ArgumentParser(prog="bench_publish", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=number_in(0.5, 60.0, "s"), default=3.0, help="timed run per case [s] (3)")
    add_standard_options(parser, "json")
    return parser.parse_args(argv)


def _timer_case(seconds: float, subscriber: bool) -> float:
    import rclpy
    from rclpy.node import Node

    from mmam_common.ros import qos
    from mmam_common.ros.executors import make_executor
    from mmam_msgs.msg import LvdtStroke

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("bench_publish", context=context)
    publisher = node.create_publisher(LvdtStroke, "bench_publish", qos.SENSOR_QOS)
    if subscriber:
        node.create_subscription(LvdtStroke, "bench_publish", lambda _m: None, qos.SENSOR_QOS)
    costs: list[float] = []

    def tick() -> None:
        msg = LvdtStroke()
        start = time.perf_counter()
        publisher.publish(msg)
        costs.append(time.perf_counter() - start)

    node.create_timer(0.002, tick)
    executor = make_executor(context)
    executor.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 1e6 * statistics.median(costs)


def _tight_loop(n: int = 3000) -> float:
    import rclpy
    from rclpy.node import Node

    from mmam_common.ros import qos
    from mmam_msgs.msg import LvdtStroke

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("bench_publish_tight", context=context)
    publisher = node.create_publisher(LvdtStroke, "bench_publish_tight", qos.SENSOR_QOS)
    msg = LvdtStroke()
    start = time.perf_counter()
    for _ in range(n):
        publisher.publish(msg)
    cost = 1e6 * (time.perf_counter() - start) / n
    node.destroy_node()
    rclpy.shutdown(context=context)
    return cost


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    result = {"tight_loop_us": _tight_loop(), "per_tick_no_subscriber_p50_us": _timer_case(args.seconds, False),
              "per_tick_subscriber_same_process_p50_us": _timer_case(args.seconds, True)}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"publish of mmam_msgs/LvdtStroke: back to back {result['tight_loop_us']:.1f} us; one per 2 ms tick "
              f"(p50) {result['per_tick_no_subscriber_p50_us']:.0f} us with no subscriber, "
              f"{result['per_tick_subscriber_same_process_p50_us']:.0f} us with one in the same process")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
