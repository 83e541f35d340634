"""``pareto_tune``: a Pareto front of the LQR weights, median rms against peak stroke.

The command line of :mod:`mmam_experiments.studies.pareto` (the search, its rules and its
confirmation) and :mod:`.pareto_io` (what it writes into ``--out``: ``pareto.json``,
``lqr_pareto.yaml``, ``pareto.png``) and :mod:`.pareto_search` (``--sampler``, ``--study``)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import (
    MAX_SEED,
    ArgumentParser,
    add_standard_options,
    fail,
    json_text,
    number_in,
    print_json,
    run_tool,
)
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.studies.pareto import CONFIRM_TOLERANCE, Candidate, run_pareto
from mmam_experiments.studies.pareto_io import load_screening, plot_front, write_parameter_file
from mmam_experiments.studies.pareto_search import DEFAULT_SAMPLER, SAMPLERS, make_search

__all__ = ["add_budget_options", "build_parser", "main"]


def add_budget_options(parser: argparse.ArgumentParser, *, cases: int, generations: int) -> None:
    """``--candidates`` (40), ``--cases`` and ``--generations`` (defaults given): the search's budget
    (:func:`.pareto.search_budget`), shared with ``pareto_compare``."""
    parser.add_argument("--candidates", type=number_in(1, 10_000, integer=True), default=40,
                        help="sampled weight sets (plus paper and --tune); [1, 10000] (40)")
    parser.add_argument("--cases", type=number_in(1, 10_000, integer=True), default=cases,
                        help=f"screening: ensemble cases per candidate; [1, 10000] ({cases})")
    parser.add_argument("--generations", type=number_in(1, 100, integer=True), default=generations,
                        help=f"rounds: the first samples, then refinements of the front; [1, 100] ({generations})")


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="pareto_tune", description=__doc__.split("\n\n")[0])
    add_budget_options(parser, cases=12, generations=1)
    parser.add_argument("--confirm-cases", type=number_in(0, 10_000, integer=True), default=0,
                        help="re-simulate the front and the candidates near it over this many cases (more than "
                             "--cases) and pick on those; 0: no confirmation; [0, 10000] (0)")
    parser.add_argument("--confirm-tolerance", type=number_in(0.0, 1.0), default=CONFIRM_TOLERANCE,
                        help="relative margin of 'near the front' in both objectives; "
                             f"[0, 1] ({CONFIRM_TOLERANCE:g})")
    parser.add_argument("--screening", metavar="PARETO_JSON", default=None,
                        help="reuse the candidates of an earlier run's pareto.json (its cases, seed and generations) "
                             "instead of searching, and the candidates it confirmed; with --confirm-cases")
    parser.add_argument("--sampler", choices=SAMPLERS, default=DEFAULT_SAMPLER,
                        help="how the search proposes weights: random (seeded samples, then log-normal refinements "
                             "of the front), nsga2 or tpe (Optuna's multi-objective samplers, the limits as "
                             f"constraints); the same budget of candidates ({DEFAULT_SAMPLER})")
    parser.add_argument("--sampler-seed", type=number_in(0, MAX_SEED, integer=True), default=None,
                        help=f"the sampler's seed; [0, {MAX_SEED}] (default: --seed, which also draws the cases)")
    parser.add_argument("--study", metavar="JOURNAL", default=None,
                        help="nsga2 / tpe: the Optuna journal file of the search, resumed when it holds a study of "
                             "the same settings (default: OUT/pareto_study.journal)")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "json", "quiet", "reference_loop",
                         out="output/pareto", out_holds="lqr_pareto.yaml, pareto.png, pareto.json")
    return parser


def _command_line(args: argparse.Namespace) -> str:
    if args.screening:
        text = f"pareto_tune --screening {args.screening}"
    else:
        text = (f"pareto_tune --candidates {args.candidates} --cases {args.cases} --generations {args.generations} "
                f"--seed {args.seed} --sampler {args.sampler}")
        if args.sampler_seed is not None:
            text += f" --sampler-seed {args.sampler_seed}"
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
        if args.study and (args.sampler == "random" or args.screening):
            return fail("pareto: --study is the journal of an Optuna search (--sampler nsga2 or tpe, no --screening)")
        if args.screening:
            if not args.confirm_cases:
                return fail("pareto: --screening only makes sense with --confirm-cases")
            loaded = load_screening(args.screening)
            screening, reuse = loaded["candidates"], loaded["confirmed"]
            kwargs = {"n_candidates": loaded["n_candidates"], "n_cases": loaded["n_cases"], "seed": loaded["seed"],
                      "generations": loaded["generations"]}
        out = Path(args.out)
        sampler_seed = kwargs["seed"] if args.sampler_seed is None else args.sampler_seed
        study = args.study or str(out / "pareto_study.journal")
        search = None
        if screening is None:
            search = make_search(args.sampler, args.candidates, args.generations, sampler_seed, load_rig_parameters(),
                                 n_cases=args.cases, case_seed=args.seed, reference_loop=args.reference_loop,
                                 study_path=study)
        result = run_pareto(jobs=args.jobs, progress=not args.quiet, confirm_cases=args.confirm_cases,
                            confirm_tolerance=args.confirm_tolerance, screening=screening, reuse=reuse,
                            reference_loop=args.reference_loop, search=search, **kwargs)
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
               "sampler": args.sampler if screening is None else None,
               "sampler_seed": sampler_seed if screening is None else None,
               "study": study if screening is None and args.sampler != "random" else None,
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
