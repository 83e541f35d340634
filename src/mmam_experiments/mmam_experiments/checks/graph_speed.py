"""The graph's speed, each figure against the limit measured in the same run (the library of
``bench``, :mod:`mmam_experiments.checks.bench`; docs/benchmarks.md, section "The graph").

:func:`run_bench` measures, :func:`markdown` writes the tables, :func:`write_docs` puts them
between the ``bench`` markers of docs/benchmarks.md. What is measured is listed in the
docstring of :mod:`mmam_experiments.checks.bench`. Timings are of this machine at this hour:
nothing here is a test.
"""

from __future__ import annotations

import contextlib
import cProfile
import multiprocessing
import os
import platform
import pstats
import re
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.case import paper_case
from mmam_experiments.runners.bare_graph import BARE_NODES, STEPPING_REPORT, BareVariant, run_in_process
from mmam_experiments.runners.impulse_experiment import run_graph_experiment
from mmam_experiments.runners.processes import ProcessGraph
from mmam_experiments.runners.run_graph import run_graph_case, wall_clock_report
from mmam_plant_sim.model import build_linear_model, discretize
from mmam_plant_sim.simulator import NonlinearOptions, PlantSimulator

__all__ = ["run_bench", "markdown", "write_docs"]

PERIOD_S = 0.002
_LOG_TIME = re.compile(r"\[(\d+\.\d+)\]")


def _machine() -> dict[str, Any]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    return {"cpu": model, "cores": os.cpu_count(), "avx512": " avx512f" in flags,
            "python": platform.python_version(), "load_average": [round(x, 2) for x in os.getloadavg()],
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


# ----------------------------------------------------------------------------- 1. one process
def one_process(duration_s: float, executor: str) -> dict[str, float]:
    """Real and bare graph in one process on ``executor``: simulated s per wall s."""
    with _environment({"MMAM_EXECUTOR": executor}):
        real = run_graph_experiment(paper_case("mmam", duration_s=duration_s))
        limit = run_in_process(int(round(duration_s / PERIOD_S)), executor)
    rtf = duration_s / real["stepping_wall_s"]
    limit_rtf = PERIOD_S / limit
    return {"rtf": rtf, "limit_rtf": limit_rtf, "of_limit": rtf / limit_rtf}


_PROFILE_PARTS = {
    "plant simulator (PlantSimulator.step)": [("simulator.py", "step")],
    "controller core (LqrController.update / observe)": [("controller.py", "update"), ("controller.py", "observe")],
    "estimator core (MultirateKalman updates)": [("kalman.py", "accel_update"), ("kalman.py", "vision_update")],
    "publish (serialisation, middleware hand-off)": [("publisher.py", "publish")],
}
_CALLBACKS = [("plant_node.py", "_on_command"), ("controller_node.py", "_on_estimate"),
              ("controller_node.py", "_on_lvdt"), ("controller_node.py", "_on_encoder"),
              ("estimator_node.py", "_on_accel"), ("estimator_node.py", "_on_vision"),
              ("accelerometer_node.py", "_on_truth"), ("vision_node.py", "_on_truth"),
              ("impulse_experiment.py", "callback")]


def profile_one_process(duration_s: float) -> dict[str, float]:
    """Where the one-process lockstep graph's time goes, as shares of the run under cProfile.

    cProfile slows Python code more than the executor's C++, so the Python shares are upper
    bounds. Shares of the stepping time (step 0 to the stop); "executor, timers, middleware"
    is that minus every subscription callback.
    """


    profiler = cProfile.Profile()
    profiler.enable()
    result = run_graph_experiment(paper_case("mmam", duration_s=duration_s))
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]

    def cumulative(keys: list[tuple[str, str]]) -> float:
        return sum(entry[3] for (file, _line, name), entry in stats.items()
                   if any(file.endswith("/" + f) and name == n for f, n in keys))

    total = result["stepping_wall_s"]  # step 0 to the stop; the callbacks run only then
    shares = {label: cumulative(keys) / total for label, keys in _PROFILE_PARTS.items()}
    callbacks = cumulative(_CALLBACKS) / total
    shares["node callbacks, all (incl. the above and their publish calls)"] = callbacks
    shares["executor, timers, middleware (the rest)"] = 1.0 - callbacks
    return shares


# ----------------------------------------------------------------------------- 2. processes
def _log_seconds(text: str, first: str, last: str) -> float:
    start = stop = None
    for line in text.splitlines():
        match = _LOG_TIME.search(line)
        if match and first in line and start is None:
            start = float(match.group(1))
        if match and last in line:
            stop = float(match.group(1))
    if start is None or stop is None:
        raise RuntimeError(f"log lines {first!r} / {last!r} not found")
    return stop - start


