"""The harness of the small speed benchmarks (``scripts/bench_*.py``) that time variants of one
piece of work against each other: one command line (a count per pass, ``--repeats``, ``--json``)
and the best of interleaved passes. Pure (no rclpy).

The passes of the variants are interleaved, so that a change of machine load hits every variant
alike; the figure that matters is a ratio within one run, never an absolute time (the brief's
rule for speed on a shared machine)."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Mapping

from mmam_common.cli import ArgumentParser, add_standard_options, number_in

__all__ = ["bench_parser", "best_interleaved", "print_figures"]


def bench_parser(prog: str, description: str, count_flag: str, count_high: int, count_default: int,
                 count_help: str) -> argparse.ArgumentParser:
    """The command line of a benchmark: ``count_flag`` (an integer in ``[100, count_high]``, the work
    of one pass), ``--repeats`` (interleaved passes, ``[1, 100]``, default 5) and ``--json``."""
    parser = ArgumentParser(prog=prog, description=description)
    parser.add_argument(count_flag, type=number_in(100, count_high, integer=True), default=count_default,
                        help=count_help)
    parser.add_argument("--repeats", type=number_in(1, 100, integer=True), default=5, help="interleaved passes")
    add_standard_options(parser, "json")
    return parser


def best_interleaved(passes: Mapping[str, Callable[[int], float]], count: int, repeats: int) -> dict[str, float]:
    """The best of ``repeats`` interleaved passes of each variant.

    Parameters
    ----------
    passes : mapping of str to callable
        ``{name: timed}``; ``timed(count)`` does ``count`` items of the work and returns the
        seconds per item. Each round runs every variant once, in this order.
    count : int
        Items per pass.
    repeats : int
        Rounds.

    Returns
    -------
    dict of str to float
        ``{name: best}``, the least seconds per item over the rounds, in microseconds; in the
        order of ``passes``.
    """
    best = dict.fromkeys(passes, math.inf)
    for _ in range(repeats):
        for name, timed in passes.items():
            best[name] = min(best[name], 1e6 * timed(count))
    return best


def print_figures(figures: Mapping[str, float], as_json: bool, line: str) -> None:
    """Print a benchmark's result on stdout: ``figures`` as one JSON object (``--json``), else ``line``."""
    print(json.dumps(dict(figures)) if as_json else line)
