"""``rig_bench``: the real-time rig loop in several process layouts, interleaved, as ratios of one run.

::
    rig_bench [--runs N] [--mode M] [--duration S] [--variants A,B,...] [--out DIR] [--json]

Runs :func:`mmam_experiments.runners.run_rig.run_rig` (emulator, recorder and the loop's nodes over
loopback UDP, a strike, no injected faults) ``--runs`` times for each variant, the variants
interleaved run by run so that each sees the same machine load, and prints per variant the
median and [min, max] over the runs of: the sample-to-command latency p50, p99 and max the
bridge measured, the fraction of emulator ticks without a fresh command (late ticks), the
final |y| over the peak, the rms of y, and the loop's processes' CPU. The load average at each
run is printed with it: on a shared machine that is what the figures mean.

Variants (:data:`VARIANTS`): ``bare`` (the loop host's loop without ROS, ``bare_loop``: the
limit), ``loop_host`` (the ``run_rig`` default: the loop in a process of its own),
``loop_host_integrate_on_tick`` (the same with the emulator integrating each period at its tick,
the frame leaving after the integration: the emulator's order before issue 20's fix),
``loop_host_thread`` (the loop in a thread of the node's process, sharing its GIL with the
publishing thread), ``loop_host_thread_unpublished`` (the same, publishing nothing: what the
publishing thread costs the loop), ``loop_host_thread_switch_5ms`` (CPython's default switch
interval instead of the loop host's 0.2 ms: what the GIL's hand-over costs), ``composed``
(estimator, controller and bridge in one process, input queues ``qos.WALL_CLOCK_INPUT_DEPTH``
deep: the ``run_rig`` default before the loop host),
``composed_deep`` (the same, queues 200 deep), ``separate`` (one process per node, shallow
queues), ``separate_deep`` (one process per node, deep queues: the rig loop before composition).

The latency is ``results.json``'s ``loop_latency_ms`` (the loop host's arrival-to-send; the
bridge's ``command_latency`` for the node layouts), the deadline misses its
``deadline_miss_fraction``, the recorder drops the samples published and not in the bag.

Exit 0 when every run ended cleanly, 1 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmam_bag.reader import read_bag
from mmam_common.cli import ArgumentParser, add_standard_options, name_list, number_in, positive_seconds, print_json, run_tool
from mmam_common.ros import topics
from mmam_common.ros.node_main import parse_cpu_report
from mmam_common.ros.qos import LOOP_INPUT_DEPTH_MAX, WALL_CLOCK_INPUT_DEPTH
from mmam_controller.design import LQR_DESIGNS
from mmam_experiments.case import paper_case
from mmam_experiments.closed_loop import run_case
from mmam_experiments.runners.processes import COMPOSED_PROCESS
from mmam_experiments.runners.run_rig import LOOP_HOST_PROCESS, LOOP_NODES, SETTLE_S, rig_metrics, run_rig

__all__ = ["VARIANTS", "Variant", "summarise", "markdown", "run_bench", "main"]

_TAG = "rig_bench"
MAX_RUNS = 50


@dataclasses.dataclass(frozen=True)
class Variant:
    """A process layout of the loop: the nodes composed in one process, the input queue depth,
    the ``run_rig`` layout."""

    compose: tuple[str, ...]
    input_depth: int
    layout: str = "nodes"
    loop_params: tuple[tuple[str, Any], ...] = ()
    """Loop host parameters (``run_rig --loop-param``)."""
    integrate_on_tick: bool = False
    """The emulator integrates each period at its tick (``run_rig --integrate-on-tick``)."""

VARIANTS = {
    "bare": Variant((), WALL_CLOCK_INPUT_DEPTH, "bare"),
    "loop_host": Variant((), WALL_CLOCK_INPUT_DEPTH, "loop_host"),
    "loop_host_integrate_on_tick": Variant((), WALL_CLOCK_INPUT_DEPTH, "loop_host", integrate_on_tick=True),
    "loop_host_thread": Variant((), WALL_CLOCK_INPUT_DEPTH, "loop_host", (("loop_process", False),)),
    "loop_host_thread_unpublished": Variant((), WALL_CLOCK_INPUT_DEPTH, "loop_host",
                                            (("loop_process", False), ("publish", False))),
    "loop_host_thread_switch_5ms": Variant((), WALL_CLOCK_INPUT_DEPTH, "loop_host",
                                           (("loop_process", False), ("switch_interval_s", 0.005))),
    "composed": Variant(LOOP_NODES, WALL_CLOCK_INPUT_DEPTH),
    "composed_deep": Variant(LOOP_NODES, LOOP_INPUT_DEPTH_MAX),
    "separate": Variant((), WALL_CLOCK_INPUT_DEPTH),
    "separate_deep": Variant((), LOOP_INPUT_DEPTH_MAX),
}

FIGURES = ("latency_p50_ms", "latency_p99_ms", "latency_max_ms", "deadline_miss_fraction", "device_late_fraction",
           "late_tick_fraction",
           "final_over_peak", "rms_y_mm", "loop_cpu_share", "recorder_drops")


def _loop_cpu(logs: Path) -> float:
    """Sum of the CPU shares the loop's processes printed at exit (``mmam-cpu:`` lines), in cores."""
    total = 0.0
    for name in (*LOOP_NODES, COMPOSED_PROCESS, LOOP_HOST_PROCESS):
        path = logs / f"{name}.log"
        if not path.exists():
            continue
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            report = parse_cpu_report(line)
            if report is not None:
                total += report["cpu_s"] / max(report["wall_s"], 1e-9)
    return total


