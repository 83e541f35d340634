"""``stress_shutdown``: start and stop the seven-process graph (``case.GRAPH_NODES``) many times;
every node must exit within 2 s of SIGINT or SIGTERM, whatever it was doing.

::

    stress_shutdown [--cycles 30] [--out DIR] [--seed 0] [--json]

Cycle ``i`` stops the graph in one of three states, in turn, with SIGINT and SIGTERM in turn:

``startup``
    0.3-2.5 s after launch: nodes still importing, building, or waiting in the start-up
    handshake (the plant has not stepped).
``stepping``
    0-1 s after the plant's step 0: every node busy in the lockstep loop (signals land inside
    callbacks and inside ``rcl_wait``).
``after_plant``
    after the plant ended its run (``exit_on_stop``): the others idle in ``rcl_wait``, which is
    where nodes were once found hung.

A node passes a cycle when it exits by itself within 2 s with code 0 (``spin_node``'s clean
end), without the shutdown deadline guard. A signal that arrives before the Python
interpreter has run the node's ``main`` (only in ``startup``) ends it the way Python ends any
program then (SIGTERM: killed by the signal; SIGINT: ``KeyboardInterrupt``); that is counted
as ``before_main``, and it too must take less than 2 s. A signal can be lost in a node's imports
(``processes.RESEND_S``): the launcher sends it again every 0.8 s, as a user presses Ctrl-C
again; the nodes that needed it are listed (``signal sent again``) and must still exit within
2 s of the first; in the other two states a node that needed it fails. Exit code 0 when every
node passed every cycle, 1 otherwise (each failure on one line).
"""

from __future__ import annotations

import argparse
import dataclasses
import random
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mmam_common.cli import ArgumentParser, add_standard_options, number_in, print_json, run_tool
from mmam_common.ros import shutdown
from mmam_experiments.case import GRAPH_NODES, node_parameters, paper_case
from mmam_experiments.runners.processes import STOP_BOUND_S, NodeExit, ProcessGraph, repo_root

__all__ = ["STATES", "CycleResult", "run_cycle", "main"]

STATES = ("startup", "stepping", "after_plant")
"""Where a cycle stops the graph (module docstring)."""



@dataclasses.dataclass(frozen=True)
class CycleResult:
    """One start/stop cycle.

    Attributes
    ----------
    index : int
    state : str
        One of :data:`STATES`.
    signal_name : str
    domain_id : int
    exits : dict of str to NodeExit
    failures : list of str
    before_main : list of str
        Nodes the signal reached before their ``main`` ran (startup only).
    resent : list of str
        Nodes that exited only after the signal was sent again (it was lost in their imports:
        ``processes.RESEND_S``).
    """

    index: int
    state: str
    signal_name: str
    domain_id: int
    exits: dict[str, NodeExit]
    failures: list[str]
    before_main: list[str]
    resent: list[str] = dataclasses.field(default_factory=list)

    @property
    def slowest_s(self) -> float:
        return max((e.seconds for e in self.exits.values()), default=0.0)


def _classify(node_exit: NodeExit, log: str, state: str) -> tuple[str | None, bool]:
    """(failure line or None, signal came before main)."""
    if node_exit.killed:
        return f"{node_exit.name}: still running {STOP_BOUND_S + 1:g} s after the signal (killed)", False
    if node_exit.forced:
        return f"{node_exit.name}: the shutdown deadline guard had to force the exit", False
    if node_exit.seconds > STOP_BOUND_S:
        return f"{node_exit.name}: took {node_exit.seconds:.2f} s (bound {STOP_BOUND_S:g} s)", False
    if node_exit.resent and state != "startup":
        # Only a process still in its imports can lose a signal (processes.RESEND_S); once its
        # handlers are in, the first signal must do.
        return f"{node_exit.name}: exited only after the signal was sent again ({node_exit.resent}x)", False
    if node_exit.returncode == 0:
        return None, False
    # Before main: no traceback frame inside spin_node (its name alone is in an import line of a
    # traceback through the imports; a KeyboardInterrupt inside a C extension's initialisation
    # reaches the program as "ImportError: initialization failed", caused by it).
    early = state == "startup" and (node_exit.returncode in (-signal.SIGINT, -signal.SIGTERM)
                                    or ("KeyboardInterrupt" in log and ", in spin_node" not in log))
    if early:
        return None, True
    return f"{node_exit.name}: exit code {node_exit.returncode}", False


