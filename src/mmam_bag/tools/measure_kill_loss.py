"""Measure what a SIGKILLed recorder loses (docs/bags.md, "Crash safety").

Starts the real recorder (scripts/ros2run) on a fresh ROS domain, publishes TipAcceleration
samples every ~2 ms for ``--seconds``, SIGKILLs it, reads the bag back with
``recover=True`` and prints how old the oldest lost message was at the kill.

    python src/mmam_bag/tools/measure_kill_loss.py [--runs 3] [--seconds 2] [--storage mcap] [--json]
"""

from __future__ import annotations

import importlib.util
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from mmam_bag.reader import read_messages
from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json
from mmam_testing.graph_harness import GraphHarness, next_domain_id

HERE = Path(__file__).resolve().parent


def _helpers():
    spec = importlib.util.spec_from_file_location("recorder_helpers", HERE.parent / "test" / "test_recorder_process.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def measure(storage: str, seconds: float) -> dict:
    helpers = _helpers()
    bag = Path(tempfile.mkdtemp(prefix="mmam_kill_")) / "bag"
    domain = next_domain_id()
    recorder = helpers.start_recorder(bag, domain, storage)
    with GraphHarness(domain_id=domain) as harness:
        publisher, cls = helpers.accel_publisher(harness)
        helpers.wait_for_subscriber(harness, publisher, recorder)
        published_at, start, k = [], time.time_ns(), 0
        while time.time_ns() - start < seconds * 1e9:
            helpers.publish(publisher, cls, k)
            published_at.append(time.time_ns())
            k += 1
            time.sleep(0.002)
        kill = time.time_ns()
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait()
    recovered = {int(m.message.acceleration) for m in read_messages(bag, recover=True)}
    lost = [i for i in range(len(published_at)) if i not in recovered]
    return {
        "storage": storage,
        "published": len(published_at),
        "recovered": len(recovered),
        "lost": len(lost),
        "oldest_lost_age_ms": (kill - published_at[lost[0]]) / 1e6 if lost else 0.0,
    }


def main(argv=None) -> int:
    parser = ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=number_in(1, 100, integer=True), default=3, help="kills; [1, 100] (3)")
    parser.add_argument("--seconds", type=number_in(0.0, 600.0, "s", low_open=True), default=2.0,
                        help="publishing before each kill; (0, 600] s (2)")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    add_standard_options(parser, "json")
    args = parser.parse_args(argv)
    results = [measure(args.storage, args.seconds) for _ in range(args.runs)]
    if args.json:
        return print_json({"runs": results}, "measure_kill_loss")
    else:
        for r in results:
            print(f"{r['storage']}: published {r['published']}, recovered {r['recovered']}, lost {r['lost']}, "
                  f"oldest lost {r['oldest_lost_age_ms']:.0f} ms before the kill")
    return 0


if __name__ == "__main__":
    sys.exit(main())
