#!/usr/bin/env python3
"""Benchmark of the sweeps (not a test): the reference closed loop, the fast loop, the bound.

Measures, in one run and single-threaded (``--jobs 1`` everywhere), so the ratios hold on any
machine (docs/benchmarks.md, "The sweeps"):

* the demo's ensemble: its five designs (base, base_integral, mmam with the paper's weights,
  base_integral and mmam with ``--tune``'s) over the family's 50 cases of 5 s, 250 runs, on the
  fast loop; the reference loop (``--reference-loop``) on the first ``--reference-cases`` cases
  of each design, scaled to 50 (``--full``: all 50);
* one Pareto screening (``pareto_tune --candidates 40 --cases 8``: 42 candidates, design and
  voltage checks, 8 cases each) on the fast loop, and the reference on the first
  ``--reference-candidates`` candidates' share, scaled; then the confirmation of that screening
  over 50 cases (``--confirm-cases 50``, the committed run's) on the fast loop;
* per 2 ms step: the fast loop's kernel on one non-linear case against the bare arithmetic
  bound (``fast_kernel.bare_bound``: the same 10 sub-steps of the same 12-state transition, a
  two-state Kalman update and a gain row, no events);
* ``--sensitivity N``: the one-ulp sensitivity of the reference (the strike impulse moved by
  one ulp) against the fast loop's difference from the reference, metric by metric, over N
  cases of each of the five designs, and how often the constraint events are the same.

* the full Pareto run (``--only pareto_full``): the committed ``pareto_tune --candidates 40
  --cases 8 --generations 2 --confirm-cases 50`` end to end, single-threaded, wall and CPU,
  with the time of its design checks, voltage checks and ensembles;
* where a fast run's CPU time goes (``--only split``): the case's arrays, the kernel, the results.

Every process here, as in every sweep, runs BLAS on one thread (``fast_loop.single_threaded_blas``;
``--default-blas``: not in this process, for the ``step`` figures);
wall and CPU times are both reported (``--repeats N``: the ensemble's pair N times, median and
range, with the load average), because the machine is shared: its load moves wall times by 2-10x.

Usage: ``python scripts/bench_sweeps.py [--json] [--reference-cases 5] [--reference-candidates 4]
[--full] [--sensitivity N] [--repeats N] [--default-blas] [--only step|batch|split|ensemble|pareto|pareto_full]`` (after
``source scripts/env.sh``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from mmam_common.rig import params as rig_params
from mmam_common.rig.params import load_rig_parameters
from mmam_controller.design import paper_weights
from mmam_controller.designs import default_weights
from mmam_experiments import closed_loop, fast_kernel, fast_loop
from mmam_experiments.case import paper_case
from mmam_experiments.loop_events import fast_events, reference_events
from mmam_experiments.studies import ensemble as ensemble_study
from mmam_experiments.studies import pareto
from mmam_experiments.studies.ensemble import Variant, run_ensemble, sample_cases
from mmam_experiments.tuning import tune_weights


def demo_variants() -> list[Variant]:
    """The demo's five designs (scripts/demo.sh): the paper's three and --tune's two."""
    rig = load_rig_parameters()
    out = [Variant(m, m, paper_weights(m)) for m in ("base", "base_integral", "mmam")]
    for mode in ("base_integral", "mmam"):
        out.append(Variant(f"{mode}_tuned", mode, tune_weights(rig, mode, initial=paper_weights(mode)).weights))
    return out


def timed(fn: Any) -> tuple[float, Any]:
    start = time.perf_counter()
    value = fn()
    return time.perf_counter() - start, value


def timed_cpu(fn: Any) -> tuple[float, float, Any]:
    """(wall [s], this process's CPU [s], value): single-threaded, the CPU time is the work
    without the waits of a shared machine (BLAS is limited to one thread, ``main``)."""
    wall, cpu = time.perf_counter(), time.process_time()
    value = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, value


def spread(values: list[float]) -> dict[str, float]:
    return {"median": float(np.median(values)), "min": float(min(values)), "max": float(max(values))}


def cold_caches() -> None:
    """Empty what a process keeps between sweeps (designs and plant matrices, sensor noise, parsed
    rig variants), so that each repeat costs what the demo's one ensemble costs in a fresh process
    (but the kernel's compile or cache load, and the designs' tuning, done once before)."""
    for store in (fast_loop._BUNDLES, fast_loop._CONTROLLERS, fast_loop._ESTIMATORS):
        store.clear()
    for cached in (fast_loop._sensor_noise, fast_loop._stamps, rig_params._cached_rig, ensemble_study._rig_text):
        cached.cache_clear()


