"""``ensemble``: the impulse experiment over a seeded family of runs, reported as bands.

::
    ensemble [--n 50] [--seed 0] [--variant LABEL:MODE[:WEIGHTS_JSON]]... [--jobs J] [--cluster ADDRESS] [--resume]
             [--graph N] [--duration 5] [--out DIR] [--markdown FILE] [--json] [--quiet]
             [--amplifier voltage|current] [--reference-loop]

One run of the saturated, stick-slip loop is not a result: its numbers move with the last bit
of a float (another CPU, another BLAS kernel) and with 0.2 % of the impulse. This
tool runs each *variant* (a control mode with its weights; default: the paper's three figures)
over the same seeded family of N cases (:func:`sample_cases`):

* strike time uniform over 0.4-1.0 s (on the 2 ms grid), impulse 0.05 N s +/-20 %,
* slide stiction and Coulomb friction each +/-20 % (independently),
* fresh seeds of the LVDT, accelerometer and vision noise,

on the non-linear closed loop of the node cores (:mod:`mmam_experiments.closed_loop`, the
graph's numbers; compiled, :mod:`mmam_experiments.fast_loop`, unless ``--reference-loop``), on every
core (``multiprocessing``) or on a cluster (``--cluster``, :mod:`mmam_experiments.execution`),
with a progress bar. It reports, for every metric, the median and the 10-90 % band over the family, and the same for the ratios
between variants, sample by sample (the paper's "2.5 times better" is ``base_integral`` over
``mmam``). ``--graph N`` also runs the first N cases of each variant through the six-process
graph and reports how far its metrics are from the core's (equal on one machine with
``--reference-loop``; to round-off, amplified by stick-slip, on the fast loop: docs/benchmarks.md,
"Fast loop").

A variant's weights file is JSON with a ``weights`` object (what ``impulse_experiment --tune
--json`` prints), or the weights object itself.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import math
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.rig.params import AMPLIFIERS, cached_rig_parameters, default_rig_file
from mmam_common.rig.units import INCH_M
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown
from mmam_controller.design import LQR_DESIGNS, WEIGHT_UNITS, LqrWeights, paper_weights, with_units
from mmam_controller.designs import DESIGN_NAMES, default_weights
from mmam_experiments.analysis import analyze_bag
from mmam_experiments.case import ImpulseCase, rig_variant_text, write_text_atomic
from mmam_experiments.execution import ProgressBar, in_engine, run_tasks
from mmam_experiments.fast_loop import run_sweep_case, single_threaded_blas, warm_up
from mmam_experiments.runners.run_graph import run_graph_case

__all__ = [
    "BAND_METRICS",
    "CaseSample",
    "EnsembleResult",
    "Variant",
    "band",
    "run_ensemble",
    "sample_cases",
    "main",
]

PERIOD_S = 0.002
"""Grid of the strike times [s] (the control period)."""

BAND_METRICS = (
    "peak_y_m", "rms_y_m", "settling_s", "steady_state_error_m", "peak_stroke_m",
    "peak_vm_v", "peak_vb_v", "end_stop_steps",
)
"""Metrics reported as median and 10-90 % band (analysis.compute_metrics, closed_loop)."""

RATIO_METRICS = ("peak_y_m", "rms_y_m")
"""Metrics whose per-sample ratios between variants are reported."""

BAND_QUANTILES = (0.1, 0.5, 0.9)
"""The band: 10 %, median, 90 %."""


@dataclasses.dataclass(frozen=True)
class Variant:
    """A control design run over the family: a label, a mode, its weights (with their units;
    the keyword ``weight_units`` is deprecated: it sets ``weights.units``)."""
    label: str
    mode: str
    weights: LqrWeights
    weight_units: dataclasses.InitVar[str | None] = None

    def __post_init__(self, weight_units: str | None) -> None:
        object.__setattr__(self, "weights", with_units(self.weights, weight_units, "Variant"))


@dataclasses.dataclass(frozen=True)
class CaseSample:
    """The i-th member of the family (what varies; see :func:`sample_cases`)."""
    index: int
    strike_time_s: float
    impulse_Ns: float
    stiction_factor: float
    coulomb_factor: float
    seeds: tuple[int, int, int]
    amplifier: str | None = None

    def rig_text(self) -> str:
        """The YAML of this sample's rig variant (:func:`~mmam_experiments.case.rig_variant_text`
        of this process's config/rig.yaml)."""
        source = default_rig_file()
        return _rig_text(self.stiction_factor, self.coulomb_factor, self.amplifier, str(source), source.stat().st_mtime_ns)

    def case(self, variant: Variant, rig_dir: str | Path | None, duration_s: float) -> ImpulseCase:
        """The :class:`ImpulseCase` of this sample for ``variant``. Its rig file is written, once
        and atomically, into ``rig_dir`` (None: this host's :func:`rig_cache_dir`), named by the
        hash of its content: two samples, two sweeps or two worker processes never write
        different rigs under one name, and a worker needs no file of the parent."""
        text = self.rig_text()
        folder = Path(rig_dir) if rig_dir is not None else rig_cache_dir()
        rig_file = folder / f"rig_{hashlib.sha256(text.encode()).hexdigest()[:16]}.yaml"
        if not rig_file.exists():
            write_text_atomic(rig_file, text)
            cached_rig_parameters(rig_file)  # the check; the fast loop then reads the variant from this cache
        lvdt, accel, vision = self.seeds
        return ImpulseCase(mode=variant.mode, weights=variant.weights,
                           impulse_Ns=self.impulse_Ns, strike_time_s=self.strike_time_s, duration_s=duration_s,
                           rig_file=str(rig_file), lvdt_seed=lvdt, accel_seed=accel, vision_seed=vision)