def _recorder_drops(results: dict[str, Any], run_dir: Path) -> int:
    """``mmam/accel`` samples missing from the bag between its first and last one: the 2 ms slots
    in that span less the samples recorded, less the frames the bridge did not publish (lost on
    the wire, late, duplicate) and the loop host's hand-off drops (counted apart). The span, since
    the recorder starts and stops on its own (the loop's first and last samples are not its to
    miss). 0 when nothing was recorded (the bare loop publishes nothing)."""

    bag = read_bag(run_dir / "bag", recover=True)
    accel = "/" + topics.SENSOR_ACCEL.lstrip("/")
    stamps = sorted({m.message.header.stamp.sec * 1_000_000_000 + m.message.header.stamp.nanosec
                     for m in bag.messages if m.topic in (accel, topics.SENSOR_ACCEL)})
    if len(stamps) < 2:
        return 0
    bridge = results["bridge"]
    frames = bridge["sensor_frames"]
    handoff = int((bridge.get("loop_host") or {}).get("channel", {}).get("dropped", 0))
    slots = round((stamps[-1] - stamps[0]) / 2_000_000) + 1
    return max(0, slots - len(stamps) - frames["lost"] - handoff)


def _device_late_fraction(emulator: dict[str, Any]) -> float:
    """The deadline misses put down to the emulator (its frame left half a period late or more:
    ``rig_emulator.DeadlineTrace``) per deadline tick: the part of the misses that is the
    emulator's, not the host's."""
    causes = (emulator.get("deadline_trace") or {}).get("misses_by_cause") or {}
    return float(causes.get("device_late", 0)) / max(1, int(emulator.get("deadline_ticks") or 0))


def figures(results: dict[str, Any], logs: Path) -> dict[str, float]:
    """The figures of one run (module docstring) from ``run_rig``'s results."""
    latency, metrics, emulator = results["loop_latency_ms"], results["metrics"], results["emulator"]
    return {
        "latency_p50_ms": float(latency["p50"]), "latency_p99_ms": float(latency["p99"]),
        "latency_max_ms": float(latency["max"]),
        "deadline_miss_fraction": float(results.get("deadline_miss_fraction") or 0.0),
        "device_late_fraction": _device_late_fraction(emulator),
        "recorder_drops": float(_recorder_drops(results, logs.parent)),
        "late_tick_fraction": float(emulator["late_ticks"]) / max(1, int(emulator["ticks"])),
        "final_over_peak": float(metrics["final_over_peak"]), "rms_y_mm": 1e3 * float(metrics["rms_y_m"]),
        "loop_cpu_share": _loop_cpu(logs),
    }


