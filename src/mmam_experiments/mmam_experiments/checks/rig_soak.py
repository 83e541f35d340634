"""``rig_soak``: one long ``run_rig`` under injected faults, with its memory and clock watched.

::

    rig_soak [--minutes M] [--loss P] [--corrupt P] [--reorder P] [--jitter S] [--sample-period S]
             [--max-bag-duration S] [--mode M] [--out DIR] [--json]

Runs :func:`mmam_experiments.runners.run_rig.run_rig` (the loop host against the emulator, the
strike at the start) for ``--minutes`` with the faults given (default 5 % loss, 1 % corruption,
1 % reordering, 0.5 ms jitter on the sensor frames), and meanwhile samples every
``--sample-period`` seconds the resident memory of every process of the run (this process's
descendants, read from ``/proc``). Afterwards it reads the run's frame log and replays the
device frames' times through a fresh :class:`~mmam_bridge.clock_map.ClockMapper` to follow the
clock map's offset over the run, and finds the longest gap between two sensor frames' arrivals.

It checks (the bounds stated in docs/reliability.md, "Rig soak", with their reasons):

* **memory flat**: each process's resident memory grows by less than :data:`RSS_GROWTH_BOUND_MB`
  from the first sample after :data:`WARM_UP_S` to the last;
* **clock bounded**: after :data:`WARM_UP_S`, the offset the clock map uses moves within
  :data:`OFFSET_RANGE_BOUND_MS`;
* **no disarm**: the bridge ends armed. A disarm makes the run a failed run (``run_rig``'s
  rule), reported with the longest sensor gap that explains it;
* **counts reconciled**: the bridge's duplicate, late, dropped and lost counts against what the
  emulator injected (``run_rig``'s ``counts_check``; the injector's faults exclude one another):
  each bridge count equals the injected one, less at most the frames the bridge could not see
  (sent after its last received one, or still held for reordering at the end).

Exit 0 when every check held, 1 otherwise (each failed check on one line), 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_bridge.clock_map import ClockMapper
from mmam_bridge.frame_log import DEVICE_TO_HOST, read_frame_log
from mmam_bridge.protocol import FrameKey, Kind, SensorFrame, decode, load_key
from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, probability, run_tool
from mmam_controller.design import LQR_DESIGNS
from mmam_experiments.runners.run_rig import MAX_FRAME_DELAY_S, run_rig

__all__ = ["RSS_GROWTH_BOUND_MB", "OFFSET_RANGE_BOUND_MS", "ProcessSampler", "clock_track", "soak_checks",
           "run_soak", "main"]

_TAG = "rig_soak"

RSS_GROWTH_BOUND_MB = 20.0
"""Largest growth of one process's resident memory after the warm-up [MB]: the lockstep soak's
bound (docs/reliability.md). Every buffer on the loop's path is bounded (latency windows of
20 000, drop-oldest hand-offs, histograms of fixed bins); a leak of one 24-byte object per
frame (810 000 frames in 27 minutes: 19 MB) is about the least this check catches. The
recorder's MCAP writer keeps one chunk index per chunk for the file's summary (0.95 KB each
with 10 channels, measured with tracemalloc; a chunk every ``flush_period``, 0.25 s): 6 MB in
27 minutes, within the bound,
and the reason a recording of many hours grows (docs/reliability.md, "Limitations")."""
OFFSET_RANGE_BOUND_MS = 1.0
"""Range of the clock map's offset after the first minute [ms]: half a period. A stamp error
below half a period cannot put a sample in its neighbour's slot."""
WARM_UP_S = 180.0
"""The first three minutes are not in the memory and clock checks: start-up's allocations and the
clock map's first fits. Three, not one: in the first 30-minute soak (docs/reliability.md) the
recorder grew 77 -> 90 MB over its first three minutes (DDS discovery of the run's topics, the
writer's buffers), then 8.8 MB over the next 27."""


class ProcessSampler:
    """Every ``period_s``, the resident memory of this process's descendants (``/proc``), by
    process: ``{pid: (name, [(t_s, rss_mb), ...])}``."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.samples: dict[int, tuple[str, list[tuple[float, float]]]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._start = time.monotonic()

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def sample(self) -> None:
        t = time.monotonic() - self._start
        for pid, name, rss_mb in descendants(os.getpid()):
            self.samples.setdefault(pid, (name, []))[1].append((t, rss_mb))


def descendants(root: int) -> list[tuple[int, str, float]]:
    """(pid, name, resident memory [MB]) of every descendant of ``root``, from ``/proc``."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            parents[int(entry)] = int(fields[1])
        except (OSError, IndexError, ValueError):
            continue
    out = []
    for pid in parents:
        p, depth = pid, 0
        while p in parents and p != root and depth < 64:
            p, depth = parents[p], depth + 1
        if p != root or pid == root:
            continue
        try:
            status = Path(f"/proc/{pid}/status").read_text(encoding="ascii", errors="replace")
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        rss = next((line.split()[1] for line in status.splitlines() if line.startswith("VmRSS:")), None)
        if rss is None:
            continue
        name = _process_name(cmdline)
        out.append((pid, name, int(rss) / 1024.0))
    return out


