"""``sweep_bench``: the execution layer's figures (docs/scaling.md), each a ratio within one run.

::
    sweep_bench [--n 1000] [--duration 5] [--rounds R] [--speedup-only] [--out DIR] [--json]

On the compiled fast loop (:mod:`mmam_experiments.fast_loop`), with the ensemble's three
variants over ``--n`` cases of its family (``3 n`` tasks), on a local cluster started here with
the commands of docs/scaling.md (:func:`mmam_experiments.execution.start_local_cluster`):

1. the cluster with **1 worker**, then with **2 workers** (fresh clusters; the cluster's
   start-up, each worker's imports and numba's cached kernel and the scheduler's import of this
   package, is timed once before the sweep and reported apart: a cluster outlives a sweep);
   each task's time inside the worker is
   measured (``time.perf_counter`` around the case): *busy*;
2. the local pool of 2 processes (``--jobs 2``), the default;
3. ``ensemble --n N --cluster ADDRESS --out DIR`` on the 2-worker cluster: the command line to
   the end, its bands written into ``DIR/results.json``.

It reports, with the load average before and after (the machine is shared: the figures are
of this hour): wall times; the speed-up (wall with 1 worker / wall with 2); the CPU-time
efficiency of 2 workers (busy / (wall x 2)); the engine's overhead (1 - busy / wall with
1 worker: scheduling, serialization, the workers' warm-up; with 1 worker there is no
imbalance in it); the overhead per task (that, per task); and whether the cluster's per-case
metrics equal the local pool's bit for bit.

``--rounds R`` runs step 1 R times, interleaved (1 then 2 workers, then 2 then 1, ...), each
sweep on a fresh cluster: the speed-up is then the median of the rounds' ratios, with their
range and the load average at the start of each sweep. ``--speedup-only`` runs step 1 alone
(for a short quiet window). Nothing here is a test.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_controller.design import LQR_DESIGNS, paper_weights
from mmam_experiments import execution
from mmam_experiments.fast_loop import warm_up
from mmam_experiments.studies import ensemble

__all__ = ["Timed", "run_bench", "markdown", "estimates", "estimate_s", "main"]


class Timed:
    """``fn`` and the time spent in it [s]: ``(result, busy_s)`` (module-level: picklable)."""

    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def __call__(self, task: Any) -> tuple[Any, float]:
        started = time.perf_counter()
        out = self.fn(task)
        return out, time.perf_counter() - started


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _warm_worker() -> None:
    warm_up()


def _warm(address: str) -> tuple[float, float]:
    """The cluster's start-up, once: (each worker's imports and numba's cached kernel, the
    scheduler's import of this package (:func:`execution.warm_scheduler`)) [s of wall]. A
    cluster lives longer than one sweep; this is not the engine's overhead per sweep."""
    from distributed import Client

    with Client(address, timeout=execution.CONNECT_TIMEOUT_S, set_as_default=False) as client:
        started = time.perf_counter()
        client.run(_warm_worker)
        workers = time.perf_counter() - started
        execution.warm_scheduler(client, wait=True)
        return workers, time.perf_counter() - started - workers


def _sweep(n: int, duration_s: float, jobs: int | None, label: str) -> tuple[float, float, dict[str, Any]]:
    """(wall [s], busy [s], metrics) of one ensemble through the execution layer."""
    variants = [ensemble.Variant(m, m, paper_weights(m)) for m in LQR_DESIGNS]
    samples = ensemble.sample_cases(n, 0)
    tasks = [(v, s, None, duration_s) for v in variants for s in samples]
    started = time.perf_counter()
    rows = execution.run_tasks(Timed(ensemble._run_core), tasks, jobs=jobs, label=label, progress=False)
    wall = time.perf_counter() - started
    metrics: dict[str, Any] = {}
    for (label_, index, values), _busy in rows:
        metrics.setdefault(label_, {})[index] = values
    return wall, sum(busy for _row, busy in rows), metrics


def _median(values: Sequence[float]) -> float:
    ordered = sorted(values)
    middle = len(ordered) // 2
    return ordered[middle] if len(ordered) % 2 else 0.5 * (ordered[middle - 1] + ordered[middle])


