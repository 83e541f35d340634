"""``run_graph``: the whole MMAM graph as separate processes, recorded, then stopped.

::
    run_graph --mode base|base_integral|mmam|stroke_aware|lqr_pareto --out DIR [--duration S] [--impulse NS]
              [--strike-time S] [--domain ID] [--timeout S] [--rig-file F]
              [--seeds LVDT,ACCEL,VISION] [--compose A,B,...] [--wall-clock] [--record-beam]
              [-- CONTROLLER_ROS_ARGS...]

Starts recorder, estimator, controller, accelerometer, vision and beam_view, then the plant, which owns
``/clock``, waits for the start-up handshake (every endpoint matched), steps in lockstep,
strikes the tip at ``--strike-time`` and exits at ``--duration``. Then the others are stopped
with SIGINT; each must exit cleanly within 2 s. The bag is ``DIR/bag``, the logs
``DIR/logs/``, the parameters every node ran with ``DIR/params.yaml``. The controller runs the
paper's weights for the mode; anything after ``--`` is appended to its ``--ros-args`` (e.g.
``-- -p q1:=2.0 -p r1:=10.0``). ``scripts/run_graph.sh`` is this tool. For ``stroke_aware`` it
also prints a ``controller:`` line from the recorded controller status: the last solve-time
line (per step and per QP solve, p50/p99/max, every 500 steps) and the steps that fell back to
the LQR (:func:`controller_report`).

``--compose estimator,controller`` runs those nodes in one process (``logs/loop.log``,
:mod:`mmam_experiments.runners.compose`): the same nodes, topics and parameters, fewer process hops.

``--record-beam`` also records ``mmam/beam`` (the ``beam_view`` node's markers, ~30 Hz; the
demo's bags have it: docs/bags.md "Viewing").

``--wall-clock`` runs the same seven processes as against a rig: ``use_sim_time`` false, the
plant in ``wall_clock`` mode (a 2 ms steady timer; it steps whether or not a command came),
the controller answering each stamped step as it arrives. It then prints one JSON object
with the impulse metrics (from the bag), the loop timing (:class:`mmam_plant_sim.timing.CommandTiming`:
sample-to-command latency, periods without their command, step period), each process's CPU
share, and the recorder's drops (steps published by the plant and not in the bag).

Exit code 0 when every node ended cleanly, 1 when a node failed, hung or the graph stalled
(each said on one ``run_graph: ERROR:`` line), 2 for bad arguments, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mmam_bag.reader import read_bag, read_messages
from mmam_common.cli import (
    EXIT_FAILED,
    EXIT_OK,
    ArgumentParser,
    add_standard_options,
    name_list,
    number_in,
    print_json,
    run_tool,
    split_passthrough,
)
from mmam_common.rig.validation import ParameterError
from mmam_common.ros import shutdown, topics
from mmam_common.ros.domains import MAX_DOMAIN_ID
from mmam_common.ros.node_main import parse_cpu_report
from mmam_controller.designs import DESIGN_NAMES
from mmam_experiments.analysis import analyze_bag
from mmam_experiments.case import GRAPH_NODES, ImpulseCase, add_case_arguments, node_parameters, paper_case
from mmam_experiments.runners.impulse_experiment import controller_notes
from mmam_experiments.runners.processes import (
    COMPOSED_PROCESS,
    EXECUTABLES,
    STOP_BOUND_S,
    NodeExit,
    ProcessGraph,
    composed_processes,
)

__all__ = ["COMPOSED_PROCESS", "GraphRunResult", "graph_processes", "run_graph_case", "main"]

_TAG = "run_graph"


class GraphRunResult:
    """What a multi-process run did.

    Attributes
    ----------
    ok : bool
        Every node ended cleanly and the plant finished the run.
    errors : list of str
        One line per failure.
    exits : dict of str to NodeExit
    bag : Path
    wall_s : float
        Wall time of the run [s].
    """

    def __init__(self, bag: Path, exits: dict[str, NodeExit], errors: list[str], wall_s: float,
                 logs: Path | None = None) -> None:
        self.bag = bag
        self.exits = exits
        self.errors = errors
        self.wall_s = wall_s
        self.logs = logs

    @property
    def ok(self) -> bool:
        return not self.errors


def graph_processes(compose: Sequence[str] = ()) -> tuple[list[str], dict[str, tuple[str, ...]]]:
    """The processes of the graph in start order, and their executables: :data:`GRAPH_NODES`
    with ``compose`` in one process (:func:`~mmam_experiments.runners.processes.composed_processes`).

    Raises
    ------
    ParameterError
        A name that is not a graph node, or one given twice.
    """
    return composed_processes(GRAPH_NODES, compose, EXECUTABLES)


def run_graph_case(case: ImpulseCase, out: str | Path, *, domain_id: int | None = None, timeout_s: float = 600.0,
             controller_args: Sequence[str] = (), log: Callable[[str], object] = print,
             wall_clock: bool = False, compose: Sequence[str] = (), record_beam: bool = False) -> GraphRunResult:
    """Run ``case`` through the seven-process graph into ``out`` (see the module docstring).

    ``compose``: nodes run in one process (:func:`graph_processes`); the exits and errors are
    then those of the processes.

    Raises
    ------
    ParameterError
        If ``out/bag`` exists already, or ``compose`` names a node badly.
    """
    out = Path(out)
    bag = out / "bag"
    if bag.exists():
        raise ParameterError(f"--out: {bag} exists; choose another --out")
    processes, executables = graph_processes(compose)
    if "controller" in compose and controller_args:
        raise ParameterError("controller arguments after '--' apply to the controller's own process; "
                             "not with the controller composed (use a parameter file)")
    plant = COMPOSED_PROCESS if "plant" in compose else "plant"
    started = time.monotonic()
    errors: list[str] = []
    graph = ProcessGraph(out, node_parameters(case, separate_processes=True, bag_dir=str(bag), wall_clock=wall_clock,
                                              record_beam=record_beam),
                         domain_id=domain_id, extra_args={"controller": list(controller_args)},
                         executables=executables)
    exits: dict[str, NodeExit] = {}
    try:
        log(f"{_TAG}: mode {case.mode}, {case.duration_s} s, impulse {case.impulse_Ns} N s at "
            f"{case.strike_time_s} s, ROS_DOMAIN_ID {graph.domain_id}, logs in {graph.logs}"
            + (f", {', '.join(compose)} in one process" if compose else ""))
        graph.start_all(processes)
        plant_rc = graph.wait_exit(plant, timeout_s)
        if plant_rc is None:
            errors.append(f"the graph did not finish {case.duration_s} s of sim time within {timeout_s:g} s of "
                          f"wall time; stopped (see {graph.logs})")
        others = [name for name in processes if name != plant]
        exits = graph.stop(others + ([plant] if plant_rc is None else []))
        if plant_rc is not None:
            exits[plant] = NodeExit(plant, plant_rc, 0.0, False, False)
            if plant_rc != 0:
                errors.append(f"{plant} exited with {plant_rc} (see {graph.logs / (plant + '.log')})")
        for name in others:
            errors += _exit_errors(exits[name], graph)
    except KeyboardInterrupt:
        exits = graph.stop()
        raise
    finally:
        graph.close()
    return GraphRunResult(bag, exits, errors, time.monotonic() - started, graph.logs)


def wall_clock_report(result: GraphRunResult, strike_time_s: float) -> dict[str, Any]:
    """The ``--wall-clock`` report of a finished run (module docstring)."""
    assert result.logs is not None
    timing: dict[str, Any] | None = None
    cpu: dict[str, dict[str, float]] = {}
    for name in sorted(result.exits):
        text = (result.logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")
        for line in text.splitlines():
            if "plant: timing " in line:
                timing = json.loads(line.split("plant: timing ", 1)[1])
            report = parse_cpu_report(line)
            if report is not None:
                cpu[name] = report
    if timing is None:
        raise ParameterError(f"the plant's log has no timing line (see {result.logs / 'plant.log'})")
    counts = read_bag(result.bag).counts()
    published = timing["periods"] + timing["startup_steps"] + 1
    truth = "/" + topics.TRUTH.lstrip("/")
    recorded = counts.get(truth, counts.get(topics.TRUTH, 0))
    metrics = analyze_bag(result.bag, strike_time_s=None)
    return {"metrics": metrics, "timing": timing, "cpu": cpu, "controller": controller_report(result.bag),
            "recorder": {"truth_published": published, "truth_recorded": recorded,
                         "dropped": max(0, published - recorded)}}


def controller_report(bag: str | Path) -> dict[str, Any]:
    """What the controller's recorded status said beyond its state (``stroke_aware``: the last
    solve-time line, the steps that fell back to the LQR; :func:`impulse_experiment.controller_notes`);
    ``{}`` for the other modes."""

    return controller_notes([m.message for m in read_messages(bag, [topics.CONTROLLER_STATUS])])


def _exit_errors(node_exit: NodeExit, graph: ProcessGraph) -> list[str]:
    log_file = graph.logs / f"{node_exit.name}.log"
    if node_exit.killed:
        return [f"{node_exit.name} did not stop on SIGINT within {STOP_BOUND_S + 1:g} s; killed (see {log_file})"]
    if node_exit.forced:
        return [f"{node_exit.name} hit its shutdown deadline (forced exit) (see {log_file})"]
    if node_exit.returncode != 0:
        return [f"{node_exit.name} exited with {node_exit.returncode} (see {log_file})"]
    if node_exit.seconds > STOP_BOUND_S:
        return [f"{node_exit.name} took {node_exit.seconds:.2f} s to stop (bound {STOP_BOUND_S:g} s)"]
    return []


def parse_seeds(text: str) -> tuple[int, int, int]:
    """``"LVDT,ACCEL,VISION"`` -> three seeds (each an integer >= 0)."""
    parts = text.split(",")
    if len(parts) != 3 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"expected three integers >= 0 as LVDT,ACCEL,VISION, got {text!r}")
    lvdt, accel, vision = (int(p) for p in parts)
    return lvdt, accel, vision


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="run_graph", description="The MMAM graph as separate processes, recorded.")
    parser.add_argument("--mode", required=True, choices=DESIGN_NAMES, help="control mode")
    add_standard_options(parser, "out", out_required=True, out_holds="bag (must not exist), logs/, params.yaml")
    add_case_arguments(parser)  # --impulse, --strike-time, --duration with their ranges
    parser.add_argument("--domain", type=number_in(0, MAX_DOMAIN_ID, integer=True), metavar="ID",
                        help=f"ROS domain; [0, {MAX_DOMAIN_ID}] (default: a free one of 215-232)")
    parser.add_argument("--timeout", type=number_in(0.0, 86400.0, "s", low_open=True), default=600.0, metavar="S",
                        help="wall-time limit for the plant to finish; (0, 86400] s (600)")
    parser.add_argument("--rig-file", default="", metavar="F", help="the plant's rig YAML (default config/rig.yaml)")
    parser.add_argument("--seeds", type=parse_seeds, default=(1, 2, 3), metavar="L,A,V",
                        help="LVDT, accelerometer and vision noise seeds (1,2,3)")
    parser.add_argument("--compose", type=name_list(GRAPH_NODES), default=(), metavar="A,B,...",
                        help=f"run these nodes in one process ({COMPOSED_PROCESS}.log), e.g. estimator,controller; "
                             f"of {','.join(GRAPH_NODES)} (default: one process each)")
    parser.add_argument("--wall-clock", action="store_true",
                        help="run on the wall clock as against a rig (2 ms plant timer), print the timing report")
    parser.add_argument("--record-beam", action="store_true",
                        help="also record mmam/beam (the beam_view node's markers, ~30 Hz)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``run_graph``."""
    argv, controller_args = split_passthrough(argv)
    args = build_parser().parse_args(argv)
    request = shutdown.install(raise_interrupt=True, deadline_s=STOP_BOUND_S + 3.0)
    return run_tool(_TAG, lambda: _run(args, controller_args), config_errors=(RuntimeError,),
                    interrupted=lambda: f"interrupted ({'signal' if request.requested else 'Ctrl-C'}); nodes stopped")


