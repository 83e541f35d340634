#!/usr/bin/env python3
"""Benchmark: a suppressed warning through rclpy's throttle against mmam_common.ros.log_throttle.

rclpy's ``logger.warning(text, throttle_duration_sec=...)`` looks up its caller before it
checks the throttle; ``ThrottledLog`` checks first. Both are timed on suppressed calls (the
first call of each prints one line), interleaved, in the same process; the figure that matters
is the ratio.

    source scripts/env.sh && python scripts/bench_log_throttle.py [--calls 2000] [--repeats 5] [--json]
"""

from __future__ import annotations

import sys
import time


def _parse(argv):
    from mmam_common.bench import bench_parser

    return bench_parser("bench_log_throttle", __doc__.splitlines()[0], "--calls", 10**6, 2000,
                        "calls per pass").parse_args(argv)


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.node import Node

    from mmam_common.bench import best_interleaved, print_figures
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

    best = best_interleaved({"rclpy_us": with_rclpy, "throttled_log_us": with_ours}, args.calls, args.repeats)
    best["ratio"] = best["rclpy_us"] / best["throttled_log_us"]
    node.destroy_node()
    rclpy.shutdown()
    print_figures(best, args.json,
                  f"suppressed warning, best of {args.repeats} x {args.calls}: rclpy throttle {best['rclpy_us']:.1f} us, "
                  f"ThrottledLog {best['throttled_log_us']:.2f} us ({best['ratio']:.0f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
