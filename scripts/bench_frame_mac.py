#!/usr/bin/env python3
"""Benchmark: the cost of authenticated (version-2) frames against plain (version-1) frames.

Times, per frame, the host's work on one sensor frame (decode) and one command frame (encode),
for version 1 (CRC-32) and version 2 (keyed BLAKE2s-64), interleaved in the same process; the
figures that matter are the added microseconds against the 2 ms period, and the ratio.

    source scripts/env.sh && python scripts/bench_frame_mac.py [--frames 20000] [--repeats 5] [--json]
"""

from __future__ import annotations

import sys
import time

from mmam_bridge.protocol import CommandFrame, FrameKey, Kind, SensorFrame, decode, encode
from mmam_common.bench import bench_parser, best_interleaved, print_figures


def _parse(argv):
    return bench_parser("bench_frame_mac", __doc__.splitlines()[0], "--frames", 10**7, 20_000,
                        "frames per pass").parse_args(argv)


def _host_work(n: int, key: FrameKey | None) -> float:
    """Seconds per frame: decode a sensor frame and encode the command answering it."""
    boot = 0x5EED if key is not None else None
    data = [encode(SensorFrame(k, k * 2_000_000, 0.01 * k, -0.5, k, 0, boot), key) for k in range(256)]
    start = time.perf_counter()
    for k in range(n):
        frame = decode(data[k & 255], Kind.SENSOR, key)
        encode(CommandFrame(k, frame.seq, 1.0, -1.0, 1, boot), key)  # type: ignore[union-attr]
    return (time.perf_counter() - start) / n


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    key = FrameKey(bytes(range(32)))
    best = best_interleaved({"v1_us": lambda n: _host_work(n, None), "v2_us": lambda n: _host_work(n, key)},
                            args.frames, args.repeats)
    best["added_us"] = best["v2_us"] - best["v1_us"]
    best["added_fraction_of_period"] = best["added_us"] / 2000.0
    best["ratio"] = best["v2_us"] / best["v1_us"]
    print_figures(best, args.json,
                  f"per frame (decode sensor + encode command): v1 {best['v1_us']:.2f} us, v2 {best['v2_us']:.2f} us; "
                  f"added {best['added_us']:.2f} us = {100 * best['added_fraction_of_period']:.3f} % of the 2 ms period")
    return 0


if __name__ == "__main__":
    sys.exit(main())