def _run(args: argparse.Namespace, controller_args: list[str]) -> int:
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ParameterError(f"--timeout: must be a positive number of seconds, got {args.timeout!r}")
    lvdt, accel, vision = args.seeds
    case = paper_case(args.mode, impulse_Ns=args.impulse, strike_time_s=args.strike_time,
                      duration_s=args.duration, rig_file=args.rig_file,
                      lvdt_seed=lvdt, accel_seed=accel, vision_seed=vision)
    result = run_graph_case(case, args.out, domain_id=args.domain, timeout_s=args.timeout,
                      controller_args=controller_args, wall_clock=args.wall_clock, compose=args.compose,
                      record_beam=args.record_beam)
    for line in result.errors:
        print(f"{_TAG}: ERROR: {line}", file=sys.stderr)
    if not result.ok:
        print(f"{_TAG}: FAILED (mode {args.mode}): see the errors above and {Path(args.out) / 'logs'}", file=sys.stderr)
        return EXIT_FAILED
    if args.wall_clock:
        try:
            report = wall_clock_report(result, args.strike_time)
        except (ParameterError, OSError, ValueError) as exc:  # the run itself succeeded: its report failed
            print(f"error: {_TAG}: wall-clock report: {exc}", file=sys.stderr)
            return EXIT_FAILED
        if print_json(report, _TAG):
            return EXIT_FAILED
    else:
        try:
            notes = controller_report(result.bag)
        except (OSError, ValueError) as exc:  # BagError is a ValueError; the run itself succeeded
            notes = {"solve_timing": f"status unreadable from the bag ({exc})"}
        if notes:
            print(f"{_TAG}: controller: {notes.get('solve_timing', 'no solve-time line')}; "
                  f"{notes.get('fallback_steps', 0)} steps fell back to the LQR"
                  + (f" (first: {notes['first_fallback']})" if notes.get("first_fallback") else ""))
    slowest = max((e.seconds for e in result.exits.values()), default=0.0)
    print(f"{_TAG}: all nodes stopped (slowest {slowest:.2f} s after SIGINT); bag in {result.bag}; "
          f"{result.wall_s:.1f} s wall")
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
