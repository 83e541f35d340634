"""``pareto_compare``: the Pareto search's samplers compared on one budget, by the hypervolume of
the confirmed front and by the pick.

::
    pareto_compare [--samplers random,nsga2,tpe] [--seeds 0,1,2] [--candidates 40] [--cases 8]
        [--generations 2] [--confirm-cases 50] [--jobs J] [--out output/pareto_compare] [--json]

Every sampler (:mod:`.pareto_search`) and seed runs ``pareto_tune``'s search and confirmation
(:func:`.pareto.run_pareto`) on the same budget of candidates (:func:`.pareto.search_budget`)
and the same cases (the family of case seed 0, the ensemble's: only the sampler's seed changes).
Each run's summary is written to ``OUT/SAMPLER_seedK.json`` and read back instead of run again
when its settings match (an interrupted comparison goes on where it stopped). The table
(:func:`markdown`) is ``scripts/reproduce.sh pareto_samplers``' block of docs/beyond_paper.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, json_text, number_in, print_json, run_tool
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.units import INCH_M
from mmam_experiments.errors import ExperimentError
from mmam_experiments.studies.pareto import Candidate, run_pareto, search_budget
from mmam_experiments.studies.pareto_search import REFERENCE_POINT, SAMPLERS, front_hypervolume, make_search
from mmam_experiments.studies.pareto_tune import add_budget_options

__all__ = ["compare_samplers", "markdown", "build_parser", "main"]


def _summary(result: dict[str, Any], settings: dict[str, Any], elapsed_s: float) -> dict[str, Any]:
    def point(c: Candidate | None) -> dict[str, Any] | None:
        return None if c is None else {"label": c.label, "median_rms_in": c.median_rms_m / INCH_M,
                                       "peak_stroke_in": c.peak_stroke_m / INCH_M, "weights": c.weights.as_dict()}

    screened = [c for c in result["candidates"] if c.n_cases]
    return {"settings": settings,
            "hypervolume_in2": front_hypervolume(result["front"]) / INCH_M**2,
            "screening_hypervolume_in2": front_hypervolume(result["screening_front"]) / INCH_M**2,
            "front": [point(c) for c in result["front"]], "pick": point(result["pick"]),
            "pick_error": result["pick_error"],
            "candidates": len(result["candidates"]), "feasible": sum(c.feasible for c in result["candidates"]),
            "screening_runs": len(screened) * result["n_cases"],
            "confirmed": len(result["confirmed"]),
            "confirmation_runs": sum(1 for c in result["confirmed"] if c.n_cases) * result["confirm_cases"],
            "elapsed_s": elapsed_s}


def compare_samplers(samplers: Sequence[str] = SAMPLERS, seeds: Sequence[int] = (0, 1, 2), *,
                     n_candidates: int = 40, n_cases: int = 8, generations: int = 2, confirm_cases: int = 50,
                     jobs: int | None = None, out: str | Path = "output/pareto_compare", progress: bool = True,
                     duration_s: float = 5.0, screening_runs: int | None = None) -> list[dict[str, Any]]:
    """Run (or read back from ``out``) every sampler and seed; the run summaries, in order.
    ``screening_runs``: the Optuna samplers' budget in screening simulations instead of
    candidates (``optuna_search``); the random search keeps its budget of candidates.

    Raises
    ------
    ExperimentError
        An unknown sampler, bad counts (:func:`.pareto.run_pareto`), or a run file in ``out``
        that is not a summary.
    """
    unknown = [s for s in samplers if s not in SAMPLERS]
    if unknown:
        raise ExperimentError(f"pareto_compare: unknown sampler {unknown[0]!r} (one of {', '.join(SAMPLERS)})")
    rig = load_rig_parameters()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for sampler in samplers:
        for seed in seeds:
            settings = {"sampler": sampler, "sampler_seed": seed, "candidates": n_candidates, "cases": n_cases,
                        "generations": generations, "confirm_cases": confirm_cases, "case_seed": 0,
                        "duration_s": duration_s, "budget": search_budget(n_candidates, generations)}
            optuna_runs = screening_runs if sampler != "random" else None
            if optuna_runs is not None:
                settings["screening_runs"] = optuna_runs
            path = out / f"{sampler}_seed{seed}.json"
            if path.exists():
                try:
                    old = json.loads(path.read_text(encoding="utf-8"))
                    ok = isinstance(old, dict) and old.get("settings") == settings and "hypervolume_in2" in old
                except (OSError, ValueError) as exc:
                    raise ExperimentError(f"pareto_compare: {path}: not a run summary ({exc!r}); remove it") from None
                if ok:
                    rows.append(old)
                    continue
            started = time.monotonic()
            search = make_search(sampler, n_candidates, generations, seed, rig, n_cases=n_cases, case_seed=0,
                                 duration_s=duration_s, study_path=None,
                                 **({"screening_runs": optuna_runs} if optuna_runs is not None else {}))
            result = run_pareto(n_candidates, n_cases, seed=0, jobs=jobs, progress=progress, duration_s=duration_s,
                                generations=generations, confirm_cases=confirm_cases, search=search)
            row = _summary(result, settings, time.monotonic() - started)
            path.write_text(json_text(row, indent=2), encoding="utf-8")
            rows.append(row)
    return rows


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The comparison table: one line per run, then per sampler the median and range over the seeds."""
    if not rows:
        raise ExperimentError("pareto_compare: no runs to tabulate")
    s0 = rows[0]["settings"]
    rx, ry = (v / INCH_M for v in REFERENCE_POINT)
    runs = sorted({r["settings"]["screening_runs"] for r in rows if "screening_runs" in r["settings"]})
    budget = (f"Budget of the Optuna samplers: {', '.join(map(str, runs))} screening simulations (cases run) per run; "
              "of the random search: " if runs else "Budget: ")
    lines = [f"{budget}{s0['budget']} candidates per run (2 references, {s0['candidates']} samples, "
             f"{s0['generations'] - 1} more generation(s) of {max(1, s0['candidates'] // 2)}), screened over "
             f"{s0['cases']} cases, confirmed over {s0['confirm_cases']} (the family of case seed 0); hypervolume of "
             f"the confirmed front in 10⁻³ in² to the reference point ({rx:.2f} in median rms, {ry:.2f} in peak stroke).",
             "",
             "| sampler | seed | hypervolume, confirmed [10⁻³ in²] | screening [10⁻³ in²] | front points | pick | "
             "pick median rms [in] | pick peak stroke [in] | feasible / candidates | runs, screening + confirmation |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        p = r["pick"]
        pick_text = (f"{p['label']} | {p['median_rms_in']:.4f} | {p['peak_stroke_in']:.4f}" if p
                     else "none | – | –")
        lines.append(f"| {r['settings']['sampler']} | {r['settings']['sampler_seed']} | {1e3 * r['hypervolume_in2']:.3f} | "
                     f"{1e3 * r['screening_hypervolume_in2']:.3f} | {len(r['front'])} | {pick_text} | "
                     f"{r['feasible']} / {r['candidates']} | {r['screening_runs']} + {r['confirmation_runs']} |")
    lines += ["", "| sampler | hypervolume, confirmed: median [min, max] over the seeds [10⁻³ in²] | "
              "pick median rms: median [min, max] [in] |", "|---|---|---|"]
    for sampler in dict.fromkeys(r["settings"]["sampler"] for r in rows):
        mine = [r for r in rows if r["settings"]["sampler"] == sampler]
        hv = [1e3 * r["hypervolume_in2"] for r in mine]
        rms = [r["pick"]["median_rms_in"] for r in mine if r["pick"]]
        rms_text = f"{statistics.median(rms):.4f} [{min(rms):.4f}, {max(rms):.4f}]" if rms else "–"
        lines.append(f"| {sampler} | {statistics.median(hv):.3f} [{min(hv):.3f}, {max(hv):.3f}] | {rms_text} |")
    return "\n".join(lines) + "\n"


def _names(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in SAMPLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"samplers: a comma-separated list of {', '.join(SAMPLERS)}, got {text!r}")
    return names


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        seeds = []
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds: distinct integers >= 0, comma-separated, got {text!r}")
    return seeds


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="pareto_compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("--samplers", type=_names, default=list(SAMPLERS),
                        help=f"comma-separated, of {', '.join(SAMPLERS)} (all)")
    parser.add_argument("--seeds", type=_seeds, default=[0, 1, 2], help="the samplers' seeds, comma-separated (0,1,2)")
    add_budget_options(parser, cases=8, generations=2)
    parser.add_argument("--confirm-cases", type=number_in(2, 10_000, integer=True), default=50,
                        help="confirmation cases, more than --cases; [2, 10000] (50)")
    parser.add_argument("--screening-runs", type=number_in(1, 10_000_000, integer=True), default=None,
                        help="the Optuna samplers' budget in screening simulations instead of candidates (the random "
                             "search keeps --candidates); [1, 10000000] (off)")
    add_standard_options(parser, "jobs", "out", "json", "quiet", out="output/pareto_compare",
                         out_holds="SAMPLER_seedK.json per run")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``pareto_compare``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        rows = compare_samplers(args.samplers, args.seeds, n_candidates=args.candidates, n_cases=args.cases,
                                generations=args.generations, confirm_cases=args.confirm_cases, jobs=args.jobs,
                                out=args.out, progress=not args.quiet, screening_runs=args.screening_runs)
        if args.json:
            return print_json({"runs": rows}, "pareto_compare")
        print(markdown(rows), end="")
        return 0
    return run_tool("pareto_compare", work, config_errors=(ExperimentError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
