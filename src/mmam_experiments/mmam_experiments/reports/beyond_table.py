"""``beyond_table``: the designs beyond the paper against each other and against the bound, over the ensemble.

Pure module (no rclpy). Over the ensemble's family (``ensemble.sample_cases``, the non-linear
closed loop of the node cores: the graph's numbers, bit for bit, ``test_closed_loop``): the
paper's ``base_integral`` (Fig. 19) and ``mmam`` (Fig. 20) weights, ``--tune``'s ``mmam``, the
Pareto pick (``lqr_pareto``), ``stroke_aware``, and the rejection bound of every case (its impulse
and its window, :mod:`mmam_experiments.studies.bound`). One table (markdown) and one figure
(per-case rms over the case's bound, per design).

::
    beyond_table [--n 50] [--seed 0] [--jobs J] [--out DIR] [--from DIR]... [--markdown FILE]

``--from DIR`` reuses an ``ensemble --out DIR`` run (its ``results.json``; several may be given,
their variants merged) and the bounds in ``DIR/bounds.json`` if there; otherwise it runs what
is missing and writes it to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, run_tool
from mmam_common.plotting import pyplot
from mmam_common.rig.units import INCH_M
from mmam_controller.design import DesignError, paper_weights
from mmam_controller.designs import default_weights
from mmam_experiments.analysis import band_cell, effort_cells, print_table_report, save_figure
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.studies.bound import ensemble_bounds
from mmam_experiments.studies.ensemble import Variant, run_ensemble
from mmam_experiments.studies.pareto import TUNED_MMAM_WEIGHTS

__all__ = ["DESIGNS", "table", "main"]

DESIGNS = ("base_integral", "mmam", "mmam_tuned", "lqr_pareto", "stroke_aware")
"""Rows of the table (labels), in order; the bound is the last row."""


def _variants() -> list[Any]:
    return [Variant("base_integral", "base_integral", paper_weights("base_integral")),
            Variant("mmam", "mmam", paper_weights("mmam")),
            Variant("mmam_tuned", "mmam", TUNED_MMAM_WEIGHTS),
            Variant("lqr_pareto", "lqr_pareto", default_weights("lqr_pareto")),
            Variant("stroke_aware", "stroke_aware", default_weights("stroke_aware"))]


def table(per_case: Mapping[str, list[dict[str, Any]]], bounds: list[dict[str, Any]]) -> str:
    """The markdown table: one row per design present in ``per_case`` (:data:`DESIGNS` order), then the bound."""
    inch = 1.0 / INCH_M
    n = len(bounds)
    bound_rms = [b["rms_y_m"] for b in bounds]
    lines = [f"N = {n} cases; median [10 %, 90 %]; lengths in inches; ratios per case, of rms y.", "",
             "| design | peak y | rms y | settling [s] | peak stroke | peak V_m [V] | peak V_b [V] | "
             "end-stop contacts (cases, steps) | base_integral / design | design / bound |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    base = per_case.get("base_integral")
    for label in [d for d in DESIGNS if d in per_case]:
        runs = per_case[label]
        if len(runs) != n:
            raise ExperimentError(f"{label}: {len(runs)} cases, but {n} bounds")
        rms = [r["rms_y_m"] for r in runs]
        vs_base = band_cell([b["rms_y_m"] / r for b, r in zip(base, rms)], digits=2) if base else "–"
        lines.append(
            f"| {label} | {band_cell([r['peak_y_m'] for r in runs], inch)} | {band_cell(rms, inch, 4)} | "
            f"{band_cell([r['settling_s'] for r in runs], digits=2)} | {effort_cells(runs)} | {vs_base} | "
            f"{band_cell([r / b for r, b in zip(rms, bound_rms)], digits=2)} |")
    vs_base = band_cell([b["rms_y_m"] / r for b, r in zip(base, bound_rms)], digits=2) if base else "–"
    lines.append(
        f"| **bound** (linear plant, knows the strike) | {band_cell([b['peak_y_m'] for b in bounds], inch)} | "
        f"{band_cell(bound_rms, inch, 4)} | {band_cell([b['settling_s'] for b in bounds], digits=2)} | "
        f"{band_cell([b['peak_stroke_m'] for b in bounds], inch)} | {band_cell([b['peak_vm_v'] for b in bounds], digits=2)} | "
        f"{band_cell([b['peak_vb_v'] for b in bounds], digits=2)} | – | {vs_base} | 1 |")
    return "\n".join(lines) + "\n"


def figure(per_case: Mapping[str, list[dict[str, Any]]], bounds: list[dict[str, Any]], path: str | Path) -> None:
    """Per-case rms y over the case's bound, one box per design (1 = the bound)."""
    plt = pyplot()

    labels = [d for d in DESIGNS if d in per_case]
    data = [[r["rms_y_m"] / b["rms_y_m"] for r, b in zip(per_case[d], bounds)] for d in labels]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.boxplot(data, whis=(10, 90), showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.axhline(1.0, color="k", lw=1.5, label="the bound (per case)")
    ax.axhline(1.3, color="g", ls="--", lw=1, label="goal: stroke_aware <= 1.3 x the bound")
    ax.set_yscale("log")
    ax.set_ylabel("rms y / rms y of the bound (per case)")
    ax.set_title(f"Rejection over the ensemble ({len(bounds)} cases): boxes 25-75 %, whiskers 10-90 %")

    save_figure(fig, path, legend_ax=ax)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="beyond_table", description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=50, help="cases of the family")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "quiet", "reference_loop",
                         out="output/beyond", out_holds="results.json, bounds.json, beyond.png")
    parser.add_argument("--from", dest="sources", action="append", default=[], metavar="DIR",
                        help="reuse an ensemble --out DIR (results.json) and its bounds.json")
    parser.add_argument("--markdown", metavar="FILE", help="also write the table here")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``beyond_table``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        per_case: dict[str, list[dict[str, Any]]] = {}
        bounds: list[dict[str, Any]] | None = None
        for src in args.sources:
            try:
                doc = json.loads((Path(src) / "results.json").read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise ExperimentError(f"--from {src}: no readable results.json: {exc}") from None
            if doc.get("n") != args.n:
                raise ExperimentError(f"--from {src}: {doc.get('n')} cases, not --n {args.n}")
            per_case.update({k: v for k, v in doc["per_case"].items() if k in DESIGNS})
            bfile = Path(src) / "bounds.json"
            if bounds is None and bfile.exists():
                bounds = json.loads(bfile.read_text(encoding="utf-8"))
        missing = [v for v in _variants() if v.label not in per_case]
        if missing:
            result = run_ensemble(missing, args.n, seed=args.seed, jobs=args.jobs, progress=not args.quiet,
                                  reference_loop=args.reference_loop)
            per_case.update(result.metrics)
            (out / "results.json").write_text(json.dumps({"n": args.n, "per_case": result.metrics}), encoding="utf-8")
        if bounds is None:
            bounds = ensemble_bounds(args.n, seed=args.seed, jobs=args.jobs, progress=not args.quiet)
            (out / "bounds.json").write_text(json.dumps(bounds), encoding="utf-8")
        text = table(per_case, bounds)
        figure(per_case, bounds, out / "beyond.png")
        return print_table_report(text, out / "beyond.png", markdown=args.markdown)
    return run_tool("beyond_table", in_engine(args, work), config_errors=(ExperimentError, DesignError, KeyError))


if __name__ == "__main__":
    raise SystemExit(main())