def _process_name(cmdline: list[bytes]) -> str:
    """The program a command line runs: the script after the interpreter, or ``-m`` module."""
    words = [w.decode("utf-8", "replace") for w in cmdline if w]
    for i, word in enumerate(words[1:], 1):
        if word == "-m" and i + 1 < len(words):
            return words[i + 1]
        if not word.startswith("-"):
            return Path(word).name
    return Path(words[0]).name if words else "?"


def clock_track(log: str | Path, key_file: str | None = None, every_s: float = 5.0) -> dict[str, Any]:
    """The clock map's offset over a run, from its frame log: each sensor frame's device time and
    arrival observed by a fresh :class:`ClockMapper` in the log's order, the offset the stamps
    use sampled every ``every_s`` of device time; and the longest gap between two sensor
    frames' arrivals [ms] (with the arrival time of its end)."""
    key = FrameKey(load_key(key_file)) if key_file else None
    mapper = ClockMapper()
    track: list[tuple[float, float]] = []
    next_sample_ns = 0
    last_arrival: int | None = None
    gap = (0, 0)
    first_device: int | None = None
    for record in read_frame_log(log):
        if record.direction != DEVICE_TO_HOST:
            continue
        frame = decode(record.data, Kind.SENSOR, key)
        if not isinstance(frame, SensorFrame):
            continue  # foreign, corrupt: the bridge dropped it too
        mapper.observe(frame.device_time_ns, record.t_ns)
        if last_arrival is not None and record.t_ns - last_arrival > gap[0]:
            gap = (record.t_ns - last_arrival, record.t_ns)
        last_arrival = record.t_ns
        first_device = frame.device_time_ns if first_device is None else first_device
        if frame.device_time_ns >= next_sample_ns:
            next_sample_ns = frame.device_time_ns + int(every_s * 1e9)
            offset_ms = (mapper.map_only(frame.device_time_ns) - frame.device_time_ns) * 1e-6
            track.append(((frame.device_time_ns - first_device) * 1e-9, offset_ms))
    return {"offset_ms": track, "longest_sensor_gap_ms": gap[0] * 1e-6, "longest_gap_end_ns": gap[1]}