def processes_real(duration_s: float, out: Path, wall_clock: bool = False) -> dict[str, Any]:
    """``run_graph`` (lockstep, or ``--wall-clock``) of ``mmam``: rtf from the plant's log, or the report."""
    result = run_graph_case(paper_case("mmam", duration_s=duration_s), out, log=lambda _l: None, wall_clock=wall_clock)
    if not result.ok:
        raise RuntimeError("; ".join(result.errors))
    if wall_clock:
        return wall_clock_report(result, 0.5)
    assert result.logs is not None
    seconds = _log_seconds((result.logs / "plant.log").read_text(), "step 0 published", "plant: stopped at")
    return {"rtf": duration_s / seconds}


def processes_limit(steps: int, out: Path, env: dict[str, str] | None = None) -> float:
    """The bare graph as processes with the real recorder: simulated s per wall s."""
    executables = {name: ("mmam_experiments", "bare_graph") for name in BARE_NODES}
    executables["recorder"] = ("mmam_bag", "recorder")
    extra = {name: ["--node", name, "--steps", str(steps)] for name in BARE_NODES}
    params: dict[str, dict[str, Any]] = {name: {"use_sim_time": True} for name in BARE_NODES}
    params["recorder"] = {"output": str(out / "bag"), "use_sim_time": True}
    with _environment(env or {}), ProcessGraph(out, params, extra_args=extra, executables=executables) as graph:
        graph.start_all(["recorder", *BARE_NODES])
        rc = graph.wait_exit("plant", 600.0)
        graph.stop([n for n in ("recorder", *BARE_NODES) if n != "plant"])
        if rc != 0:
            raise RuntimeError(f"bare plant exited with {rc} (see {graph.logs / 'plant.log'})")
        text = graph.log_text("plant")
    line = next(row for row in text.splitlines() if row.startswith(STEPPING_REPORT))
    n, seconds = int(line.split()[2]), float(line.split()[5])
    return n * PERIOD_S / seconds


# ----------------------------------------------------------------------------- 4. choices
CHOICES: dict[str, dict[str, Any]] = {
    "graph's pattern (SENSOR_QOS depth 200)": {}, "bundled sensor message (LVDT + encoder in one)": {"bundled": True},
    "sensor depth 1": {"sensor_depth": 1}, "sensor depth 10": {"sensor_depth": 10}}


def choices(steps: int, rounds: int) -> dict[str, float]:
    """The bare graph in one process (events executor) per variant of the message pattern.

    Interleaved ``rounds`` times, best of each: simulated s per wall s.
    """

    best = {name: 0.0 for name in CHOICES}
    for _ in range(rounds):
        for name, change in CHOICES.items():
            best[name] = max(best[name], PERIOD_S / run_in_process(steps, "events", variant=BareVariant(**change)))
    return best


# ----------------------------------------------------------------------------- 3. load, FIFO
def _burn(stop_at: float) -> None:
    while time.monotonic() < stop_at:
        pass