@functools.lru_cache(maxsize=4096)
def _rig_text(stiction_factor: float, coulomb_factor: float, amplifier: str | None, source: str, _stamp: int) -> str:
    return rig_variant_text(stiction_factor=stiction_factor, coulomb_factor=coulomb_factor, amplifier=amplifier,
                            source=source)


def rig_cache_dir() -> Path:
    """This host's folder of rig variants written by sweep tasks: ``TMP/mmam_rig_variants``."""
    return Path(tempfile.gettempdir()) / "mmam_rig_variants"


def sample_cases(n: int, seed: int = 0, *, nominal_impulse_Ns: float = 0.05,
                 amplifier: str | None = None) -> list[CaseSample]:
    """The seeded family of cases (module docstring); sample i depends only on (seed, i).
    ``amplifier`` sets the rig's amplifier kind for the whole family (None: the rig file's)."""
    samples = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        strike_steps = int(round(rng.uniform(0.4, 1.0) / PERIOD_S))
        samples.append(CaseSample(
            index=i,
            strike_time_s=round(strike_steps * PERIOD_S, 9),
            impulse_Ns=float(nominal_impulse_Ns * rng.uniform(0.8, 1.2)),
            stiction_factor=float(rng.uniform(0.8, 1.2)),
            coulomb_factor=float(rng.uniform(0.8, 1.2)),
            seeds=cast(tuple[int, int, int], tuple(int(s) for s in rng.integers(0, 2**31 - 1, size=3))),
            amplifier=amplifier,
        ))
    return samples


def band(values: Iterable[float]) -> dict[str, float]:
    """``{"p10", "median", "p90"}`` of ``values`` (numpy's linear quantiles)."""
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return {"p10": math.nan, "median": math.nan, "p90": math.nan}
    p10, median, p90 = np.quantile(arr, BAND_QUANTILES)
    return {"p10": float(p10), "median": float(median), "p90": float(p90)}