def soak_checks(results: dict[str, Any], samples: dict[int, tuple[str, list[tuple[float, float]]]],
                clock: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The module docstring's checks: (figures, failures)."""
    failures: list[str] = []
    memory = {}
    for pid, (name, series) in sorted(samples.items()):
        after = [(t, rss) for t, rss in series if t >= WARM_UP_S]
        if len(after) < 2:
            continue
        growth = after[-1][1] - after[0][1]
        memory[f"{name}[{pid}]"] = {"first_mb": after[0][1], "last_mb": after[-1][1], "peak_mb": max(r for _, r in after),
                                    "growth_mb": growth, "samples": len(series)}
        if growth >= RSS_GROWTH_BOUND_MB:
            failures.append(f"memory: {name} (pid {pid}) grew {growth:.1f} MB after the warm-up "
                            f"(bound {RSS_GROWTH_BOUND_MB:g} MB)")
    offsets = [o for t, o in clock["offset_ms"] if t >= WARM_UP_S]
    offset_range = (max(offsets) - min(offsets)) if offsets else float("nan")
    if offsets and offset_range >= OFFSET_RANGE_BOUND_MS:
        failures.append(f"clock: the offset moved {offset_range:.3f} ms after the warm-up (bound {OFFSET_RANGE_BOUND_MS:g} ms)")
    if results.get("failed"):
        failures.append(f"disarmed: {results.get('failure')} (longest gap between sensor frames "
                        f"{clock['longest_sensor_gap_ms']:.1f} ms)")
    counts = results.get("counts_check") or {}
    # Frames sent after the bridge's last one (unseen) and a frame the injector still held at
    # the end were never the bridge's to count: the only allowed difference.
    slack = int(counts.get("unseen", 0)) + int((results.get("emulator") or {}).get("sensor_held_at_end", 0))
    for name in ("duplicate", "late", "corrupt_dropped", "lost"):
        bridge, injected = counts.get(name, (0, 0))
        if not 0 <= injected - bridge <= slack:
            failures.append(f"counts: the bridge counted {bridge} {name} against {injected} injected "
                            f"(allowed: up to {slack} fewer, the frames it could not see)")
    figures = {"memory": memory, "offset_range_ms": offset_range, "longest_sensor_gap_ms": clock["longest_sensor_gap_ms"],
               "counts_check": counts, "deadline_miss_fraction": results.get("deadline_miss_fraction"),
               "loop_latency_ms": results.get("loop_latency_ms"), "failed": results.get("failed"),
               "failure": results.get("failure"),
               "bounds": {"rss_growth_mb": RSS_GROWTH_BOUND_MB, "offset_range_ms": OFFSET_RANGE_BOUND_MS,
                          "warm_up_s": WARM_UP_S}}
    return figures, failures


def run_soak(out: Path, minutes: float, faults: dict[str, float], *, mode: str = "mmam", sample_period_s: float = 10.0,
             log: Any = print, max_bag_duration_s: float | None = None) -> tuple[dict[str, Any], list[str]]:
    """One soak (module docstring): (report, failures). ``max_bag_duration_s``: the recorder's
    split period [s] (None: the recorder's default)."""
    sampler = ProcessSampler(sample_period_s)
    sampler.start()
    recorder = {} if max_bag_duration_s is None else {"max_bag_duration": float(max_bag_duration_s)}
    try:
        results, errors = run_rig(mode, out, duration_s=60.0 * minutes, faults=faults, log=log,
                                  recorder_params=recorder)
    finally:
        sampler.stop()
    clock = clock_track(out / "frames.log")
    figures, failures = soak_checks(results, sampler.samples, clock)
    report = {"minutes": minutes, "faults": faults, "mode": mode, **figures, "clock_offset_ms": clock["offset_ms"],
              "rss_mb": {f"{name}[{pid}]": series for pid, (name, series) in sampler.samples.items()}}
    return report, [*errors, *failures]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog=_TAG, description="A long run_rig under faults, memory and clock watched.")
    p.add_argument("--minutes", type=number_in(0.5, 600.0, "min"), default=30.0, metavar="M",
                   help="length of the run after the strike; [0.5, 600] min (30)")
    p.add_argument("--loss", type=probability, default=0.05, metavar="P", help="sensor-frame loss (0.05)")
    p.add_argument("--corrupt", type=probability, default=0.01, metavar="P", help="sensor-frame corruption (0.01)")
    p.add_argument("--reorder", type=probability, default=0.01, metavar="P", help="sensor-frame reordering (0.01)")
    p.add_argument("--jitter", type=number_in(0.0, MAX_FRAME_DELAY_S, "s"), default=0.0005, metavar="S",
                   help=f"sensor-frame jitter 0..S; [0, {MAX_FRAME_DELAY_S:g}] s (0.0005)")
    p.add_argument("--sample-period", type=number_in(1.0, 600.0, "s"), default=10.0, metavar="S",
                   help="memory sampled every S seconds; [1, 600] (10)")
    p.add_argument("--max-bag-duration", type=number_in(0.0, 86400.0, "s"), default=None, metavar="S",
                   help="the recorder's bag split period; [0, 86400] s, 0: one file (the recorder's default, 600)")
    p.add_argument("--mode", default="mmam", choices=LQR_DESIGNS, help="controller mode (mmam)")
    add_standard_options(p, "out", "json", out="", out_holds="the run (default: a temporary one, removed)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``rig_soak``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run_tool(_TAG, lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    faults = {"loss": args.loss, "corrupt": args.corrupt, "reorder": args.reorder, "jitter": args.jitter}
    faults = {k: v for k, v in faults.items() if v}
    with tempfile.TemporaryDirectory(prefix="rig_soak_") as scratch:
        out = Path(args.out) if args.out else Path(scratch) / "run"
        report, failures = run_soak(out, args.minutes, faults, mode=args.mode, sample_period_s=args.sample_period,
                                    log=lambda s: print(s, file=sys.stderr), max_bag_duration_s=args.max_bag_duration)
    if args.json:
        if print_json(report, _TAG, sort_keys=True):
            return 1
    else:
        for name, m in report["memory"].items():
            print(f"memory {name}: {m['first_mb']:.1f} -> {m['last_mb']:.1f} MB (growth {m['growth_mb']:+.1f} MB, "
                  f"peak {m['peak_mb']:.1f})")
        print(f"clock offset range after the warm-up: {report['offset_range_ms']:.3f} ms; longest gap between sensor "
              f"frames {report['longest_sensor_gap_ms']:.1f} ms")
        print(f"counts (bridge, injected): {report['counts_check']}")
        print(f"deadline misses {report['deadline_miss_fraction']}, loop latency {report['loop_latency_ms']}")
    for failure in failures:
        print(f"{_TAG}: FAILED: {failure}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
