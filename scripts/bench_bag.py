#!/usr/bin/env python3
"""Benchmark of mmam_bag against rosbags 0.11.9 in the same run (ratios, not absolute speed).

Writes the same stream of CDR messages (PlantState with 4 modes + TipAcceleration, one
of each per 2 ms step) with rosbags' rosbag2 Writer (baseline, not crash-safe) and with
mmam_bag's BagWriter (MCAP with 0.25 s chunk flush + fsync, and sqlite3 with 0.25 s
commits), then reads each bag back with rosbags' AnyReader and mmam_bag's checked
read_messages. Every write is checked to read back identically before timing counts.

    python scripts/bench_bag.py [--steps 20000] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from mmam_common.cli import add_standard_options


def make_stream(steps: int):
    import numpy as np

    from mmam_bag.typestore import get_typestore, stamped_header

    store = get_typestore()
    plant = store.types["mmam_msgs/msg/PlantState"]
    accel = store.types["mmam_msgs/msg/TipAcceleration"]
    rng = np.random.default_rng(3)
    stream = []
    for k in range(steps):
        v = rng.normal(size=16)
        p = plant(stamped_header(k * 2_000_000, "base"), *v[:9], v[9:13].copy(), v[12:16].copy(), *rng.normal(size=4),
                  False, False, False)
        a = accel(stamped_header(k * 2_000_000, "tip"), float(v[0]))
        stream.append(("/mmam/truth", "mmam_msgs/msg/PlantState", k * 2_000_000, bytes(store.serialize_cdr(p, p.__msgtype__))))
        data = bytes(store.serialize_cdr(a, a.__msgtype__))
        stream.append(("/mmam/accel", "mmam_msgs/msg/TipAcceleration", k * 2_000_000 + 1, data))
    return stream


def write_rosbags(path: Path, stream, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from mmam_bag.typestore import get_typestore

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    connections = {}
    for topic, msgtype, _t, _d in stream[:2]:
        connections[topic] = writer.add_connection(topic, msgtype, typestore=get_typestore())
    for topic, _msgtype, timestamp, data in stream:
        writer.write(connections[topic], timestamp, data)
    writer.close()


def write_mmam(path: Path, stream, storage: str) -> None:
    from mmam_bag.writer import BagWriter

    with BagWriter(path, storage=storage) as writer:
        for topic, msgtype, _t, _d in stream[:2]:
            writer.add_topic(topic, msgtype)
        for topic, _msgtype, timestamp, data in stream:
            writer.write(topic, timestamp, data)


def read_rosbags(path: Path) -> list:
    from rosbags.highlevel import AnyReader

    from mmam_bag.typestore import get_typestore

    with AnyReader([path], default_typestore=get_typestore()) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


def read_mmam(path: Path) -> list:
    from mmam_bag.reader import read_messages

    return [(m.topic, m.timestamp_ns, m.rawdata) for m in read_messages(path)]


def timed(function, *args) -> float:
    start = time.perf_counter()
    function(*args)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="mmam_bag vs rosbags: write and read time ratios")
    parser.add_argument("--steps", type=int, default=20000, help="2 ms steps (2 messages each)")
    parser.add_argument("--repeats", type=int, default=3)
    add_standard_options(parser, "json")
    args = parser.parse_args(argv)
    if args.steps < 10 or args.repeats < 1:
        print("error: --steps must be >= 10 and --repeats >= 1", file=sys.stderr)
        return 2
    stream = make_stream(args.steps)
    expected = sorted((topic, t, d) for topic, _m, t, d in stream)
    results = {}
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        for storage in ("mcap", "sqlite3"):
            times = {"write_rosbags": [], "write_mmam": [], "read_rosbags": [], "read_mmam": []}
            for repeat in range(args.repeats):
                a, b = root / f"r_{storage}_{repeat}", root / f"m_{storage}_{repeat}"
                times["write_rosbags"].append(timed(write_rosbags, a, stream, storage))
                times["write_mmam"].append(timed(write_mmam, b, stream, storage))
                for bag in (a, b):
                    if sorted(read_mmam(bag)) != expected or sorted(read_rosbags(bag)) != expected:
                        print(f"error: {bag} does not read back what was written", file=sys.stderr)
                        return 1
                times["read_rosbags"].append(timed(read_rosbags, b))
                times["read_mmam"].append(timed(read_mmam, b))
            median = {k: statistics.median(v) for k, v in times.items()}
            results[storage] = {
                "messages": len(stream),
                **{f"{k}_s": v for k, v in median.items()},
                "write_ratio_mmam_over_rosbags": median["write_mmam"] / median["write_rosbags"],
                "read_ratio_mmam_over_rosbags": median["read_mmam"] / median["read_rosbags"],
            }
    if args.json:
        print(json.dumps(results))
    else:
        for storage, r in results.items():
            print(
                f"{storage}: {r['messages']} messages; write mmam {r['write_mmam_s']:.3f} s / rosbags "
                f"{r['write_rosbags_s']:.3f} s = {r['write_ratio_mmam_over_rosbags']:.2f}; read (checked) mmam "
                f"{r['read_mmam_s']:.3f} s / AnyReader {r['read_rosbags_s']:.3f} s = {r['read_ratio_mmam_over_rosbags']:.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
