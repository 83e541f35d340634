"""``bench``: the graph's speed, each figure against the limit measured in the same run (the
measurements: :mod:`mmam_experiments.checks.graph_speed`; this module is the command line).

::
    bench [--quick] [--json] [--write-docs] [--load N]

Measures (docs/benchmarks.md, section "The graph"):

1. lockstep, one process: the experiment graph (``impulse_experiment``'s, recorder included)
   in simulated seconds per wall second from step 0 to the stop, and the limit: the bare graph
   (:mod:`mmam_experiments.runners.bare_graph`: same messages, no work) on the same executor;
2. lockstep, separate processes, recorder on (``run_graph``), from the plant's log (step 0 to
   the stop), and the bare graph as processes with the real recorder;
3. wall clock, 2 ms, separate processes, recorder on (``run_graph --wall-clock``): the
   sample-to-command latency, the periods without their command, each process's CPU share,
   the recorder's drops; with ``--load N`` also under N busy-looping processes; and whether
   SCHED_FIFO is permitted here;
4. the choices: single-threaded vs events executor (one process, both graphs), Fast DDS
   shared memory vs UDP loopback (bare processes), three sensor messages vs one bundled;
5. the plant step (linear and non-linear path) against a bare numpy ZOH update.

``--quick`` (under 3 minutes) runs shorter and skips the load and transport rows;
``--sched-fifo`` adds the loaded wall-clock row with every node under SCHED_FIFO.
``--json`` prints one object (keys include ``lockstep_one_process_rtf``,
``lockstep_one_process_limit_rtf``, ``lockstep_processes_rtf``, ``wall_clock_latency_p99_ms``,
``wall_clock_missed_fraction``, ``plant_step_nonlinear_us``); ``--write-docs`` writes the
markdown into docs/benchmarks.md between its ``bench`` markers. Timings are of this machine
at this hour: nothing here is a test.
"""

from __future__ import annotations

import argparse
import subprocess
from collections.abc import Sequence

from mmam_common.cli import MAX_JOBS, ArgumentParser, add_standard_options, int_in_range, print_json, run_tool
from mmam_experiments.checks.graph_speed import markdown, run_bench, write_docs
from mmam_experiments.runners.processes import repo_root

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="bench", description="the graph's speed, each figure against the limit measured in the same run")
    parser.add_argument("--quick", action="store_true", help="shorter runs, no load or transport rows (< 3 min)")
    add_standard_options(parser, "json")
    parser.add_argument("--write-docs", action="store_true", help="write the tables into docs/benchmarks.md")
    parser.add_argument("--load", type=int_in_range(0, MAX_JOBS), default=2,
                        help=f"busy processes for the loaded row; [0, {MAX_JOBS}] (2)")
    parser.add_argument("--sched-fifo", action="store_true",
                        help="also the loaded wall-clock row with every node under SCHED_FIFO (opt-in: see "
                             "docs/benchmarks.md, it starved this machine once)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``bench``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        result = run_bench(args.quick, args.load, sched_fifo=args.sched_fifo)
        if args.write_docs:
            write_docs(markdown(result), repo_root() / "docs" / "benchmarks.md")
        if args.json:
            return print_json(result, "bench")
        print(markdown(result), end="")
        return 0
    return run_tool("bench", work, failures=(RuntimeError, subprocess.SubprocessError, OSError))


if __name__ == "__main__":
    raise SystemExit(main())
