"""``step_experiment``: a step of the end-point setpoint, held, in every design, over the ensemble.

::
    step_experiment [--step 0.5] [--n 50] [--seed 0] [--jobs J] [--duration 10] [--out DIR]
                    [--markdown FILE] [--json] [--quiet] [--reference-loop]

Beside the impulse experiment: the same seeded family (:func:`mmam_experiments.studies.ensemble.sample_cases`:
slide stiction and Coulomb friction +/-20 %, fresh sensor seeds), the same non-linear closed
loop of the node cores (:mod:`mmam_experiments.closed_loop`, the graph's numbers bit for bit; compiled,
:mod:`mmam_experiments.fast_loop`, unless ``--reference-loop``),
but no strike: at the case's strike time (0.4-1.0 s) the setpoint ``y_ref`` steps from 0 to
``--step`` and is held (a ``mmam/setpoint`` message stamped then). Every mode runs: the paper's
``base``, ``base_integral`` and ``mmam`` weights, ``--tune``'s ``mmam`` (``mmam_tuned``), the
Pareto pick (``lqr_pareto``) and ``stroke_aware``.

The step, 0.5 in by default: inside the slide's +/-12 in travel and the +/-0.5 in band of a
strike's response, and the largest round step for which every mode's saturated start stays
stable on the linear plant: at 1 in the paper's ``base_integral`` (r2 = 1e-5: 10 V at 0.04 in of
error) goes into a growing bang-bang limit cycle (docs/beyond_paper.md "Reference input").

Metrics per run (:func:`step_metrics`), over the window from the step to the end: peak and
overshoot of ``y``, rms of the error ``y - y_ref``, settling time into +/-5 % of the step
(``analysis.SETTLE_FRACTION``; the window's length if it never settles), the steady-state
error (mean of the last 0.5 s), peak stroke, peak voltages, end-stop contacts. The table is
beyond_table's: median and 10-90 % band, and the ratio of ``base_integral``'s rms error to each
design's, case by case. The figure: the first case's responses, and the rms errors' boxes.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, run_tool
from mmam_common.plotting import pyplot
from mmam_common.rig.plausibility import load_input_limits
from mmam_common.rig.stamps import s_to_ns
from mmam_common.rig.units import INCH_M
from mmam_common.ros import shutdown
from mmam_controller.design import DesignError, paper_weights
from mmam_controller.designs import default_weights
from mmam_controller.reference import Reference, check_setpoint
from mmam_experiments.analysis import (
    SETTLE_FRACTION,
    STEADY_STATE_WINDOW_S,
    band_cell,
    effort_cells,
    median_band,
    print_table_report,
    save_figure,
)
from mmam_experiments.errors import ExperimentError
from mmam_experiments.execution import in_engine
from mmam_experiments.fast_loop import run_sweep_case
from mmam_experiments.studies.ensemble import MAX_CASES, CaseSample, Variant, run_ensemble
from mmam_experiments.studies.pareto import TUNED_MMAM_WEIGHTS

__all__ = ["DEFAULT_STEP_IN", "DESIGNS", "step_metrics", "run_step_case", "table", "main"]

DEFAULT_STEP_IN = 0.5
"""The step [in] (module docstring says why)."""

DESIGNS = ("base", "base_integral", "mmam", "mmam_tuned", "lqr_pareto", "stroke_aware")
"""Rows of the table (labels), in order: every mode."""

TRACE_CASE = 0
"""The case whose responses the figure draws."""


def variants() -> list[Variant]:
    """Every mode with its weights (:data:`DESIGNS`)."""
    weights = {"mmam_tuned": TUNED_MMAM_WEIGHTS, "base": paper_weights("base"),
               "base_integral": paper_weights("base_integral"), "mmam": paper_weights("mmam")}
    modes = {"mmam_tuned": "mmam"}
    return [Variant(label, modes.get(label, label), weights.get(label) or default_weights(label)) for label in DESIGNS]


def step_metrics(t: np.ndarray, y: np.ndarray, stroke: np.ndarray, coil_voltage: np.ndarray,
                 base_voltage: np.ndarray, step_time_s: float, step_m: float) -> dict[str, Any]:
    """The step-and-hold metrics of one run (module docstring).

    Parameters
    ----------
    t : ndarray, shape (k,)
        Sample times [s].
    y, stroke : ndarray, shape (k,)
        Tip position and proof-mass stroke [m].
    coil_voltage, base_voltage : ndarray, shape (k,)
        Commands [V].
    step_time_s : float
        When the setpoint stepped [s].
    step_m : float
        The step [m], non-zero.

    Raises
    ------
    ExperimentError
        If the step is 0 or fewer than two samples follow it.
    """
    if not (math.isfinite(step_m) and step_m != 0.0):
        raise ExperimentError(f"step: {step_m!r} m must be finite and non-zero")
    after = t >= step_time_s - 1e-12
    if np.count_nonzero(after) < 2:
        raise ExperimentError(f"no samples after the step at {step_time_s} s")
    post_t, rel = t[after], y[after] / step_m  # in units of the step: 1 is the setpoint
    error = (y[after] - step_m)
    outside = np.nonzero(np.abs(rel - 1.0) > SETTLE_FRACTION)[0]
    settled = outside.size == 0 or outside[-1] < rel.size - 1
    settling = 0.0 if outside.size == 0 else float(post_t[outside[-1]] - step_time_s)
    window = t >= t[-1] - STEADY_STATE_WINDOW_S
    return {
        "peak_y_m": float(np.max(rel) * step_m),
        "overshoot": float(max(0.0, np.max(rel) - 1.0)),
        "rms_error_m": float(np.sqrt(np.mean(error**2))),
        "settling_s": settling,
        "settled": bool(settled),
        "steady_state_error_m": float(np.mean(y[window] - step_m)),
        "peak_stroke_m": float(np.max(np.abs(stroke))),
        "peak_vm_v": float(np.max(np.abs(coil_voltage))),
        "peak_vb_v": float(np.max(np.abs(base_voltage))),
        "step_time_s": float(step_time_s),
    }


def run_step_case(task: tuple[Variant, CaseSample, str | None, float], *, step_m: float,
                  reference_loop: bool = False) -> tuple[str, int, dict[str, Any]]:
    """One task of the ensemble (``run_ensemble``'s ``runner``): the sample's case without its
    strike, the setpoint stepping to ``step_m`` at the strike time; its metrics (the first
    case's also carry ``trace``: t, y every 10 ms). The fast loop unless ``reference_loop``."""

    variant, sample, rig_dir, duration_s = task
    case = sample.case(variant, rig_dir, duration_s).replace(impulse_Ns=0.0)
    run = run_sweep_case(case, setpoints=[(s_to_ns(case.strike_time_s), Reference(step_m, 0.0))],
                         reference_loop=reference_loop)
    series = run.series
    metrics = step_metrics(series["t"], series["y"], series["stroke"], series["coil_voltage"],
                           series["base_voltage"], case.strike_time_s, step_m)
    metrics["end_stop_steps"] = run.metrics["end_stop_steps"]
    if sample.index == TRACE_CASE:
        metrics["trace"] = {"t": series["t"][::5].tolist(), "y": series["y"][::5].tolist()}
    return variant.label, sample.index, metrics


def table(per_case: Mapping[str, list[dict[str, Any]]], step_m: float) -> str:
    """The markdown table: one row per design present in ``per_case`` (:data:`DESIGNS` order)."""
    inch = 1.0 / INCH_M
    labels = [d for d in DESIGNS if d in per_case]
    n = len(per_case[labels[0]]) if labels else 0
    lines = [f"N = {n} cases; a step of {step_m * inch:g} in held; median [10 %, 90 %]; lengths in inches; "
             f"settling into +/-{100 * SETTLE_FRACTION:g} % of the step (the window's length if never).", "",
             "| design | peak y | overshoot [%] | rms error | settling [s] | settled | steady-state error | "
             "peak stroke | peak V_m [V] | peak V_b [V] | end-stop contacts (cases, steps) | base_integral / design |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    base = per_case.get("base_integral")
    for label in labels:
        runs = per_case[label]
        rms = [r["rms_error_m"] for r in runs]
        vs_base = band_cell([b["rms_error_m"] / r for b, r in zip(base, rms)], digits=2) if base else "–"
        lines.append(
            f"| {label} | {band_cell([r['peak_y_m'] for r in runs], inch)} | "
            f"{band_cell([r['overshoot'] for r in runs], 100.0, 1)} | {band_cell(rms, inch, 4)} | "
            f"{band_cell([r['settling_s'] for r in runs], digits=2)} | {sum(bool(r['settled']) for r in runs)}/{len(runs)} | "
            f"{band_cell([r['steady_state_error_m'] for r in runs], inch, 4)} | {effort_cells(runs)} | {vs_base} |")
    return "\n".join(lines) + "\n"


def figure(per_case: Mapping[str, list[dict[str, Any]]], traces: Mapping[str, Mapping[str, list[float]]],
           step_m: float, path: str | Path) -> None:
    """Left: the first case's tip response per design (in steps); right: rms error per case, boxes 10-90 %."""
    plt = pyplot()


    labels = [d for d in DESIGNS if d in per_case]
    fig, (ax, box) = plt.subplots(1, 2, figsize=(12, 4.5))
    for label in labels:
        if label in traces:
            t0 = per_case[label][TRACE_CASE]["step_time_s"]
            t = np.asarray(traces[label]["t"]) - t0
            ax.plot(t, np.asarray(traces[label]["y"]) / step_m, lw=1, label=label)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.axhspan(1 - SETTLE_FRACTION, 1 + SETTLE_FRACTION, color="0.85", label=f"+/-{100 * SETTLE_FRACTION:g} %")
    ax.set_xlabel("time after the step [s]")
    ax.set_ylabel("y / y_ref")
    ax.set_title(f"Case {TRACE_CASE}: a {step_m / INCH_M:g} in step held")
    box.boxplot([[r["rms_error_m"] / INCH_M for r in per_case[d]] for d in labels], whis=(10, 90))
    box.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
    box.set_yscale("log")
    box.set_ylabel("rms of y - y_ref after the step [in]")
    box.set_title(f"Over the ensemble ({len(per_case[labels[0]])} cases): boxes 25-75 %, whiskers 10-90 %")
    box.grid(True, alpha=0.3)
    save_figure(fig, path, legend_ax=ax)


def bands(per_case: Mapping[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """``{label: {metric: {median, p10, p90}}}`` for the JSON document."""
    keys = ("peak_y_m", "overshoot", "rms_error_m", "settling_s", "steady_state_error_m", "peak_stroke_m",
            "peak_vm_v", "peak_vb_v", "end_stop_steps")
    out: dict[str, dict[str, Any]] = {}
    for label, runs in per_case.items():
        entry: dict[str, Any] = {}
        for key in keys:
            med, lo, hi = median_band([float(r[key]) for r in runs])
            entry[key] = {"median": med, "p10": lo, "p90": hi}
        entry["settled_fraction"] = float(np.mean([bool(r["settled"]) for r in runs]))
        out[label] = entry
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="step_experiment", description=__doc__.split("\n\n")[0].strip("`: "))
    parser.add_argument("--step", type=number_in(0.01, 12.0, "in"), default=DEFAULT_STEP_IN, metavar="IN",
                        help=f"the setpoint's step; [0.01, 12] in, inside the slide's travel ({DEFAULT_STEP_IN})")
    parser.add_argument("--n", type=number_in(1, MAX_CASES, integer=True), default=50,
                        help=f"cases of the family; [1, {MAX_CASES}] (50)")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "json", "quiet", "reference_loop", out="output/step",
                         out_holds="results.json, step.png")
    parser.add_argument("--duration", type=number_in(2.0, 60.0, "s"), default=10.0, metavar="S",
                        help="simulated time per run; [2, 60] s: steps come at up to 1 s (10)")
    parser.add_argument("--markdown", metavar="FILE", help="also write the table here")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``step_experiment``."""
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=5.0)

    def work() -> int:
        step_m = args.step * INCH_M
        limits = load_input_limits(None)
        check_setpoint(step_m, 0.0, travel_m=limits.slide_travel)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result = run_ensemble(variants(), args.n, seed=args.seed, jobs=args.jobs, duration_s=args.duration,
                              progress=not args.quiet, reference_loop=args.reference_loop,
                              runner=functools.partial(run_step_case, step_m=step_m, reference_loop=args.reference_loop))
        per_case = result.metrics
        traces = {label: runs[TRACE_CASE].pop("trace") for label, runs in per_case.items()}
        (out / "results.json").write_text(json.dumps({"n": args.n, "seed": args.seed, "step_m": step_m,
                                                      "duration_s": args.duration, "per_case": per_case}),
                                          encoding="utf-8")
        text = table(per_case, step_m)
        figure(per_case, traces, step_m, out / "step.png")
        document = {"n": args.n, "step_m": step_m, "bands": bands(per_case)} if args.json else None
        return print_table_report(text, out / "step.png", markdown=args.markdown, document=document,
                                  prog="step_experiment")
    return run_tool("step_experiment", in_engine(args, work), config_errors=(ExperimentError, DesignError))


if __name__ == "__main__":
    raise SystemExit(main())
