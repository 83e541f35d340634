#!/usr/bin/env python3
"""Benchmark: the cost of authenticated (version-2) frames against plain (version-1) frames.

Times, per frame, the host's work on one sensor frame (decode) and one command frame (encode),
for version 1 (CRC-32) and version 2 (keyed BLAKE2s-64), interleaved in the same process; the
figures that matter are the added microseconds against the 2 ms period, and the ratio.

    source scripts/env.sh && python scripts/bench_frame_mac.py [--frames 20000] [--repeats 5] [--json]
"""

from __future__ import annotations

import json
import sys
import time

from mmam_bridge.protocol import CommandFrame, FrameKey, Kind, SensorFrame, decode, encode
from mmam_common.cli import ArgumentParser, add_standard_options, number_in


def _parse(argv):
    parser = ArgumentParser(prog="bench_frame_mac", description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=number_in(100, 10**7, integer=True), default=20_000, help="frames per pass")
    parser.add_argument("--repeats", type=number_in(1, 100, integer=True), default=5, help="interleaved passes")
    add_standard_options(parser, "json")
    return parser.parse_args(argv)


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
    best = {"v1_us": float("inf"), "v2_us": float("inf")}
    for _ in range(args.repeats):
        best["v1_us"] = min(best["v1_us"], 1e6 * _host_work(args.frames, None))
        best["v2_us"] = min(best["v2_us"], 1e6 * _host_work(args.frames, key))
    best["added_us"] = best["v2_us"] - best["v1_us"]
    best["added_fraction_of_period"] = best["added_us"] / 2000.0
    best["ratio"] = best["v2_us"] / best["v1_us"]
    if args.json:
        print(json.dumps(best))
    else:
        print(f"per frame (decode sensor + encode command): v1 {best['v1_us']:.2f} us, v2 {best['v2_us']:.2f} us; "
              f"added {best['added_us']:.2f} us = {100 * best['added_fraction_of_period']:.3f} % of the 2 ms period")
    return 0


if __name__ == "__main__":
    sys.exit(main())