def bench_ensemble(variants: list[Variant], n: int, reference_cases: int, repeats: int = 1) -> dict[str, Any]:
    """``repeats`` times, alternating: the fast ensemble of ``n`` cases per variant (from cold caches,
    :func:`cold_caches`), then the reference on ``reference_cases`` per variant, scaled to ``n``;
    ratios of each repeat (wall and CPU), their median and range, and the load average before each
    repeat."""
    rows = []
    for _ in range(repeats):
        load = os.getloadavg()[0]
        cold_caches()
        fast_s, fast_cpu, _ = timed_cpu(lambda: run_ensemble(variants, n, jobs=1, progress=False))
        ref_s, ref_cpu, _ = timed_cpu(lambda: run_ensemble(variants, reference_cases, jobs=1, progress=False,
                                                           reference_loop=True))
        scale = n / reference_cases
        rows.append({"load_1min": load, "fast_s": fast_s, "fast_cpu_s": fast_cpu, "reference_s": ref_s * scale,
                     "reference_cpu_s": ref_cpu * scale, "speedup": ref_s * scale / fast_s,
                     "speedup_cpu": ref_cpu * scale / fast_cpu})
    return {"runs": n * len(variants), "reference_measured_runs": reference_cases * len(variants),
            "repeats": rows, **{key: spread([r[key] for r in rows]) for key in
                                ("fast_s", "fast_cpu_s", "reference_s", "reference_cpu_s", "speedup", "speedup_cpu",
                                 "load_1min")}}