@dataclasses.dataclass
class EnsembleResult:
    """Per-sample metrics of every variant, and their bands.

    Attributes
    ----------
    variants : list of Variant
    samples : list of CaseSample
    metrics : dict
        ``{label: [metrics dict of sample i]}``.
    graph : dict
        ``{label: [{"index", "errors", "metrics", "max_abs_diff"}]}`` of the ``--graph`` runs.
    """

    variants: list[Variant]
    samples: list[CaseSample]
    metrics: dict[str, list[dict[str, Any]]]
    graph: dict[str, list[dict[str, Any]]] = dataclasses.field(default_factory=dict)

    def bands(self) -> dict[str, dict[str, Any]]:
        """``{label: {metric: band}}`` plus the fractions settled and inside the stroke."""
        out: dict[str, dict[str, Any]] = {}
        for variant in self.variants:
            runs = self.metrics[variant.label]
            entry: dict[str, Any] = {m: band(r[m] for r in runs) for m in BAND_METRICS}
            entry["settled_fraction"] = float(np.mean([bool(r["settled"]) for r in runs]))
            entry["stroke_ok_fraction"] = float(np.mean([bool(r["stroke_ok"]) for r in runs]))
            out[variant.label] = entry
        return out

    def ratios(self) -> dict[str, dict[str, dict[str, float]]]:
        """``{"A/B": {metric: band of A_i / B_i}}`` for every ordered pair of variants."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for a in self.variants:
            for b in self.variants:
                if a.label == b.label:
                    continue
                out[f"{a.label}/{b.label}"] = {
                    m: band(ra[m] / rb[m] for ra, rb in zip(self.metrics[a.label], self.metrics[b.label]) if rb[m] > 0)
                    for m in RATIO_METRICS
                }
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "n": len(self.samples),
            "variants": [{"label": v.label, "mode": v.mode, "weights": v.weights.as_dict(),
                          "weight_units": v.weights.units} for v in self.variants],
            "family": {"strike_time_s": [0.4, 1.0], "impulse_Ns": [0.04, 0.06], "stiction_factor": [0.8, 1.2],
                       "coulomb_factor": [0.8, 1.2], "quantiles": list(BAND_QUANTILES),
                       "amplifier": self.samples[0].amplifier if self.samples else None},
            "bands": self.bands(),
            "ratios": self.ratios(),
            "graph": self.graph,
        }


def _run_core(task: tuple[Variant, CaseSample, str | None, float], *, reference_loop: bool = False
              ) -> tuple[str, int, dict[str, Any]]:
    variant, sample, rig_dir, duration_s = task
    run = run_sweep_case(sample.case(variant, rig_dir, duration_s), reference_loop=reference_loop)
    return variant.label, sample.index, run.metrics


Progress = ProgressBar
"""The progress bar of work done in this process (``--graph``): the execution layer's."""


def parallel_map(fn: Callable[[Any], Any], tasks: Sequence[Any], *, jobs: int | None = None, label: str,
                 progress: bool = True, start_method: str = "fork") -> list[Any]:
    """``fn`` over ``tasks`` through the execution layer (:func:`mmam_experiments.execution.run_tasks`:
    the local pool of ``jobs`` processes, or the cluster of the tool's ``--cluster``), with its
    progress bar; the results in the order of the tasks. ``fn`` must be picklable (a
    module-level function); Ctrl-C terminates the pool."""
    return run_tasks(fn, tasks, jobs=jobs, label=label, progress=progress, start_method=start_method)


def run_ensemble(variants: Sequence[Variant], n: int, *, seed: int = 0, jobs: int | None = None,
                 duration_s: float = 5.0, rig_dir: str | Path | None = None, progress: bool = True,
                 graph_n: int = 0, graph_out: str | Path | None = None,
                 amplifier: str | None = None,
                 runner: Callable[[tuple[Variant, CaseSample, str | None, float]], tuple[str, int, dict[str, Any]]] | None = None,
                 reference_loop: bool = False,
                 ) -> EnsembleResult:
    """Run every variant over the first ``n`` samples of the family (module docstring);
    ``amplifier``: the rig's amplifier kind for every case (None: config/rig.yaml's);
    ``runner``: what one task runs (default the impulse case on the closed loop; the step
    experiment passes its own, a picklable module-level callable); ``reference_loop``: the
    default runner on ``closed_loop.run_case`` instead of the compiled fast loop (a ``runner``
    chooses for itself)."""
    if n < 1:
        raise ParameterError(f"--n: must be >= 1, got {n}")
    samples = sample_cases(n, seed, amplifier=amplifier)
    temporary = None
    if rig_dir is None:
        temporary = tempfile.TemporaryDirectory(prefix="mmam_ensemble_rigs_")
        rig_dir = temporary.name
    rig_dir = Path(rig_dir)
    rig_dir.mkdir(parents=True, exist_ok=True)
    try:
        # Each task builds its own rig file on the worker (CaseSample.case, rig_dir None: that
        # host's cache): no task needs a file of this process.
        tasks = [(v, s, None, duration_s) for v in variants for s in samples]
        for s in samples:  # the rig files of the record (--out DIR/rigs) and of --graph
            s.case(variants[0], rig_dir, duration_s)
        results: dict[str, list[dict[str, Any] | None]] = {v.label: [None] * n for v in variants}
        run_one = runner or functools.partial(_run_core, reference_loop=reference_loop)
        single_threaded_blas()  # a sweep's parallelism is its processes (fast_loop.single_threaded_blas)
        if not reference_loop:
            # Compile (or load) the kernel and design each variant once here, before the workers fork.
            warm_up([samples[0].case(v, rig_dir, duration_s) for v in variants])
        for label, index, metrics in parallel_map(run_one, tasks, jobs=jobs, label="ensemble", progress=progress):
            results[label][index] = metrics
        result = EnsembleResult(list(variants), samples, {k: list(v) for k, v in results.items()})  # type: ignore[arg-type]
        if graph_n:
            result.graph = _run_graph_subset(result, min(graph_n, n), rig_dir, duration_s, graph_out, progress)
        return result
    finally:
        if temporary is not None:
            temporary.cleanup()