def run_cycle(index: int, state: str, signum: int, out: Path, rng: random.Random) -> CycleResult:
    """Start the graph, bring it to ``state``, send ``signum`` to every node still running."""
    if state == "after_plant":
        case = paper_case("mmam", duration_s=0.3, strike_time_s=0.1)
    else:
        case = paper_case("mmam", duration_s=60.0)
    run_dir = out / f"cycle_{index:03d}_{state}_{signal.Signals(signum).name}"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    graph = ProcessGraph(run_dir, node_parameters(case, separate_processes=True, bag_dir=str(run_dir / "bag")))
    failures: list[str] = []
    try:
        graph.start_all(GRAPH_NODES)
        if state == "startup":
            time.sleep(rng.uniform(0.3, 2.5))
        elif state == "stepping":
            if not graph.wait_for_log("plant", "step 0 published", 90.0):
                failures.append("plant: never published step 0 within 90 s")
            time.sleep(rng.uniform(0.0, 1.0))
        else:
            if graph.wait_exit("plant", 90.0) is None:
                failures.append("plant: did not finish its 0.3 s run within 90 s")
            time.sleep(rng.uniform(0.0, 0.5))
        exits = graph.stop(signum=signum)
    finally:
        graph.close()
    before_main = []
    for name, node_exit in exits.items():
        if state == "after_plant" and name == "plant" and node_exit.seconds == 0.0:
            if node_exit.returncode != 0:
                failures.append(f"plant: exit code {node_exit.returncode} at the end of its run")
            continue
        failure, early = _classify(node_exit, graph.log_text(name), state)
        if failure:
            failures.append(failure)
        if early:
            before_main.append(name)
    # A node that died of the first signal in its imports may be signalled again while it ends.
    resent = [name for name, node_exit in exits.items() if node_exit.resent and name not in before_main]
    return CycleResult(index, state, signal.Signals(signum).name, graph.domain_id, exits, failures, before_main,
                       resent)

MAX_CYCLES = 10_000
"""Most start/stop cycles (each starts seven processes; the CI runs 30)."""


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="stress_shutdown", description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=number_in(1, MAX_CYCLES, integer=True), default=30,
                        help=f"start/stop cycles; [1, {MAX_CYCLES}] (30)")
    add_standard_options(parser, "out", "seed", "json", out_holds="the logs of each cycle (default output/stress)")
    parser.add_argument("--states", default=",".join(STATES),
                        help=f"comma-separated states to cycle through (default {','.join(STATES)})")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``stress_shutdown``."""
    args = build_parser().parse_args(argv)
    states = tuple(s.strip() for s in args.states.split(",") if s.strip())
    unknown = [s for s in states if s not in STATES]
    if not states or unknown:
        print(f"error: --states: expected some of {', '.join(STATES)}, got {args.states!r}", file=sys.stderr)
        return 2
    shutdown.install(raise_interrupt=True, deadline_s=STOP_BOUND_S + 3.0)
    out = Path(args.out) if args.out else repo_root() / "output" / "stress"
    out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    results: list[CycleResult] = []
    started = time.monotonic()

    def work() -> int:
        for index in range(args.cycles):
            state = states[index % len(states)]
            signum = (signal.SIGINT, signal.SIGTERM)[(index // len(states)) % 2]
            result = run_cycle(index, state, signum, out, rng)
            results.append(result)
            verdict = "ok" if not result.failures else "FAILED: " + "; ".join(result.failures)
            print(f"stress_shutdown: cycle {index + 1}/{args.cycles} {state:11s} {result.signal_name:7s} "
                  f"domain {result.domain_id} slowest exit {result.slowest_s:.2f} s"
                  + (f", before main: {', '.join(result.before_main)}" if result.before_main else "")
                  + (f", signal sent again: {', '.join(result.resent)}" if result.resent else "")
                  + f": {verdict}", file=sys.stderr, flush=True)
        failed = [r for r in results if r.failures]
        exit_times = [e.seconds for r in results for e in r.exits.values() if e.seconds > 0]
        summary: dict[str, Any] = {
            "cycles": len(results),
            "failed_cycles": len(failed),
            "failures": [f"cycle {r.index + 1} ({r.state}, {r.signal_name}): {f}" for r in failed for f in r.failures],
            "node_stops": len(exit_times),
            "max_exit_s": max(exit_times, default=0.0),
            "median_exit_s": sorted(exit_times)[len(exit_times) // 2] if exit_times else 0.0,
            "before_main": sum(len(r.before_main) for r in results),
            "signal_resent": sum(len(r.resent) for r in results),
            "wall_s": time.monotonic() - started,
            "out": str(out),
        }
        if args.json:
            return print_json(summary, "stress_shutdown") or (1 if failed else 0)
        else:
            print(f"stress_shutdown: {summary['cycles']} cycles, {summary['failed_cycles']} failed; "
                  f"{summary['node_stops']} node stops, median {summary['median_exit_s']:.2f} s, "
                  f"max {summary['max_exit_s']:.2f} s; signal sent again to {summary['signal_resent']}; "
                  f"{summary['wall_s']:.0f} s wall")
            for line in summary["failures"]:
                print(f"stress_shutdown: ERROR: {line}", file=sys.stderr)
        return 0 if not failed else 1
    return run_tool("stress_shutdown", work)


if __name__ == "__main__":
    raise SystemExit(main())
