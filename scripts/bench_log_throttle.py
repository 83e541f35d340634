#!/usr/bin/env python3
"""Benchmark: a suppressed warning through rclpy's throttle against mmam_common.ros.log_throttle.

rclpy's ``logger.warning(text, throttle_duration_sec=...)`` looks up its caller before it
checks the throttle; ``ThrottledLog`` checks first. Both are timed on suppressed calls (the
first call of each prints one line), interleaved, in the same process; the figure that matters
is the ratio.

    source scripts/env.sh && python scripts/bench_log_throttle.py [--calls 2000] [--repeats 5] [--json]
"""

from __future__ import annotations

import json
import sys
import time


def _parse(argv):
    from mmam_common.cli import ArgumentParser, add_standard_options, number_in

    parser = ArgumentParser(prog="bench_log_throttle", description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=number_in(100, 10**6, integer=True), default=2000, help="calls per pass")
    parser.add_argument("--repeats", type=number_in(1, 100, integer=True), default=5, help="interleaved passes")
    add_standard_options(parser, "json")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.node import Node

    from mmam_common.ros.log_throttle import ThrottledLog

    rclpy.init()
    node = Node("bench_log_throttle")
    logger = node.get_logger()
    throttled = ThrottledLog(logger)

    def with_rclpy(n: int) -> float:
        start = time.perf_counter()
        for i in range(n):
            logger.warning(f"sample {i} rejected", throttle_duration_sec=3600.0)
        return (time.perf_counter() - start) / n

    def with_ours(n: int) -> float:
        start = time.perf_counter()
        for i in range(n):
            throttled("warning", f"sample {i} rejected", 3600.0)
        return (time.perf_counter() - start) / n

    best = {"rclpy_us": float("inf"), "throttled_log_us": float("inf")}
    for _ in range(args.repeats):
        best["rclpy_us"] = min(best["rclpy_us"], 1e6 * with_rclpy(args.calls))
        best["throttled_log_us"] = min(best["throttled_log_us"], 1e6 * with_ours(args.calls))
    best["ratio"] = best["rclpy_us"] / best["throttled_log_us"]
    node.destroy_node()
    rclpy.shutdown()
    if args.json:
        print(json.dumps(best))
    else:
        print(f"suppressed warning, best of {args.repeats} x {args.calls}: rclpy throttle {best['rclpy_us']:.1f} us, "
              f"ThrottledLog {best['throttled_log_us']:.2f} us ({best['ratio']:.0f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