def bench_pareto_full(candidates: int = 40, cases: int = 8, generations: int = 2, confirm_cases: int = 50
                      ) -> dict[str, Any]:
    """The committed Pareto run end to end (docs/beyond_paper.md, "Measured"), single-threaded:
    ``pareto_tune --candidates 40 --cases 8 --generations 2 --confirm-cases 50 --jobs 1``'s
    computation (screening with its design and voltage checks, then the confirmation), without
    its plot and files."""
    stages: dict[str, list[float]] = {}

    def clocked(name: str, fn: Any) -> Any:
        def run(*args: Any, **kwargs: Any) -> Any:
            wall, cpu, value = timed_cpu(lambda: fn(*args, **kwargs))
            stages.setdefault(name, []).extend((wall, cpu))
            return value
        return run

    originals = {name: getattr(pareto, name) for name in ("design_checks", "_voltage_demand", "run_ensemble")}
    for name, fn in originals.items():  # where the time goes, stage by stage (the functions unchanged)
        setattr(pareto, name, clocked(name, fn))
    try:
        load = os.getloadavg()[0]
        wall, cpu, result = timed_cpu(lambda: pareto.run_pareto(candidates, cases, seed=0, jobs=1, progress=False,
                                                                generations=generations, confirm_cases=confirm_cases))
    finally:
        for name, fn in originals.items():
            setattr(pareto, name, fn)
    return {"command": f"pareto_tune --candidates {candidates} --cases {cases} --generations {generations} "
                       f"--confirm-cases {confirm_cases} --jobs 1", "load_1min": load, "wall_s": wall, "cpu_s": cpu,
            "stages": {name: {"calls": len(v) // 2, "wall_s": sum(v[0::2]), "cpu_s": sum(v[1::2])}
                       for name, v in stages.items()},
            "ensembles_s": stages["run_ensemble"][0::2],
            "screened": len(result["candidates"]), "confirmed": len(result["confirmed"]),
            "pick": result["pick"].label if result["pick"] else None}


def bench_pareto(reference_candidates: int, confirm_cases: int) -> dict[str, Any]:
    rig = load_rig_parameters()
    kwargs: dict[str, Any] = {"seed": 0, "jobs": 1, "progress": False, "duration_s": 5.0}
    candidates = pareto.sample_candidates(40, 0)
    fast_s, _ = timed(lambda: pareto._evaluate(rig, candidates, 8, label="1", **kwargs))
    subset = pareto.sample_candidates(max(0, reference_candidates - 2), 0)
    ref_s, _ = timed(lambda: pareto._evaluate(rig, subset, 8, label="1", reference_loop=True, **kwargs))
    ref_scaled = ref_s * len(candidates) / len(subset)
    confirm_s, confirmed = timed(lambda: pareto.confirm(rig, candidates, confirm_cases, **kwargs))
    return {"candidates": len(candidates), "cases": 8, "fast_s": fast_s, "reference_s": ref_scaled,
            "reference_measured_candidates": len(subset), "reference_measured_s": ref_s,
            "speedup": ref_scaled / fast_s, "confirm_cases": confirm_cases, "confirmed": len(confirmed),
            "confirm_fast_s": confirm_s}


def bench_step() -> dict[str, Any]:
    case = paper_case("mmam")
    prepared = fast_loop._prepare(case, None, (), fast_loop.SWEEP_MPC_ITERATIONS)
    fast_loop._execute(prepared)
    kernel_s = min(timed(lambda: fast_loop._execute(prepared))[0] for _ in range(5))
    steps = prepared.n
    b = prepared.bundle
    n2 = 2 * b.n_g
    phi_t = np.ascontiguousarray(b.powers_t[2][:, :n2])  # one sub-step of the stuck-slide set
    gamma_t = np.ascontiguousarray(b.drives_t[2][:, :n2])
    args = (steps, b.n_sub, phi_t, gamma_t, np.zeros(b.n_g), np.array([0.002, 1e-12, 1e-8, 2.5e-7]),
            np.full(2 + n2, 1e-3), np.full(n2, 1e-4))
    fast_kernel.bare_bound(*args)
    bound_s = min(timed(lambda: fast_kernel.bare_bound(*args))[0] for _ in range(5))
    total_s = min(timed(lambda: fast_loop.run_case_fast(case))[0] for _ in range(5))
    fast_cpu = min(timed_cpu(lambda: fast_loop.run_case_fast(case))[1] for _ in range(5))
    ref = [timed_cpu(lambda: closed_loop.run_case(case, mpc_budget_iterations=fast_loop.SWEEP_MPC_ITERATIONS))
           for _ in range(2)]
    return {"steps": steps, "sub_steps": b.n_sub, "kernel_us_per_step": kernel_s / steps * 1e6,
            "bound_us_per_step": bound_s / steps * 1e6, "kernel_over_bound": kernel_s / bound_s,
            "case_fast_ms": total_s * 1e3, "case_reference_ms": min(r[0] for r in ref) * 1e3,
            "case_fast_cpu_ms": fast_cpu * 1e3, "case_reference_cpu_ms": min(r[1] for r in ref) * 1e3}


def bench_split(variants: list[Variant], n: int = 50) -> dict[str, Any]:
    """Where a fast run's CPU time goes, per design: ``_prepare`` (the case's arrays, its noise
    draws), the kernel (``_execute``), and the results (series and metrics, ``_case_run``)."""
    with tempfile.TemporaryDirectory() as tmp:
        return {v.label: _split_one([sample.case(v, Path(tmp), 5.0) for sample in sample_cases(n)]) for v in variants}


def _split_one(cases: list[Any]) -> dict[str, float]:
    budget = fast_loop.SWEEP_MPC_ITERATIONS
    fast_loop._prepare(cases[0], None, (), budget)
    _, prep_cpu, preps = timed_cpu(lambda: [fast_loop._prepare(c, None, (), budget) for c in cases])
    _, exec_cpu, runs = timed_cpu(lambda: [fast_loop._execute(p) for p in preps])
    _, res_cpu, _ = timed_cpu(lambda: [fast_loop._case_run(c, p, r[1]) for c, p, r in zip(cases, preps, runs)])
    n = len(cases)
    return {"prepare_ms": prep_cpu / n * 1e3, "kernel_ms": exec_cpu / n * 1e3, "results_ms": res_cpu / n * 1e3}


def bench_numpy_batch(cases: int = 250, steps: int = 500) -> dict[str, Any]:
    """The numpy alternative's floor: ``cases`` plants stepped together, each 2 ms step the same
    10 stacked sub-step products as the kernel (one (cases, 18) @ (18, 12) product per sub-step)
    and nothing else: no events, no sensors, no estimator, no controller."""
    from mmam_experiments.case import paper_case as case_of
    prepared = fast_loop._prepare(case_of("mmam"), None, (), None)
    b = prepared.bundle
    n2 = 2 * b.n_g
    blocks = [np.vstack([b.powers_t[2][:, i * n2:(i + 1) * n2], b.drives_t[2][:, i * n2:(i + 1) * n2]])
              for i in range(b.n_sub)]
    z0 = np.zeros((cases, n2))
    w = np.zeros((cases, n2 + b.n_g))

    def run() -> None:
        z = z0
        for _ in range(steps):
            w[:, :n2] = z
            for m in blocks:
                z = w @ m
    run()
    best = min(timed(run)[0] for _ in range(3))
    return {"cases": cases, "steps": steps, "us_per_case_step": best / (cases * steps) * 1e6}


def sensitivity(n: int) -> dict[str, Any]:
    """One-ulp sensitivity of the reference and the fast loop's differences (module docstring)."""
    metrics = ("peak_y_m", "rms_y_m", "peak_stroke_m", "peak_vm_v", "peak_vb_v", "settling_s", "end_stop_steps")
    rows: dict[str, dict[str, list[float]]] = {"ulp": {m: [] for m in metrics}, "fast": {m: [] for m in metrics}}
    same_events = 0
    ulp_same_events = 0
    total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("base", "base_integral", "mmam", "stroke_aware", "lqr_pareto"):
            variant = Variant(mode, mode, default_weights(mode))
            for sample in sample_cases(n, seed=0):
                case = sample.case(variant, Path(tmp), 5.0)
                budget = {"mpc_budget_iterations": fast_loop.SWEEP_MPC_ITERATIONS}
                ref, ref_events = reference_events(case, **budget)
                nudged = case.replace(impulse_Ns=float(np.nextafter(case.impulse_Ns, math.inf)))
                ulp, ulp_events = reference_events(nudged, **budget)
                fast, fast_run_events = fast_events(case)
                for m in metrics:
                    scale = 1.0 if m in ("settling_s", "end_stop_steps") else max(abs(ref.metrics[m]), 1e-300)
                    rows["ulp"][m].append(abs(ulp.metrics[m] - ref.metrics[m]) / scale)
                    rows["fast"][m].append(abs(fast.metrics[m] - ref.metrics[m]) / scale)
                same_events += fast_run_events == ref_events
                ulp_same_events += ulp_events == ref_events
                total += 1
    summary = {kind: {m: {"max": float(np.max(v)), "p90": float(np.quantile(v, 0.9)),
                          "nonzero": int(np.count_nonzero(v))} for m, v in table.items()} for kind, table in rows.items()}
    return {"cases": total, "metrics": summary, "events_same_fast": same_events, "events_same_ulp": ulp_same_events}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--reference-cases", type=int, default=5)
    parser.add_argument("--reference-candidates", type=int, default=4)
    parser.add_argument("--confirm-cases", type=int, default=50)
    parser.add_argument("--full", action="store_true", help="time the reference on every run (about an hour)")
    parser.add_argument("--sensitivity", type=int, default=0, metavar="N")
    parser.add_argument("--only", choices=("ensemble", "pareto", "pareto_full", "step", "batch", "split"),
                        action="append")
    parser.add_argument("--default-blas", action="store_true",
                        help="leave BLAS's thread pool as numpy starts it (the loops as before issue 23's limit; "
                             "the ensemble and Pareto figures limit it themselves)")
    parser.add_argument("--repeats", type=int, default=1, help="repeats of the ensemble's fast/reference pair")
    args = parser.parse_args()
    if args.full:
        args.reference_cases, args.reference_candidates = 50, 42
    if fast_loop.available() is not None:
        print(f"bench_sweeps: {fast_loop.available()}", file=sys.stderr)
        return 2
    if not args.default_blas:
        fast_loop.single_threaded_blas()  # as every sweep does (both loops): one BLAS thread per process
    compile_s, _ = timed(fast_loop.warm_up)
    result: dict[str, Any] = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
                              "python": platform.python_version(), "compile_or_cache_load_s": compile_s,
                              "blas": "default pool" if args.default_blas else "one thread"}
    only = set(args.only or ("ensemble", "pareto", "pareto_full", "step", "batch", "split"))
    if args.sensitivity:
        result["sensitivity"] = sensitivity(args.sensitivity)
        only = set(args.only or ())
    if "step" in only:
        result["step"] = bench_step()
    if "batch" in only:
        result["numpy_batch"] = bench_numpy_batch()
    if "split" in only:
        result["split"] = bench_split(demo_variants())
    if "ensemble" in only:
        result["ensemble"] = bench_ensemble(demo_variants(), 50, args.reference_cases, args.repeats)
    if "pareto" in only:
        result["pareto"] = bench_pareto(args.reference_candidates, args.confirm_cases)
    if "pareto_full" in only:
        result["pareto_full"] = bench_pareto_full()
    result["fallbacks"] = dict(fast_loop.FALLBACKS)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"bench_sweeps ({result['machine']}, Python {result['python']}, single-threaded); "
          f"kernel compile or cache load {compile_s:.1f} s")
    if "step" in result:
        s = result["step"]
        print(f"per 2 ms step ({s['sub_steps']} sub-steps): fast loop kernel {s['kernel_us_per_step']:.2f} us, "
              f"bare arithmetic bound {s['bound_us_per_step']:.2f} us: {s['kernel_over_bound']:.1f}x the bound; "
              f"one 5 s case {s['case_fast_ms']:.1f} ms fast ({s['case_fast_cpu_ms']:.1f} ms CPU), "
              f"{s['case_reference_ms']:.0f} ms reference ({s['case_reference_cpu_ms']:.0f} ms CPU): "
              f"{s['case_reference_cpu_ms'] / s['case_fast_cpu_ms']:.0f}x CPU")
    if "numpy_batch" in result:
        nb = result["numpy_batch"]
        print(f"numpy batch of {nb['cases']} plants, the stacked sub-step products only (no events, sensors, "
              f"estimator or controller): {nb['us_per_case_step']:.2f} us per case and step")
    if "split" in result:
        for label, row in result["split"].items():
            print(f"fast run of {label}, CPU per run: prepare {row['prepare_ms']:.2f} ms, kernel {row['kernel_ms']:.2f} ms, "
                  f"results {row['results_ms']:.2f} ms")
    if "ensemble" in result:
        e = result["ensemble"]
        for i, r in enumerate(e["repeats"]):
            print(f"demo ensemble ({e['runs']} runs), repeat {i + 1} at load {r['load_1min']:.1f}: "
                  f"fast {r['fast_s']:.2f} s ({r['fast_cpu_s']:.2f} s CPU), reference {r['reference_s']:.0f} s "
                  f"({r['reference_cpu_s']:.0f} s CPU; scaled from {e['reference_measured_runs']} runs): "
                  f"{r['speedup']:.0f}x wall, {r['speedup_cpu']:.0f}x CPU")
        w, c = e["speedup"], e["speedup_cpu"]
        print(f"demo ensemble over {len(e['repeats'])} repeats: {w['median']:.0f}x wall [{w['min']:.0f}, {w['max']:.0f}], "
              f"{c['median']:.0f}x CPU [{c['min']:.0f}, {c['max']:.0f}] (median [range])")
    if "pareto" in result:
        p = result["pareto"]
        print(f"Pareto screening ({p['candidates']} candidates x {p['cases']} cases): fast {p['fast_s']:.1f} s, "
              f"reference {p['reference_s']:.0f} s (measured on {p['reference_measured_candidates']} candidates: "
              f"{p['reference_measured_s']:.1f} s): {p['speedup']:.0f}x; confirmation of {p['confirmed']} candidates "
              f"over {p['confirm_cases']} cases: fast {p['confirm_fast_s']:.1f} s")
    if "pareto_full" in result:
        f = result["pareto_full"]
        print(f"full Pareto run ({f['command']}): {f['screened']} screened, {f['confirmed']} confirmed over 50 cases, "
              f"pick {f['pick']}: {f['wall_s']:.1f} s wall, {f['cpu_s']:.1f} s CPU (load {f['load_1min']:.1f}); "
              + ", ".join(f"{k} {v['calls']} calls {v['wall_s']:.1f} s ({v['cpu_s']:.1f} s CPU)"
                          for k, v in f["stages"].items())
              + f"; the ensembles {', '.join(f'{t:.1f}' for t in f['ensembles_s'])} s (the last: the confirmation)")
    if "sensitivity" in result:
        s = result["sensitivity"]
        print(f"sensitivity over {s['cases']} cases (relative; settling [s] and end-stop steps absolute): "
              f"events the reference's: fast {s['events_same_fast']}, one ulp {s['events_same_ulp']}")
        for m in s["metrics"]["ulp"]:
            u, f = s["metrics"]["ulp"][m], s["metrics"]["fast"][m]
            print(f"  {m}: one ulp max {u['max']:.3g} (p90 {u['p90']:.3g}, {u['nonzero']} moved); "
                  f"fast max {f['max']:.3g} (p90 {f['p90']:.3g}, {f['nonzero']} differ)")
    if result["fallbacks"]:
        print(f"fallbacks to the reference loop: {result['fallbacks']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