def _run_graph_subset(result: EnsembleResult, graph_n: int, rig_dir: Path, duration_s: float,
                      graph_out: str | Path | None, progress: bool) -> dict[str, list[dict[str, Any]]]:
    """The first ``graph_n`` samples of each variant through the six-process graph."""

    out = Path(graph_out) if graph_out else Path(tempfile.mkdtemp(prefix="mmam_ensemble_graph_"))
    report: dict[str, list[dict[str, Any]]] = {}
    bar = Progress(graph_n * len(result.variants), "ensemble --graph", progress)
    for variant in result.variants:
        rows = []
        for sample in result.samples[:graph_n]:
            run_dir = out / f"{variant.label}_{sample.index:04d}"
            if run_dir.exists():
                shutil.rmtree(run_dir)
            graph = run_graph_case(sample.case(variant, rig_dir, duration_s), run_dir, log=lambda _line: None)
            row: dict[str, Any] = {"index": sample.index, "errors": graph.errors}
            if graph.ok:
                metrics = analyze_bag(graph.bag)
                core = result.metrics[variant.label][sample.index]
                row["metrics"] = {m: metrics[m] for m in BAND_METRICS if m in metrics}
                row["max_abs_diff"] = max(abs(metrics[m] - core[m]) for m in BAND_METRICS if m in metrics)
            rows.append(row)
            bar.step()
        report[variant.label] = rows
    return report


def load_weights(path: str | Path) -> LqrWeights:
    """Weights from a JSON file: ``{"weights": {...}}`` or the weights object itself."""
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ParameterError(f"weights file {path}: cannot be read: {exc}") from None
    weights = document.get("weights", document) if isinstance(document, dict) else None
    if not isinstance(weights, dict):
        raise ParameterError(f"weights file {path}: expected a JSON object with the weights")
    try:
        return LqrWeights.of({k: float(v) for k, v in weights.items()})
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"weights file {path}: {exc}") from None


def parse_variant(text: str) -> Variant:
    """``LABEL:MODE`` (the paper's weights) or ``LABEL:MODE:WEIGHTS_JSON``."""
    parts = text.split(":", 2)
    if len(parts) < 2 or not parts[0]:
        raise argparse.ArgumentTypeError(f"expected LABEL:MODE[:WEIGHTS_JSON], got {text!r}")
    label, mode = parts[0], parts[1]
    if mode not in DESIGN_NAMES:
        raise argparse.ArgumentTypeError(f"mode {mode!r} is not one of {', '.join(DESIGN_NAMES)}")
    try:
        weights = load_weights(parts[2]) if len(parts) == 3 else default_weights(mode)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return Variant(label, mode, weights)


