"""``rejection_bound``: the best impulse rejection any controller could reach.

The command line of :mod:`mmam_experiments.studies.bound` (the problem, the solver, the
certificate) and :mod:`.bound_plot`."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from typing import Any

from mmam_common.cli import (
    ArgumentParser,
    add_standard_options,
    number_in,
    positive_float,
    positive_seconds,
    print_json,
    run_tool,
)
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_controller.design import paper_weights
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.studies.bound import (
    BOUND_PLANTS,
    ensemble_bounds,
    lqr_on_bound_plant,
    solve_rejection_bound,
    trajectory_cost,
)
from mmam_experiments.studies.bound_plot import plot_bound
from mmam_experiments.studies.ensemble import Variant, parse_variant
from mmam_experiments.tuning import tune_weights

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="rejection_bound", description=__doc__.split("\n\n")[0])
    parser.add_argument("--impulse", type=positive_float, default=0.05, help="strike impulse [N s] (one case)")
    parser.add_argument("--horizon", type=positive_seconds, default=5.0, help="window after the strike [s]")
    parser.add_argument("--plant", choices=BOUND_PLANTS, default="mmam")
    parser.add_argument("--ensemble", type=number_in(0, 10_000, integer=True), default=0, metavar="N",
                        help="the bound of each of the first N cases of the ensemble's family; [0, 10000] (0)")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "json", "quiet", "reference_loop")
    parser.add_argument("--duration", type=positive_seconds, default=5.0,
                        help="run length of the family's cases [s] (window = duration - strike time)")
    parser.add_argument("--plot", default=None, help="PNG: the optimal trajectory beside the LQR's")
    parser.add_argument("--compare", action="append", default=[], metavar="LABEL:MODE[:WEIGHTS_JSON]",
                        help="LQR designs in the plot (default: mmam with the paper's weights)")
    parser.add_argument("--tune", action="store_true", help="also plot impulse_experiment --tune's mmam design")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``rejection_bound``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        compare = [parse_variant(text) for text in args.compare]
        if args.ensemble < 0:
            raise ExperimentError(f"--ensemble: must be >= 0, got {args.ensemble}")
        rig = load_rig_parameters()
        started = time.monotonic()
        result = solve_rejection_bound(rig, args.impulse, args.horizon, plant=args.plant)
        doc: dict[str, Any] = {"bound": result.to_dict()}
        inch = 1.0 / INCH_M
        if not args.json:
            d = result.to_dict()
            print(f"rejection bound ({args.plant}, {args.impulse:g} N s, {result.horizon_s:g} s after the strike): "
                  f"rms y {d['rms_y_m'] * inch:.4f} in (certified >= {d['lower_bound_rms_y_m'] * inch:.4f} in); "
                  f"optimal trajectory: peak {d['peak_y_m'] * inch:.4f} in, settling {d['settling_s']:.3f} s, "
                  f"peak stroke {d['peak_stroke_m'] * inch:.4f} in; {d['n_variables']} variables, "
                  f"{d['iterations']} iterations, {d['solve_time_s']:.2f} s")
        if args.ensemble:
            rows = ensemble_bounds(args.ensemble, seed=args.seed, duration_s=args.duration, plant=args.plant,
                                   jobs=args.jobs, progress=not args.quiet)
            doc["ensemble"] = rows
            if not args.json:
                print("| case | impulse [N s] | window [s] | bound rms y [in] | peak y [in] | settling [s] |")
                print("|---|---|---|---|---|---|")
                for r in rows:
                    print(f"| {r['index']} | {r['impulse_Ns']:.4f} | {r['horizon_s']:.3f} | {r['rms_y_m'] * inch:.4f} | "
                          f"{r['peak_y_m'] * inch:.4f} | {r['settling_s']:.3f} |")
        if args.plot:
            variants = compare or ([Variant("mmam (paper)", "mmam", paper_weights("mmam"))] if args.plant == "mmam"
                                   else [Variant("base_integral (paper)", "base_integral", paper_weights("base_integral"))])
            if args.tune:
                mode = "mmam" if args.plant == "mmam" else "base_integral"
                variants.append(Variant(f"{mode} (--tune)", mode,
                                        tune_weights(rig, mode, reference_loop=args.reference_loop).weights))
            lqr = {}
            for v in variants:
                if (v.mode == "mmam") != (args.plant == "mmam"):
                    raise ExperimentError(f"--compare {v.label}: mode {v.mode} runs another plant than --plant {args.plant}")
                lqr[v.label] = lqr_on_bound_plant(rig, v.mode, v.weights, args.impulse, result.horizon_s,
                                                  reference_loop=args.reference_loop)
            plot_bound(result, lqr, args.plot)
            doc["lqr"] = {label: {"cost_m2": trajectory_cost(s["y"]),
                                  "rms_y_m": math.sqrt(trajectory_cost(s["y"]) / s["y"].size),
                                  "ratio_to_bound": math.sqrt(trajectory_cost(s["y"]) / result.cost_m2)}
                          for label, s in lqr.items()}
            if not args.json:
                for label, entry in doc["lqr"].items():
                    print(f"{label}: rms y {entry['rms_y_m'] * inch:.4f} in = {entry['ratio_to_bound']:.2f} x the bound")
                print(f"plot: {args.plot}")
        doc["elapsed_s"] = time.monotonic() - started
        if args.json:
            return print_json(doc, "rejection_bound")
        return 0
    return run_tool("rejection_bound", in_engine(args, work), config_errors=(ExperimentError, argparse.ArgumentTypeError))


if __name__ == "__main__":
    raise SystemExit(main())
