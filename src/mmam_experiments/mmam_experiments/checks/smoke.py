"""``smoke``: the main job in miniature, for CI: the three modes as separate processes.

::

    smoke [--duration 1.5] [--out DIR] [--json]

For each of ``base``, ``base_integral`` and ``mmam`` (the paper's weights, the tip struck at
0.5 s) it runs the seven-process graph (:func:`mmam_experiments.runners.run_graph.run_graph_case`, ``mmam/beam``
recorded as the demo records it) for ``--duration`` seconds of simulated time, then checks the
bag with ``bag_check``'s checks (corruption and lockstep completeness: every per-step topic has
every step), that it holds ``mmam/beam`` drawings, and the controller status for watchdog trips.
It fails (exit 1, one ``smoke: ERROR:`` line each) on a node that hangs or exits with an error,
a lost message, a missing drawing, or a watchdog trip.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_bag.completeness import check_bag_completeness
from mmam_bag.reader import inspect_bag
from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.ros import shutdown, topics
from mmam_controller.design import LQR_DESIGNS
from mmam_experiments.analysis import AnalysisError, analyze_bag
from mmam_experiments.case import paper_case
from mmam_experiments.runners.processes import STOP_BOUND_S, repo_root
from mmam_experiments.runners.run_graph import run_graph_case

__all__ = ["smoke_mode", "main"]


def smoke_mode(mode: str, out: Path, duration_s: float) -> dict[str, Any]:
    """Run one mode through the graph and check it; ``errors`` lists every failure."""
    run_dir = out / mode
    if run_dir.exists():
        shutil.rmtree(run_dir)
    case = paper_case(mode, duration_s=duration_s)
    result = run_graph_case(case, run_dir, timeout_s=300.0, log=lambda line: print(line, file=sys.stderr), record_beam=True)
    errors = list(result.errors)
    report: dict[str, Any] = {"mode": mode, "wall_s": round(result.wall_s, 2),
                              "slowest_exit_s": round(max((e.seconds for e in result.exits.values()), default=0.0), 3)}
    if result.bag.exists():
        contents = inspect_bag(result.bag)
        completeness = check_bag_completeness(contents)
        errors += [f"bag: {p}" for p in list(contents.problems) + list(completeness.problems)]
        if not completeness.lockstep:
            errors.append(f"bag: not recognised as a lockstep bag ({completeness.reason})")
        report["messages"] = len(contents.messages)
        report["beam_drawings"] = sum(1 for m in contents.messages if m.topic == "/" + topics.BEAM)
        if not report["beam_drawings"]:
            errors.append(f"bag: no /{topics.BEAM} drawings (the beam_view node published none)")
        report["steps"] = completeness.steps
        try:
            metrics = analyze_bag(result.bag)
            report["watchdog_steps"] = metrics["watchdog_steps"]
            report["peak_y_m"] = metrics["peak_y_m"]
            if metrics["watchdog_steps"]:
                errors.append(f"the controller watchdog zeroed {metrics['watchdog_steps']} steps (an input stalled)")
        except AnalysisError as exc:
            errors.append(f"analysis: {exc}")
    else:
        errors.append(f"no bag at {result.bag}")
    report["errors"] = errors
    return report


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="smoke", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=number_in(0.5, 60.0, "s", low_open=True), default=1.5, metavar="S",
                        help="simulated time per mode; (0.5, 60] s: the strike is at 0.5 s (1.5)")
    add_standard_options(parser, "out", "json", out_holds="one run directory per design (default output/smoke)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``smoke``."""
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=STOP_BOUND_S + 3.0)
    out = Path(args.out) if args.out else repo_root() / "output" / "smoke"
    out.mkdir(parents=True, exist_ok=True)

    def work() -> int:
        reports = [smoke_mode(mode, out, args.duration) for mode in LQR_DESIGNS]
        failed = [r for r in reports if r["errors"]]
        if args.json and print_json({"ok": not failed, "modes": reports}, "smoke"):
            return 1
        for report in reports:
            for line in report["errors"]:
                print(f"smoke: ERROR: {report['mode']}: {line}", file=sys.stderr)
            if not report["errors"]:
                print(f"smoke: {report['mode']}: ok, {report.get('steps')} steps, {report.get('messages')} messages, "
                      f"slowest exit {report['slowest_exit_s']:.2f} s, {report['wall_s']:.1f} s wall", file=sys.stderr)
        return 1 if failed else 0
    return run_tool("smoke", work)


if __name__ == "__main__":
    raise SystemExit(main())
