"""``paper_claims``: every quantitative claim of the paper, with this project's number (the
claims: :mod:`mmam_experiments.reports.claims`; this module is the command line).

::
    paper_claims [--fast] [--json] [--jobs J]

One row per claim: what the paper says, the project's figure, a status and why, and the
command that produced the figure (the statuses: :mod:`mmam_experiments.reports.claims`).

``--fast`` computes only the claims that take seconds (model, frequency responses, Kalman
figures; the test suite runs them); the others run the identification experiments, the base
PRBS study and two N = 50 ensembles (voltage and current amplifiers; several minutes, shared
with ``reproduce`` through :mod:`mmam_experiments.reports.shared_runs`). The markdown table is
docs/paper_claims.md (``scripts/reproduce.sh paper_claims`` regenerates it); ``--json``
prints a list of objects with the keys ``claim``, ``seed_line``, ``paper``, ``ours``,
``status``, ``why``, ``command``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence

from mmam_common.cli import ArgumentParser, add_standard_options, print_json, run_tool
from mmam_experiments.reports.claims import evaluate, markdown

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="paper_claims",
                            description="``paper_claims``: every quantitative claim of the paper, with this project's number.")
    parser.add_argument("--fast", action="store_true", help="only the claims that take seconds")
    add_standard_options(parser, "json", "jobs")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``paper_claims``."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        claims = evaluate(args.fast, args.jobs)
        if args.json:
            return print_json([dataclasses.asdict(c) for c in claims], "paper_claims")
        else:
            print(markdown(claims), end="")
        return 0
    return run_tool("paper_claims", work)


if __name__ == "__main__":
    raise SystemExit(main())
