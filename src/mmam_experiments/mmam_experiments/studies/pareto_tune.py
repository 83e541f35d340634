"""``pareto_tune``: a Pareto front of the LQR weights, median rms against peak stroke.

The command line of :mod:`mmam_experiments.studies.pareto` (the search, its rules and its
confirmation) and :mod:`.pareto_io` (what it writes into ``--out``: ``pareto.json``,
``lqr_pareto.yaml``, ``pareto.png``)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, fail, json_text, number_in, print_json, run_tool
from mmam_common.rig.units import INCH_M
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.studies.pareto import CONFIRM_TOLERANCE, Candidate, run_pareto
from mmam_experiments.studies.pareto_io import load_screening, plot_front, write_parameter_file

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="pareto_tune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--candidates", type=number_in(1, 10_000, integer=True), default=40,
                        help="sampled weight sets (plus paper and --tune); [1, 10000] (40)")
    parser.add_argument("--cases", type=number_in(1, 10_000, integer=True), default=12,
                        help="screening: ensemble cases per candidate; [1, 10000] (12)")
    parser.add_argument("--generations", type=number_in(1, 100, integer=True), default=1,
                        help="rounds: the first samples, then refinements of the front; [1, 100] (1)")
    parser.add_argument("--confirm-cases", type=number_in(0, 10_000, integer=True), default=0,
                        help="re-simulate the front and the candidates near it over this many cases (more than "
                             "--cases) and pick on those; 0: no confirmation; [0, 10000] (0)")
    parser.add_argument("--confirm-tolerance", type=number_in(0.0, 1.0), default=CONFIRM_TOLERANCE,
                        help="relative margin of 'near the front' in both objectives; "
                             f"[0, 1] ({CONFIRM_TOLERANCE:g})")
    parser.add_argument("--screening", metavar="PARETO_JSON", default=None,
                        help="reuse the candidates of an earlier run's pareto.json (its cases, seed and generations) "
                             "instead of searching, and the candidates it confirmed; with --confirm-cases")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "json", "quiet", "reference_loop",
                         out="output/pareto", out_holds="lqr_pareto.yaml, pareto.png, pareto.json")
    return parser


def _command_line(args: argparse.Namespace) -> str:
    if args.screening:
        text = f"pareto_tune --screening {args.screening}"
    else:
        text = (f"pareto_tune --candidates {args.candidates} --cases {args.cases} --generations {args.generations} "
                f"--seed {args.seed}")
    if args.confirm_cases:
        text += f" --confirm-cases {args.confirm_cases} --confirm-tolerance {args.confirm_tolerance:g}"
    if args.reference_loop:
        text += " --reference-loop"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``pareto_tune``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        started = time.monotonic()
        kwargs: dict[str, Any] = {"n_candidates": args.candidates, "n_cases": args.cases, "seed": args.seed,
                                  "generations": args.generations}
        screening, reuse = None, []
        if args.screening:
            if not args.confirm_cases:
                return fail("pareto: --screening only makes sense with --confirm-cases")
            loaded = load_screening(args.screening)
            screening, reuse = loaded["candidates"], loaded["confirmed"]
            kwargs = {"n_candidates": loaded["n_candidates"], "n_cases": loaded["n_cases"], "seed": loaded["seed"],
                      "generations": loaded["generations"]}
        result = run_pareto(jobs=args.jobs, progress=not args.quiet, confirm_cases=args.confirm_cases,
                            confirm_tolerance=args.confirm_tolerance, screening=screening, reuse=reuse,
                            reference_loop=args.reference_loop, **kwargs)
        out = Path(args.out)
        chosen = result["pick"]
        out.mkdir(parents=True, exist_ok=True)
        plot_front(result, out / "pareto.png")

        def dicts(cands: Sequence[Candidate]) -> list[dict[str, Any]]:
            return [c.to_dict() for c in cands]

        doc = {"pick": chosen.to_dict() if chosen else None, "pick_error": result["pick_error"],
               "front": dicts(result["front"]), "screening_pick": result["screening_pick"].to_dict(),
               "screening_front": dicts(result["screening_front"]), "confirmed": dicts(result["confirmed"]),
               "candidates": dicts(result["candidates"]), "n_cases": kwargs["n_cases"],
               "n_candidates": kwargs["n_candidates"], "confirm_cases": args.confirm_cases,
               "confirm_tolerance": args.confirm_tolerance, "seed": kwargs["seed"],
               "generations": kwargs["generations"], "command": _command_line(args),
               "elapsed_s": time.monotonic() - started}
        (out / "pareto.json").write_text(json_text(doc, indent=2), encoding="utf-8")
        if chosen is None:
            return fail(f"{result['pick_error']}; every result is in {out / 'pareto.json'}")
        n_stage = args.confirm_cases or kwargs["n_cases"]
        note = (f"{_command_line(args)}: the pick (median rms {chosen.median_rms_m / INCH_M:.4f} in, "
                f"peak stroke {chosen.peak_stroke_m / INCH_M:.4f} in over {n_stage} cases)\n"
                "scripts/ros2run mmam_controller controller --ros-args --params-file THIS_FILE")
        write_parameter_file(out / "lqr_pareto.yaml", chosen, note)
        if args.json:
            if print_json(doc, "pareto_tune"):
                return 1
        else:
            inch = 1.0 / INCH_M
            n_ok = sum(c.feasible for c in result["candidates"])
            print(f"pareto: {len(result['candidates'])} candidates, {n_ok} feasible over {kwargs['n_cases']} cases, "
                  f"front of {len(result['screening_front'])}")
            for c in result["screening_front"]:
                print(f"  {c.label}: median rms {c.median_rms_m * inch:.4f} in, peak stroke {c.peak_stroke_m * inch:.4f} in, "
                      f"{c.weights.as_dict()}")
            if result["confirmed"]:
                screened = {c.label: c for c in result["candidates"]}
                print(f"confirmation over {args.confirm_cases} cases: {len(result['confirmed'])} candidates "
                      f"(front and within {args.confirm_tolerance * 100:g} % of it), front of {len(result['front'])}")
                for c in result["confirmed"]:
                    s0 = screened[c.label]
                    mark = "front" if c in result["front"] else ("infeasible: " + c.reason if c.reason else "")
                    print(f"  {c.label}: median rms {c.median_rms_m * inch:.4f} in (screening {s0.median_rms_m * inch:.4f}), "
                          f"peak stroke {c.peak_stroke_m * inch:.4f} in ({s0.peak_stroke_m * inch:.4f}) {mark}")
            print(f"pick {chosen.label}: {chosen.weights.as_dict()} -> {out / 'lqr_pareto.yaml'}, plot {out / 'pareto.png'}")
        return 0
    return run_tool("pareto_tune", in_engine(args, work), config_errors=(ExperimentError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