def markdown_tables(result: EnsembleResult, ratio_pairs: Sequence[tuple[str, str]] = ()) -> str:
    """The bands (inches for lengths, like the paper) and the ratio bands as markdown."""
    inch = 1.0 / INCH_M
    bands = result.bands()

    def cell(entry: Mapping[str, float], scale: float = 1.0, digits: int = 3) -> str:
        return (f"{entry['median'] * scale:.{digits}f} [{entry['p10'] * scale:.{digits}f}, "
                f"{entry['p90'] * scale:.{digits}f}]")

    lines = [
        f"N = {len(result.samples)} cases; median [10 %, 90 %]; lengths in inches.",
        "",
        "| variant | peak y | rms y | settling [s] | steady-state y | peak stroke | peak V_m [V] | peak V_b [V] "
        "| settled | on a stop (steps) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for variant in result.variants:
        b = bands[variant.label]
        lines.append(
            f"| {variant.label} | {cell(b['peak_y_m'], inch)} | {cell(b['rms_y_m'], inch, 4)} | "
            f"{cell(b['settling_s'], 1.0, 2)} | {cell(b['steady_state_error_m'], inch, 4)} | "
            f"{cell(b['peak_stroke_m'], inch)} | {cell(b['peak_vm_v'], 1.0, 2)} | {cell(b['peak_vb_v'], 1.0, 2)} | "
            f"{100 * b['settled_fraction']:.0f} % | {cell(b['end_stop_steps'], 1.0, 0)} |"
        )
    ratios = result.ratios()
    if ratio_pairs:
        lines += ["", "| ratio (per case) | peak y | rms y |", "|---|---|---|"]
        for numerator, denominator in ratio_pairs:
            key = f"{numerator}/{denominator}"
            if key in ratios:
                lines.append(f"| {key} | {cell(ratios[key]['peak_y_m'], 1.0, 2)} | {cell(ratios[key]['rms_y_m'], 1.0, 2)} |")
    return "\n".join(lines) + "\n"

MAX_CASES = 100_000
"""Most cases in a family (each a seconds-long simulation per variant; the demo runs 50)."""


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="ensemble", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=number_in(1, MAX_CASES, integer=True), default=50,
                        help=f"cases in the family; [1, {MAX_CASES}] (50)")
    add_standard_options(parser, "seed", "jobs", "cluster", "resume", "out", "json", "quiet", "reference_loop",
                         out_holds="rig variants, graph runs and results.json")
    parser.add_argument("--variant", type=parse_variant, action="append", metavar="LABEL:MODE[:WEIGHTS_JSON]",
                        help="a design to run (repeat); default: base, base_integral, mmam with the paper's weights")
    parser.add_argument("--weight-units", choices=WEIGHT_UNITS, default="paper", help="units of the weights (paper)")
    parser.add_argument("--duration", type=number_in(1.0, 60.0, "s", low_open=True), default=5.0, metavar="S",
                        help="simulated time per run; (1, 60] s: strikes come at up to 1 s (5)")
    parser.add_argument("--graph", type=number_in(0, MAX_CASES, integer=True), default=0, metavar="N",
                        help=f"also run the first N cases of each variant through the six-process graph; [0, {MAX_CASES}]")
    parser.add_argument("--markdown", metavar="FILE", help="write the band tables here")
    parser.add_argument("--ratio", action="append", metavar="A/B", default=None,
                        help="ratio rows of the table (default base_integral/mmam when both run)")
    parser.add_argument("--amplifier", choices=AMPLIFIERS,
                        help="the rig's amplifiers for every case (default: config/rig.yaml's, voltage)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``ensemble``."""
    args = build_parser().parse_args(argv)
    shutdown.install(raise_interrupt=True, deadline_s=5.0)

    def work() -> int:
        variants = args.variant or [Variant(m, m, paper_weights(m)) for m in LQR_DESIGNS]
        variants = [dataclasses.replace(v, weights=v.weights.replace(units=args.weight_units)) for v in variants]
        labels = [v.label for v in variants]
        if len(set(labels)) != len(labels):
            raise ParameterError(f"--variant: labels must differ, got {', '.join(labels)}")
        pairs = []
        for text in args.ratio or (["base_integral/mmam"] if {"base_integral", "mmam"} <= set(labels) else []):
            a, _, b = text.partition("/")
            if a not in labels or b not in labels:
                raise ParameterError(f"--ratio: {text!r} names a variant not run ({', '.join(labels)})")
            pairs.append((a, b))
        out = Path(args.out) if args.out else None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        result = run_ensemble(variants, args.n, seed=args.seed, jobs=args.jobs, duration_s=args.duration,
                              rig_dir=(out / "rigs") if out else None, progress=not args.quiet,
                              graph_n=args.graph, graph_out=(out / "graph") if out else None,
                              amplifier=args.amplifier, reference_loop=args.reference_loop)
        document = result.to_dict()
        document["ratio_rows"] = [f"{a}/{b}" for a, b in pairs]
        table = markdown_tables(result, pairs)
        if out is not None:
            (out / "results.json").write_text(json.dumps({**document, "per_case": result.metrics}, indent=1), encoding="utf-8")
        if args.markdown:
            Path(args.markdown).write_text(table, encoding="utf-8")
        if args.json:
            if print_json(document, "ensemble"):
                return 1
        else:
            print(table, end="")
        graph_errors = [f"{label} case {row['index']}: {e}" for label, rows in result.graph.items()
                        for row in rows for e in row["errors"]]
        for line in graph_errors:
            print(f"ensemble: ERROR: graph run {line}", file=sys.stderr)
        return 1 if graph_errors else 0
    return run_tool("ensemble", in_engine(args, work))


if __name__ == "__main__":
    raise SystemExit(main())
