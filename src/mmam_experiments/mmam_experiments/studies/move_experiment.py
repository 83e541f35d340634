"""``move_experiment``: rest-to-rest moves of the end point, every design, over the ensemble and on
the linear plant, against the time-optimal bound.

::
    move_experiment [--n 10] [--seed 0] [--distance IN]... [--jobs J] [--out DIR]
                    [--markdown FILE] [--json] [--quiet] [--no-robustness] [--reference-loop]
    move_experiment --tune [--candidates 24] [--cases 3] [--generations 1] [--tune-reference plan|optimal]
                    [--jobs J] [--json] [--reference-loop]

Moves of 0.5, 2 and 4 in (``--distance``, default all three) in every design of
:data:`mmam_experiments.studies.moves.DESIGNS`, over the first ``--n`` cases of the ensemble's family
(slide friction +/-20 %, sensor seeds; the strike time is the move's start, no strike) and on the
linear plant (one case), with the certified bound of each move
(:mod:`mmam_experiments.studies.move_bound`). The metrics, the designs and the references are
:mod:`mmam_experiments.studies.moves`'s. ``--json`` prints::

    {"bound_move_time_s": {distance: t}, "designs": {label: {distance: {"move_time_s": {"median",
     "p10", "p90"}, "residual_m": {...}, "peak_stroke_m", "peak_vm_v", "peak_vb_v", "end_stop_steps",
     "arrived", "end_stop_cases"}}}, "linear": {label: {distance: {"move_time_s", "residual_m",
     "arrived"}}}, "robustness": {...}, "goals": {...}, "bound_clamped_move_time_s": {distance: t},
     "figure": path}

(``bound_clamped_move_time_s``: the bound with the proof mass clamped, the slide alone.)

``--tune`` runs the move tuning of ``lqr_move``'s weights instead (:func:`moves.tune_move`) and
prints its pick and front; ``--tune-reference optimal`` tunes them on the two-degree-of-freedom
tracker's trajectory instead of the plan.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.plotting import pyplot
from mmam_common.rig.units import INCH_M
from mmam_common.ros import shutdown
from mmam_controller.design import DesignError
from mmam_experiments.analysis import print_table_report, save_figure
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.studies import moves
from mmam_experiments.studies.ensemble import MAX_CASES
from mmam_experiments.studies.move_bound import move_tolerance_m

__all__ = ["build_parser", "main"]


def figure(runs: moves.MoveRuns, bound_s: Mapping[str, float], path: str | Path) -> None:
    """Left: the first case's 2 in move (in units of the distance) per design, the band; right:
    each design's median move time per distance over the bound's."""
    plt = pyplot()
    fig, (ax, bars) = plt.subplots(1, 2, figsize=(12, 4.5))
    dist = "2" if "2" in next(iter(runs.ensemble.values()), {}) else next(iter(next(iter(runs.ensemble.values()))))
    distance_m = float(dist) * INCH_M
    for label, per in runs.ensemble.items():
        trace = per[dist][0].get("trace")
        if trace:
            ax.plot(trace["t"], np.asarray(trace["y"]) / distance_m, lw=1, label=label)
    tol = move_tolerance_m(distance_m) / distance_m
    ax.axhspan(1 - tol, 1 + tol, color="0.85", label="arrival band")
    if dist in bound_s:
        ax.axvline(bound_s[dist], color="k", ls="--", lw=0.8, label="bound")
    ax.set_xlim(0, 4)
    ax.set_xlabel("time from the start [s]")
    ax.set_ylabel("y / distance")
    ax.set_title(f"Case 0: the {dist} in move")
    labels = list(runs.ensemble)
    width = 0.8 / max(1, len(bound_s))
    for i, d in enumerate(bound_s):
        ratios = [np.median([m["move_time_s"] for m in runs.ensemble[label][d]]) / bound_s[d]
                  for label in labels if d in runs.ensemble[label]]
        bars.bar(np.arange(len(ratios)) + i * width, ratios, width, label=f"{d} in")
    bars.axhline(1.0, color="k", lw=0.8)
    bars.axhline(1.3, color="k", ls=":", lw=0.8)
    bars.set_xticks(np.arange(len(labels)) + 0.4 - width / 2, labels, rotation=25, ha="right")
    bars.set_yscale("log")
    bars.set_ylabel("median move time / bound")
    bars.set_title(f"Over the ensemble ({runs.n} cases); dotted: 1.3 x")
    bars.legend(fontsize=8)
    bars.grid(True, alpha=0.3)
    save_figure(fig, path, legend_ax=ax)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="move_experiment", description=__doc__.split("\n\n")[0].strip("`: ").replace("\n", " "))
    parser.add_argument("--n", type=number_in(1, MAX_CASES, integer=True), default=moves.DEFAULT_N,
                        help=f"cases of the family per design and distance; [1, {MAX_CASES}] ({moves.DEFAULT_N})")
    parser.add_argument("--distance", action="append", choices=moves.DISTANCES_IN, metavar="IN",
                        help=f"a move [in] (repeat); one of {', '.join(moves.DISTANCES_IN)} (default all)")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "json", "quiet", "reference_loop",
                         out="output/move",
                         out_holds="results.json, move.png")
    parser.add_argument("--markdown", metavar="FILE", help="also write the tables here")
    parser.add_argument("--no-robustness", action="store_true", help="skip the shapers' +/-10 %% frequency-error runs")
    parser.add_argument("--tune", action="store_true", help="tune lqr_move's weights for moving instead")
    parser.add_argument("--candidates", type=number_in(1, 10_000, integer=True), default=24,
                        help="--tune: candidates per generation; [1, 10000] (24)")
    parser.add_argument("--cases", type=number_in(1, MAX_CASES, integer=True), default=3,
                        help=f"--tune: cases per candidate; [1, {MAX_CASES}] (3)")
    parser.add_argument("--generations", type=number_in(0, 100, integer=True), default=1,
                        help="--tune: refinement generations after the first; [0, 100] (1)")
    parser.add_argument("--tune-reference", choices=("plan", "optimal"), default="plan",
                        help="--tune: the reference the candidates follow (plan)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``move_experiment``."""
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=5.0)

    def work() -> int:
        if args.tune:
            result = moves.tune_move(args.candidates, args.cases, generations=args.generations, seed=args.seed,
                                     jobs=args.jobs, progress=not args.quiet, reference_loop=args.reference_loop,
                                     reference=args.tune_reference)
            if args.json:
                return 1 if print_json(result, "move_experiment") else 0
            pick = result["pick"]
            print(f"pick {pick['label']}: {pick['weights']}; median move time {pick['move_time_s']:.3f} s, "
                  f"residual {pick['residual_m'] * 1e3:.3f} mm (front of {len(result['front'])}, "
                  f"{result['evaluated']} evaluated)")
            return 0
        distances = tuple(d for d in moves.DISTANCES_IN if d in (args.distance or moves.DISTANCES_IN))
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        bounds = moves.move_bounds(distances, jobs=args.jobs, progress=not args.quiet)
        bound_s = bounds["mmam"]
        runs = moves.run_moves(args.n, seed=args.seed, jobs=args.jobs, distances=distances,
                               robustness=not args.no_robustness, progress=not args.quiet,
                               reference_loop=args.reference_loop)
        summary: dict[str, Any] = moves.summarize(runs, bound_s)
        summary["bound_clamped_move_time_s"] = bounds["clamped"]
        figure(runs, bound_s, out / "move.png")
        for per_distance in runs.ensemble.values():
            for cases in per_distance.values():
                cases[0].pop("trace", None)
        for linear in runs.linear.values():
            for one in linear.values():
                one.pop("trace", None)
        (out / "results.json").write_text(json.dumps({**summary, "seed": args.seed, "per_case": runs.ensemble,
                                                      "linear_runs": runs.linear, "robustness_runs": runs.robustness,
                                                      "linear_seed_runs": runs.linear_seeds}),
                                          encoding="utf-8")
        text = moves.report_markdown(runs, bounds)
        return print_table_report(text, out / "move.png", markdown=args.markdown,
                                  document=summary if args.json else None, prog="move_experiment")
    return run_tool("move_experiment", in_engine(args, work), config_errors=(ExperimentError, DesignError))


if __name__ == "__main__":
    raise SystemExit(main())