def with_load(n: int, seconds: float, work: Callable[[], Any]) -> Any:
    """Run ``work()`` while ``n`` processes busy-loop (at most ``seconds``)."""
    context = multiprocessing.get_context("fork")
    procs = [context.Process(target=_burn, args=(time.monotonic() + seconds,), daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    try:
        return work()
    finally:
        for p in procs:
            p.terminate()
            p.join()


def sched_fifo_permitted() -> str:
    """Whether this process may take SCHED_FIFO (what real-time scheduling would need)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except PermissionError:
        return "not permitted (no CAP_SYS_NICE / RLIMIT_RTPRIO here)"
    except (AttributeError, OSError) as exc:
        return f"not available ({exc})"
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return "permitted"


# ----------------------------------------------------------------------------- 5. plant step
def plant_step_us(steps: int) -> dict[str, float]:
    """CPU microseconds per 2 ms step: numpy ZOH baseline, linear and non-linear PlantSimulator."""

    rig = load_rig_parameters()
    rng = np.random.default_rng(0)
    inputs = rng.normal(size=(steps, 3))
    d = discretize(build_linear_model(rig, 3), PERIOD_S)

    def best(fn: Callable[[int], None], n: int, repeats: int = 5) -> float:
        # CPU time of this process, best of the repeats: the step's cost without the waits
        # of a shared machine (wall time there also counts the other jobs' turns).
        times = []
        for _ in range(repeats):
            start = time.process_time()
            fn(n)
            times.append((time.process_time() - start) / n)
        return min(times) * 1e6

    def baseline(n: int) -> None:
        x = np.zeros(d.A.shape[0])
        for k in range(n):
            x = d.A @ x + d.B @ inputs[k]

    linear = PlantSimulator(rig, 3, NonlinearOptions.linear())
    nonlinear = PlantSimulator(rig, 3, NonlinearOptions())

    def run(sim: PlantSimulator, scale: float) -> Callable[[int], None]:
        def fn(n: int) -> None:
            for k in range(n):
                u = inputs[k]
                sim.step(PERIOD_S, float(u[0]), scale * float(u[1]), float(u[2]))
        return fn

    base = best(baseline, steps)
    return {"baseline_us": base, "linear_us": best(run(linear, 1.0), steps),
            "nonlinear_us": best(run(nonlinear, 3.0), max(200, steps // 2))}


# ----------------------------------------------------------------------------- all
def run_bench(quick: bool = False, load: int = 2,
              log: Callable[[str], None] = lambda s: print(s, file=sys.stderr),
              sched_fifo: bool = False) -> dict[str, Any]:
    """Every measurement of the module docstring; a JSON-ready dict."""
    out: dict[str, Any] = {"machine": _machine(), "quick": quick}
    sim_s = 2.0 if quick else 6.0
    wall_s = 10.0 if quick else 60.0
    with tempfile.TemporaryDirectory(prefix="mmam_bench_") as tmp:
        root = Path(tmp)
        log(f"bench: 1/5 lockstep, one process ({sim_s:g} s simulated)")
        events = one_process(sim_s, "events")
        single = one_process(sim_s, "single")
        out["one_process"] = {"events": events, "single": single}
        log(f"bench: 2/5 lockstep, separate processes ({sim_s:g} s simulated)")
        out["processes"] = {"rtf": processes_real(sim_s, root / "graph")["rtf"],
                            "limit_rtf": processes_limit(int(sim_s / PERIOD_S), root / "bare")}
        if not quick:
            out["processes"]["limit_rtf_udp"] = processes_limit(
                int(sim_s / PERIOD_S), root / "bare_udp", {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})
            out["processes"]["single_rtf"] = _with_env({"MMAM_EXECUTOR": "single"},
                                                       lambda: processes_real(sim_s, root / "graph_single")["rtf"])
        log(f"bench: 3/5 wall clock, 2 ms, separate processes ({wall_s:g} s)")
        report = processes_real(wall_s, root / "wall", wall_clock=True)
        out["wall_clock"] = {"quiet": _wall_summary(report)}
        if not quick and load > 0:
            log(f"bench: 3/5 the same under {load} busy processes")
            report = with_load(load, wall_s + 60.0, lambda: processes_real(wall_s, root / "wall_load", wall_clock=True))
            out["wall_clock"][f"load_{load}"] = _wall_summary(report)
        out["wall_clock"]["sched_fifo"] = sched_fifo_permitted()
        if sched_fifo and out["wall_clock"]["sched_fifo"] == "permitted" and load > 0:
            report = with_load(load, wall_s + 60.0, lambda: _with_env(
                {"MMAM_SCHED_FIFO": "10"}, lambda: processes_real(wall_s, root / "wall_fifo", wall_clock=True)))
            out["wall_clock"][f"load_{load}_sched_fifo"] = _wall_summary(report)
        log("bench: 4/5 the choices (bare graph, one process)")
        out["choices"] = choices(300 if quick else 2000, 2 if quick else 3)
        log("bench: 5/5 the plant step; a profile of row 1")
        out["plant_step"] = plant_step_us(400 if quick else 2000)
        out["profile_one_process"] = profile_one_process(1.0 if quick else sim_s)
    out["lockstep_one_process_rtf"] = out["one_process"]["events"]["rtf"]
    out["lockstep_one_process_limit_rtf"] = out["one_process"]["events"]["limit_rtf"]
    out["lockstep_processes_rtf"] = out["processes"]["rtf"]
    out["wall_clock_latency_p99_ms"] = out["wall_clock"]["quiet"]["latency_p99_ms"]
    out["wall_clock_missed_fraction"] = out["wall_clock"]["quiet"]["missed_fraction"]
    out["plant_step_nonlinear_us"] = out["plant_step"]["nonlinear_us"]
    log("bench: done")
    return out


@contextlib.contextmanager
def _environment(changes: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``changes`` inside the block, as it was after it."""
    saved = dict(os.environ)
    os.environ.update(changes)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _with_env(env: dict[str, str], work: Callable[[], Any]) -> Any:
    with _environment(env):
        return work()


def _wall_summary(report: dict[str, Any]) -> dict[str, Any]:
    timing = report["timing"]
    return {
        "latency_p50_ms": timing["latency_ms"]["p50"], "latency_p99_ms": timing["latency_ms"]["p99"],
        "latency_max_ms": timing["latency_ms"]["max"], "missed_fraction": timing["missed_fraction"],
        "period_p99_ms": timing["period_ms"]["p99"], "recorder_dropped": report["recorder"]["dropped"],
        "cpu_share": {name: round(v["share"], 3) for name, v in report["cpu"].items()},
        "peak_y_mm": 1e3 * report["metrics"]["peak_y_m"],
    }


def markdown(result: dict[str, Any]) -> str:
    """The bench as docs/benchmarks.md's tables."""
    m = result["machine"]
    one, proc, wall, plant = result["one_process"], result["processes"], result["wall_clock"], result["plant_step"]
    lines = [
        f"`scripts/bench.sh{' --quick' if result['quick'] else ''} --write-docs` on {m['date']}: {m['cpu']}, "
        f"{m['cores']} cores{' (AVX-512)' if m['avx512'] else ''}, Python {m['python']}, load average at the start "
        f"{', '.join(str(x) for x in m['load_average'])}.",
        "",
        "| figure | measured | limit (bare graph, same run) | of the limit | goal |",
        "|---|---|---|---|---|",
        f"| 1. lockstep, one process, events executor [× real time] | {one['events']['rtf']:.2f} | "
        f"{one['events']['limit_rtf']:.2f} | {one['events']['of_limit']:.2f} | ≥ 2, ≥ 0.6 of the limit |",
        f"| 1. lockstep, one process, single-threaded executor [× real time] | {one['single']['rtf']:.2f} | "
        f"{one['single']['limit_rtf']:.2f} | {one['single']['of_limit']:.2f} | – |",
        f"| 2. lockstep, separate processes, recorder on [× real time] | {proc['rtf']:.2f} | {proc['limit_rtf']:.2f} | "
        f"{proc['rtf'] / proc['limit_rtf']:.2f} | ≥ 1 |",
    ]
    if "single_rtf" in proc:
        lines.append(f"| 2. the same, single-threaded executor [× real time] | {proc['single_rtf']:.2f} | – | – | – |")
    if "limit_rtf_udp" in proc:
        lines.append(f"| 4. bare processes, Fast DDS UDP loopback instead of shared memory [× real time] | – | "
                     f"{proc['limit_rtf_udp']:.2f} | – | – |")
    lines += ["", "| wall clock, 2 ms, separate processes, recorder on | latency p50 / p99 / max [ms] | periods "
              "without their command | step period p99 [ms] | recorder drops | CPU share per process | goal |",
              "|---|---|---|---|---|---|---|"]
    for label, w in ((k, v) for k, v in wall.items() if isinstance(v, dict)):
        shares = ", ".join(f"{k} {v:.0%}" for k, v in w["cpu_share"].items())
        lines.append(f"| {label} | {w['latency_p50_ms']:.2f} / {w['latency_p99_ms']:.2f} / {w['latency_max_ms']:.1f} | "
                     f"{w['missed_fraction']:.1%} | {w['period_p99_ms']:.2f} | {w['recorder_dropped']} | {shares} | "
                     "p99 < 1 ms, < 0.5 %, 0 drops |")
    if "choices" in result:
        base = next(iter(result["choices"].values()))
        lines += ["", "| 4. message pattern (bare graph, one process, events executor, best of interleaved runs) | "
                  "× real time | vs the graph's pattern |", "|---|---|---|"]
        lines += [f"| {name} | {rtf:.2f} | {rtf / base:.2f} |" for name, rtf in result["choices"].items()]
    if "profile_one_process" in result:
        lines += ["", "| where row 1's time goes (cProfile: Python parts are upper bounds) | share |", "|---|---|"]
        lines += [f"| {label} | {share:.0%} |" for label, share in result["profile_one_process"].items()]
    lines += ["", f"SCHED_FIFO: {wall['sched_fifo']}.", "",
              "| plant step (2 ms), CPU time, best of 5 | µs | vs numpy ZOH | goal |", "|---|---|---|---|",
              f"| numpy ZOH `A x + B u` | {plant['baseline_us']:.1f} | 1 | – |",
              f"| linear path | {plant['linear_us']:.1f} | {plant['linear_us'] / plant['baseline_us']:.1f} | – |",
              f"| non-linear path (0.2 ms sub-steps) | {plant['nonlinear_us']:.1f} | "
              f"{plant['nonlinear_us'] / plant['baseline_us']:.1f} | ≤ 100 |"]
    return "\n".join(lines) + "\n"


_BEGIN, _END = "<!-- bench begin: scripts/bench.sh --write-docs -->", "<!-- bench end -->"


def write_docs(text: str, doc: Path) -> None:
    """Replace the block between the bench markers of ``doc``."""
    body = doc.read_text(encoding="utf-8")
    if _BEGIN not in body or _END not in body:
        raise RuntimeError(f"{doc}: no bench markers ({_BEGIN} ... {_END})")
    head, rest = body.split(_BEGIN, 1)
    _old, tail = rest.split(_END, 1)
    doc.write_text(f"{head}{_BEGIN}\n{text}{_END}{tail}", encoding="utf-8")