def run_bench(n: int = 1000, duration_s: float = 5.0, out: str | Path | None = None, *, rounds: int = 1,
              speedup_only: bool = False) -> dict[str, Any]:
    """The figures of the module docstring. ``rounds``: the 1- and 2-worker sweeps that many
    times, interleaved (1, 2, then 2, 1, ...: a load that drifts during the run weighs on both),
    each on a fresh cluster; the speed-up is the median of the rounds' ratios, the efficiency and
    the overhead are of the rounds' sums. ``speedup_only``: those rounds alone (no local pool, no
    ``ensemble --cluster`` run): what fits into a short quiet window."""
    folder = Path(out) if out else Path(tempfile.mkdtemp(prefix="mmam_sweep_bench_"))
    folder.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"n": n, "tasks": 3 * n, "duration_s": duration_s, "loop": "fast (numba)",
                              "load_before": _load(), "cpus": os.cpu_count(), "rounds": rounds,
                              "speedup_only": speedup_only}
    warm_up()
    walls: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}
    warms: dict[int, list[float]] = {1: [], 2: []}
    imports: dict[int, list[float]] = {1: [], 2: []}
    metrics: list[str] = []
    per_round: list[dict[str, Any]] = []
    for number in range(rounds):
        loads: dict[int, str] = {}
        for workers in ((1, 2) if number % 2 == 0 else (2, 1)):
            cluster = execution.start_local_cluster(workers, folder / f"cluster_{workers}_{number}")
            try:
                warm_s, import_s = _warm(cluster.address)
                warms[workers].append(warm_s)
                imports[workers].append(import_s)
                loads[workers] = _load()
                with execution.use_engine(execution.Engine(cluster=cluster.address)):
                    wall, used, found = _sweep(n, duration_s, None, f"{workers} workers")
                walls[workers].append(wall)
                busy[workers].append(used)
                metrics.append(execution.bits(found))
                if workers == 2 and number == 0 and not speedup_only:
                    started = time.perf_counter()
                    with contextlib.redirect_stdout(io.StringIO()):  # its table: in --out
                        code = ensemble.main(["--n", str(n), "--duration", str(duration_s), "--quiet",
                                              "--cluster", cluster.address, "--out", str(folder / "ensemble")])
                    report["cli_wall_s"] = time.perf_counter() - started
                    report["cli_exit"] = code
            finally:
                cluster.stop()
        per_round.append({"wall_1_worker_s": walls[1][-1], "wall_2_workers_s": walls[2][-1],
                          "speedup_2_over_1": walls[1][-1] / walls[2][-1], "load_at_1_worker_start": loads[1],
                          "load_at_2_workers_start": loads[2], "order": "1, 2" if number % 2 == 0 else "2, 1"})
    report["per_round"] = per_round
    if not speedup_only:
        wall_pool, busy_pool, pool_metrics = _sweep(n, duration_s, 2, "local pool")
        results = folder / "ensemble" / "results.json"
        report["cli_bands_written"] = results.exists() and bool(json.loads(results.read_text(encoding="utf-8"))["bands"])
        report.update({"wall_local_pool_s": wall_pool, "busy_local_pool_s": busy_pool,
                       "efficiency_local_pool": busy_pool / (wall_pool * 2),
                       "cluster_equals_pool": execution.bits(pool_metrics) == metrics[0]})
    report.update({
        "wall_1_worker_s": _median(walls[1]), "wall_2_workers_s": _median(walls[2]),
        "busy_1_worker_s": sum(busy[1]) / rounds, "busy_2_workers_s": sum(busy[2]) / rounds,
        "speedup_2_over_1": _median([r["speedup_2_over_1"] for r in per_round]),
        "speedup_range": [min(r["speedup_2_over_1"] for r in per_round), max(r["speedup_2_over_1"] for r in per_round)],
        "efficiency_2_workers": sum(busy[2]) / (sum(walls[2]) * 2),
        "overhead_fraction_1_worker": 1.0 - sum(busy[1]) / sum(walls[1]),
        "overhead_per_task_ms": 1e3 * (sum(walls[1]) - sum(busy[1])) / (3 * n * rounds),
        "task_ms": 1e3 * sum(busy[1]) / (3 * n * rounds),
        "clusters_agree": len(set(metrics)) == 1,
        "chunk": execution.chunk_size(3 * n, 2),
        "warm_up_1_s": _median(warms[1]), "warm_up_2_s": _median(warms[2]),
        "scheduler_import_s": _median(imports[1] + imports[2]),
        "load_after": _load(),
    })
    (folder / "report.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    return report


PARETO_CONFIRMATION_TASKS = 62 * 8 + 24 * 50
"""The full Pareto confirmation of docs/beyond_paper.md in tasks of one 5 s case: the screening
(62 candidates x 8 cases) and the confirmation (24 candidates x 50 cases)."""


def estimate_s(report: dict[str, Any], tasks: int, machines: int, cores: int = 2) -> float:
    """Wall time [s] of ``tasks`` 5 s cases on ``machines`` of ``cores`` workers, from the run's
    figures: a task's busy time with 1 worker, divided over the workers at the efficiency
    measured with 2, plus the engine's overhead per task; the workers' start-up not included
    (once per cluster, :func:`_warm`)."""
    workers = machines * cores
    per_task_s = report["task_ms"] / 1e3
    overhead_s = max(0.0, report["overhead_per_task_ms"]) / 1e3
    return tasks * per_task_s / (workers * report["efficiency_2_workers"]) + tasks * overhead_s / workers


def estimates(report: dict[str, Any]) -> str:
    """The estimates of docs/scaling.md as a markdown table (machines of 2 cores)."""
    lines = ["| machines (2 workers each) | 1,000-case ensemble (3,000 tasks) | full Pareto confirmation "
             f"({PARETO_CONFIRMATION_TASKS:,} tasks) |", "|---|---|---|"]
    for machines in (1, 2, 4, 8, 16):
        lines.append(f"| {machines} | {estimate_s(report, 3000, machines) / 60:.1f} min | "
                     f"{estimate_s(report, PARETO_CONFIRMATION_TASKS, machines) / 60:.1f} min |")
    return "\n".join(lines) + "\n"


def markdown(report: dict[str, Any]) -> str:
    """The figures as a markdown table (the rows of what was run)."""
    r = report
    rounds = r.get("rounds", 1)
    pool = "wall_local_pool_s" in r
    walls = f"{r['wall_1_worker_s']:.1f} s / {r['wall_2_workers_s']:.1f} s"
    rows = [
        ("ensemble", f"{r['n']} cases x 3 variants = {r['tasks']} tasks, {r['duration_s']:g} s each, {r['loop']} loop"),
        ("load average (1, 5, 15 min) before / after", f"{r['load_before']} / {r['load_after']} ({r['cpus']} cores)"),
        ("wall: 1 worker / 2 workers" + (" / local pool (2)" if pool else "") + (f", median of {rounds}" if rounds > 1 else ""),
         walls + (f" / {r['wall_local_pool_s']:.1f} s" if pool else "")),
        ("speed-up, 2 workers over 1" + (f": median [min, max] of {rounds} rounds" if rounds > 1 else ""),
         f"{r['speedup_2_over_1']:.2f}x" + (f" [{r['speedup_range'][0]:.2f}, {r['speedup_range'][1]:.2f}]"
                                           if rounds > 1 else "")),
        ("CPU-time efficiency, 2 workers (busy / (wall x 2))", f"{100 * r['efficiency_2_workers']:.1f} %"),
    ]
    if pool:
        rows.append(("the same, local pool of 2", f"{100 * r['efficiency_local_pool']:.1f} %"))
    rows += [
        ("engine overhead, 1 worker (1 - busy / wall)", f"{100 * r['overhead_fraction_1_worker']:.1f} %"),
        ("overhead per task / a task's time", f"{r['overhead_per_task_ms']:.2f} ms / {r['task_ms']:.1f} ms "
                                              f"(chunks of {r['chunk']})"),
        ("cluster's start-up, once: workers' imports and numba cache, 1 / 2 workers",
         f"{r['warm_up_1_s']:.1f} s / {r['warm_up_2_s']:.1f} s"),
        ("the same: the scheduler's import of mmam_experiments (median of the clusters)",
         f"{r['scheduler_import_s']:.2f} s"),
    ]
    if rounds > 1:
        rows.append(("rounds (run order; wall 1 worker, 2 workers: speed-up; load at the 1- / 2-worker start)",
                     "; ".join(f"{x['order']}: {x['wall_1_worker_s']:.1f} s, {x['wall_2_workers_s']:.1f} s: "
                               f"{x['speedup_2_over_1']:.2f}x ({x['load_at_1_worker_start']} / "
                               f"{x['load_at_2_workers_start']})" for x in r["per_round"])))
    if "clusters_agree" in r:
        rows.append(("every cluster sweep's metrics equal, bit for bit", "yes" if r["clusters_agree"] else "NO"))
    if pool:
        rows += [
            ("cluster's metrics equal the pool's, bit for bit", "yes" if r["cluster_equals_pool"] else "NO"),
            ("`ensemble --cluster` to the end, bands written",
             f"exit {r['cli_exit']}, {r['cli_wall_s']:.1f} s, bands {'written' if r['cli_bands_written'] else 'MISSING'}"),
        ]
    return ("| figure | value |\n|---|---|\n" + "".join(f"| {a} | {b} |\n" for a, b in rows) + "\n"
            + estimates(report))


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="sweep_bench", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=number_in(1, 100_000, integer=True), default=1000,
                        help="cases of the ensemble's family (3 variants each); [1, 100000] (1000)")
    parser.add_argument("--duration", type=number_in(1.0, 60.0, "s", low_open=True), default=5.0, metavar="S",
                        help="simulated time per case; (1, 60] s (5)")
    parser.add_argument("--rounds", type=number_in(1, 20, integer=True), default=1,
                        help="the 1- and 2-worker sweeps this many times, interleaved; [1, 20] (1)")
    parser.add_argument("--speedup-only", action="store_true",
                        help="only those rounds: no local pool, no ensemble --cluster run")
    add_standard_options(parser, "out", "json", out_holds="the clusters' logs, the ensemble's results.json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``sweep_bench``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        report = run_bench(args.n, args.duration, args.out, rounds=args.rounds, speedup_only=args.speedup_only)
        if args.json:
            return print_json(report, "sweep_bench")
        sys.stdout.write(markdown(report))
        return 0
    return run_tool("sweep_bench", work)


if __name__ == "__main__":
    raise SystemExit(main())
