"""``sweep_bench``: the execution layer's figures (docs/scaling.md), each a ratio within one run.

::
    sweep_bench [--n 1000] [--duration 5] [--out DIR] [--json]

On the compiled fast loop (:mod:`mmam_experiments.fast_loop`), with the ensemble's three
variants over ``--n`` cases of its family (``3 n`` tasks), on a local cluster started here with
the commands of docs/scaling.md (:func:`mmam_experiments.execution.start_local_cluster`):

1. the cluster with **1 worker**, then with **2 workers** (fresh clusters; each worker's
   start-up, its imports and numba's cached kernel, is timed once before the sweep and
   reported apart: a cluster outlives a sweep); each task's time inside the worker is
   measured (``time.perf_counter`` around the case): *busy*;
2. the local pool of 2 processes (``--jobs 2``), the default;
3. ``ensemble --n N --cluster ADDRESS --out DIR`` on the 2-worker cluster: the command line to
   the end, its bands written into ``DIR/results.json``.

It reports, with the load average before and after (the machine is shared: the figures are
of this hour): wall times; the speed-up (wall with 1 worker / wall with 2); the CPU-time
efficiency of 2 workers (busy / (wall x 2)); the engine's overhead (1 - busy / wall with
1 worker: scheduling, serialization, the workers' warm-up; with 1 worker there is no
imbalance in it); the overhead per task (that, per task); and whether the cluster's per-case
metrics equal the local pool's bit for bit. Nothing here is a test.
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


def _warm(address: str) -> float:
    """Each worker's start-up, once: the imports and numba's cached kernel [s of wall]. A
    cluster lives longer than one sweep; this is not the engine's overhead per sweep."""
    from distributed import Client

    started = time.perf_counter()
    with Client(address, timeout=execution.CONNECT_TIMEOUT_S, set_as_default=False) as client:
        client.run(_warm_worker)
    return time.perf_counter() - started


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


def run_bench(n: int = 1000, duration_s: float = 5.0, out: str | Path | None = None) -> dict[str, Any]:
    """The figures of the module docstring."""
    folder = Path(out) if out else Path(tempfile.mkdtemp(prefix="mmam_sweep_bench_"))
    folder.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"n": n, "tasks": 3 * n, "duration_s": duration_s, "loop": "fast (numba)",
                              "load_before": _load(), "cpus": os.cpu_count()}
    warm_up()
    walls: dict[int, float] = {}
    busy: dict[int, float] = {}
    cluster_metrics = None
    for workers in (1, 2):
        cluster = execution.start_local_cluster(workers, folder / f"cluster_{workers}")
        try:
            report[f"warm_up_{workers}_s"] = _warm(cluster.address)
            with execution.use_engine(execution.Engine(cluster=cluster.address)):
                walls[workers], busy[workers], cluster_metrics = _sweep(n, duration_s, None, f"{workers} workers")
            if workers == 2:
                started = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()):  # its table: in --out
                    code = ensemble.main(["--n", str(n), "--duration", str(duration_s), "--quiet",
                                          "--cluster", cluster.address, "--out", str(folder / "ensemble")])
                report["cli_wall_s"] = time.perf_counter() - started
                report["cli_exit"] = code
        finally:
            cluster.stop()
    wall_pool, busy_pool, pool_metrics = _sweep(n, duration_s, 2, "local pool")
    results = folder / "ensemble" / "results.json"
    report["cli_bands_written"] = results.exists() and bool(json.loads(results.read_text(encoding="utf-8"))["bands"])
    report.update({
        "wall_1_worker_s": walls[1], "wall_2_workers_s": walls[2], "wall_local_pool_s": wall_pool,
        "busy_1_worker_s": busy[1], "busy_2_workers_s": busy[2], "busy_local_pool_s": busy_pool,
        "speedup_2_over_1": walls[1] / walls[2],
        "efficiency_2_workers": busy[2] / (walls[2] * 2),
        "efficiency_local_pool": busy_pool / (wall_pool * 2),
        "overhead_fraction_1_worker": 1.0 - busy[1] / walls[1],
        "overhead_per_task_ms": 1e3 * (walls[1] - busy[1]) / (3 * n),
        "task_ms": 1e3 * busy[1] / (3 * n),
        "cluster_equals_pool": execution.bits(cluster_metrics) == execution.bits(pool_metrics),
        "chunk": execution.chunk_size(3 * n, 2),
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
    per_task_s = report["busy_1_worker_s"] / report["tasks"]
    overhead_s = max(0.0, report["wall_1_worker_s"] - report["busy_1_worker_s"]) / report["tasks"]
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
    """The figures as a markdown table."""
    r = report
    rows = [
        ("ensemble", f"{r['n']} cases x 3 variants = {r['tasks']} tasks, {r['duration_s']:g} s each, {r['loop']} loop"),
        ("load average (1, 5, 15 min) before / after", f"{r['load_before']} / {r['load_after']} ({r['cpus']} cores)"),
        ("wall: 1 worker / 2 workers / local pool (2)",
         f"{r['wall_1_worker_s']:.1f} s / {r['wall_2_workers_s']:.1f} s / {r['wall_local_pool_s']:.1f} s"),
        ("speed-up, 2 workers over 1", f"{r['speedup_2_over_1']:.2f}x"),
        ("CPU-time efficiency, 2 workers (busy / (wall x 2))", f"{100 * r['efficiency_2_workers']:.1f} %"),
        ("the same, local pool of 2", f"{100 * r['efficiency_local_pool']:.1f} %"),
        ("engine overhead, 1 worker (1 - busy / wall)", f"{100 * r['overhead_fraction_1_worker']:.1f} %"),
        ("overhead per task / a task's time", f"{r['overhead_per_task_ms']:.2f} ms / {r['task_ms']:.1f} ms "
                                              f"(chunks of {r['chunk']})"),
        ("workers' start-up, once (imports, numba cache): 1 / 2 workers",
         f"{r['warm_up_1_s']:.1f} s / {r['warm_up_2_s']:.1f} s"),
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
    add_standard_options(parser, "out", "json", out_holds="the clusters' logs, the ensemble's results.json")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``sweep_bench``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        report = run_bench(args.n, args.duration, args.out)
        if args.json:
            return print_json(report, "sweep_bench")
        sys.stdout.write(markdown(report))
        return 0
    return run_tool("sweep_bench", work)


if __name__ == "__main__":
    raise SystemExit(main())