def summarise(runs: Sequence[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per figure: median, min and max over ``runs`` (each a :func:`figures` dict)."""
    return {k: {"median": statistics.median(r[k] for r in runs), "min": min(r[k] for r in runs),
                "max": max(r[k] for r in runs)} for k in FIGURES}


def markdown(summary: dict[str, dict[str, dict[str, float]]], loads: Sequence[float], runs: int) -> str:
    """The table: one row per variant, ``median [min, max]`` over the runs."""
    head = ("| variant (runs: " + str(runs) + ") | latency p50 [ms] | p99 [ms] | max [ms] | deadline misses | "
            "of them the emulator's | emulator late ticks | final \\|y\\| / peak | rms y [mm] | loop CPU [cores] | "
            "recorder drops |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|---|"]
    formats = {"late_tick_fraction": "{:.1%}", "deadline_miss_fraction": "{:.2%}", "device_late_fraction": "{:.2%}",
               "final_over_peak": "{:.3f}",
               "loop_cpu_share": "{:.2f}", "recorder_drops": "{:.0f}", "latency_p99_ms": "{:.2f}",
               "latency_max_ms": "{:.2f}"}
    for name, stats in summary.items():
        cells = []
        for key in FIGURES:
            fmt = formats.get(key, "{:.2f}" if key in ("latency_p50_ms", "rms_y_mm") else "{:.1f}")
            s = stats[key]
            cells.append(f"{fmt.format(s['median'])} [{fmt.format(s['min'])}, {fmt.format(s['max'])}]")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Load average (1 min) at the runs: {min(loads):.1f}-{max(loads):.1f}.")
    return "\n".join(lines) + "\n"


REFERENCE_SEEDS = 10
"""Sensor-noise seeds of the core loop's reference rms (``--reference-seeds``)."""


def core_reference(mode: str, seeds: int = REFERENCE_SEEDS, *, settle_s: float = SETTLE_S,
                   duration_s: float = 4.5) -> dict[str, Any]:
    """The rms y [mm] of the rig's impulse case in the core loop (``closed_loop.run_case``) over
    ``seeds`` sensor-noise seeds: the paper case's seeds (1, 2, 3) and then (1 + 3k, 2 + 3k, 3 + 3k).

    The case is the rig run's, not the paper figure's: the strike ``settle_s`` after the
    control starts, the metrics of :func:`~mmam_experiments.runners.run_rig.rig_metrics` over
    ``[strike - 0.5 s, strike + duration_s]``, as ``run_rig`` reports them. The rms is set by
    where stiction holds the slide after the strike, so a rig run is one more draw of it and is
    compared with this spread, not with one seed's value."""
    base = paper_case(mode, strike_time_s=settle_s, duration_s=settle_s + duration_s)
    rms = []
    for k in range(seeds):
        case = dataclasses.replace(base, lvdt_seed=1 + 3 * k, accel_seed=2 + 3 * k, vision_seed=3 + 3 * k)
        s = run_case(case).series
        truth = {"t_s": s["t"], "tip_position": s["y"], "stroke": s["stroke"], "base_position": s["base_position"],
                 "coil_command": s["coil_voltage"], "base_command": s["base_voltage"],
                 "stroke_at_stop": s["stroke_at_stop"], "watchdog": np.zeros(len(s["t"]))}
        rms.append(1e3 * float(rig_metrics(truth, settle_s)["rms_y_m"]))
    return {"seeds": seeds, "settle_s": settle_s, "rms_y_mm": rms, "paper_seeds_rms_y_mm": rms[0],
            "median": statistics.median(rms), "min": min(rms), "max": max(rms)}


def run_bench(variants: Sequence[str], runs: int, out: Path, *, mode: str = "mmam", duration_s: float = 4.5,
              log: Callable[[str], object] = print) -> tuple[dict[str, Any], list[str]]:
    """Run every variant ``runs`` times, interleaved; (report, errors)."""
    per_variant: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    loads: list[float] = []
    errors: list[str] = []
    for index in range(runs):
        for name in variants:
            variant = VARIANTS[name]
            run_dir = out / f"{name}_{index}"
            loads.append(os.getloadavg()[0])
            results, run_errors = run_rig(mode, run_dir, duration_s=duration_s, log=lambda _line: None,
                                          compose=variant.compose, input_depth=variant.input_depth,
                                          layout=variant.layout, loop_host_params=dict(variant.loop_params),
                                          integrate_on_tick=variant.integrate_on_tick)
            if run_errors or "metrics" not in results:
                errors += [f"{name} run {index}: {e}" for e in run_errors or ["no metrics"]]
                continue
            per_variant[name].append(figures(results, run_dir / "logs"))
            f = per_variant[name][-1]
            log(f"{_TAG}: {name} run {index + 1}/{runs}: latency p50 {f['latency_p50_ms']:.2f} ms, p99 "
                f"{f['latency_p99_ms']:.2f} ms; deadline misses {f['deadline_miss_fraction']:.2%}; rms y "
                f"{f['rms_y_mm']:.2f} mm; load {loads[-1]:.1f}")
    summary = {name: summarise(r) for name, r in per_variant.items() if r}
    report = {"mode": mode, "duration_s": duration_s, "runs": runs, "loads": loads, "summary": summary,
              "runs_by_variant": per_variant}
    return report, errors


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog=_TAG, description="The rig loop in several process layouts, interleaved.")
    p.add_argument("--runs", type=number_in(1, MAX_RUNS, integer=True), default=3, metavar="N",
                   help=f"runs per variant; [1, {MAX_RUNS}] (3)")
    p.add_argument("--mode", default="mmam", choices=LQR_DESIGNS)
    p.add_argument("--duration", type=positive_seconds, default=4.5, metavar="S", help="run after the strike [s] (4.5)")
    p.add_argument("--variants", type=name_list(tuple(VARIANTS)), default=tuple(VARIANTS), metavar="A,B,...",
                   help=f"of {','.join(VARIANTS)} (all)")
    p.add_argument("--reference-seeds", type=number_in(0, 200, integer=True), default=REFERENCE_SEEDS, metavar="N",
                   help=f"the core loop's rms over N sensor-noise seeds beside the table; 0: none; [0, 200] "
                        f"({REFERENCE_SEEDS})")
    add_standard_options(p, "out", "json", out="", out_holds="the runs (default: a temporary one, removed)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``rig_bench``."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return run_tool(_TAG, lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="rig_bench_") as scratch:
        out = Path(args.out) if args.out else Path(scratch)
        report, errors = run_bench(args.variants, args.runs, out, mode=args.mode, duration_s=args.duration,
                                   log=lambda s: print(s, file=sys.stderr))
    if args.reference_seeds:
        report["core_reference"] = core_reference(args.mode, args.reference_seeds, duration_s=args.duration)
    if args.json:
        if print_json(report, _TAG, sort_keys=True):
            return 1
    elif report["summary"]:
        print(markdown(report["summary"], report["loads"], args.runs), end="")
        if "core_reference" in report:
            ref = report["core_reference"]
            print(f"Core loop (closed_loop.run_case, the rig's case: strike {ref['settle_s']:g} s after the start, "
                  f"{ref['seeds']} sensor-noise seeds): rms y {ref['median']:.2f} [{ref['min']:.2f}, {ref['max']:.2f}] mm; "
                  f"the paper case's seeds {ref['paper_seeds_rms_y_mm']:.2f} mm.")
    for error in errors:
        print(f"{_TAG}: ERROR: {error}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
