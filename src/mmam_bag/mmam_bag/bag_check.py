"""``bag_check DIR [--repair] [--json] [--period S] [--lockstep | --no-completeness]``.

Prints a bag's topics, counts, duration and problems: corruption (from the reader) and, for a
lockstep bag of the simulated graph, completeness (:mod:`mmam_bag.completeness`: every
per-step topic has one message per step between the run's first and last step, stamps on
the step grid, no conflicting re-sends, every command answers a recorded plant state).

Exit codes: 0 the bag is clean (or was repaired), 1 problems found (without ``--repair``;
completeness problems count even after a repair), 2 bad arguments or nothing to check (no
such directory, no storage file).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, cast

from mmam_bag.completeness import (
    CompletenessError,
    CompletenessReport,
    check_bag_completeness,
    period_ns_from_seconds,
)
from mmam_bag.reader import BagContents, BagError, inspect_bag
from mmam_bag.repair import repair_bag
from mmam_common.cli import ArgumentParser, add_standard_options, fail, number_in, print_json

__all__ = ["main", "report_dict", "format_report"]


def report_dict(contents: BagContents, completeness: CompletenessReport | None = None) -> dict[str, Any]:
    """The JSON-ready summary of an inspected bag.

    Parameters
    ----------
    contents : BagContents
        The bag as read by :func:`mmam_bag.reader.inspect_bag`.
    completeness : CompletenessReport, optional
        Its completeness check; its problems join ``problems`` and its summary is the
        ``completeness`` entry. None: no ``completeness`` entry.
    """
    times = [m.timestamp_ns for m in contents.messages]
    start = min(times) if times else None
    end = max(times) if times else None
    counts = contents.counts()
    problems = list(contents.problems) + (list(completeness.problems) if completeness is not None else [])
    report: dict[str, Any] = {
        "bag": str(contents.path),
        "storage": contents.storage,
        "files": [f.name for f in contents.files],
        "closed_cleanly": contents.closed_cleanly,
        "has_metadata": contents.has_metadata,
        "message_count": len(contents.messages),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (cast(int, end) - cast(int, start)) / 1e9 if times else 0.0,  # both set when times
        "topics": {
            topic: {"type": msgtype, "count": counts.get(topic, 0)} for topic, msgtype in sorted(contents.topics.items())
        },
        "problems": problems,
        "ok": not problems,
    }
    if completeness is not None:
        report["completeness"] = completeness.to_dict()
    return report


def _format_completeness(entry: dict[str, Any]) -> list[str]:
    """Text lines of the ``completeness`` entry of :func:`report_dict`."""
    if not entry["lockstep"]:
        return [f"completeness: not checked ({entry['reason']})"]
    lines = [
        f"completeness: {entry['steps']} step{'' if entry['steps'] == 1 else 's'} of {entry['period_s']:g} s in "
        f"[{entry['first_stamp_s']:.3f}, {entry['last_stamp_s']:.3f}] s (lockstep: {entry['reason']})"
    ]
    resent = {topic: n for topic, n in entry["duplicates"].items() if n}
    if resent:
        lines.append(
            "  identical re-sends (not problems): " + ", ".join(f"{topic} {n}" for topic, n in resent.items())
        )
    lines.extend(f"  note: {note}" for note in entry["notes"])
    return lines


def format_report(report: dict[str, Any]) -> str:
    """Human-readable text of :func:`report_dict`."""
    lines = [
        f"bag:       {report['bag']} ({report['storage']}: {', '.join(report['files'])})",
        f"messages:  {report['message_count']} over {report['duration_s']:.3f} s",
        "topics:",
    ]
    width = max((len(t) for t in report["topics"]), default=0)
    for topic, entry in report["topics"].items():
        lines.append(f"  {topic:<{width}}  {entry['count']:>8}  {entry['type']}")
    if "completeness" in report:
        lines.extend(_format_completeness(report["completeness"]))
    if report["problems"]:
        lines.append("problems:")
        lines.extend(f"  - {p}" for p in report["problems"])
    else:
        lines.append("problems:  none")
    for action in report.get("repair_actions", []):
        lines.append(f"repaired:  {action}")
    return "\n".join(lines)


MAX_PERIOD_S = 1.0
"""Longest ``--period`` [s]: ten times the longest control period the controller takes (0.1 s)."""


def _period_ns(text: str) -> int:
    """``--period`` value [s] as whole nanoseconds (argparse type)."""
    seconds = number_in(0.0, MAX_PERIOD_S, "s", low_open=True)(text)
    try:
        return period_ns_from_seconds(seconds)
    except CompletenessError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (also raised as SystemExit by the console script)."""
    parser = ArgumentParser(prog="bag_check", description="Check (and repair) a rosbag2 bag directory.")
    parser.add_argument("bag", help="bag directory (holding metadata.yaml and the .mcap/.db3 file)")
    parser.add_argument("--repair", action="store_true", help="write metadata.yaml / rewrite a crashed MCAP file")
    add_standard_options(parser, "json")
    parser.add_argument(
        "--period", type=_period_ns, metavar="S", default=None,
        help=f"step period of the lockstep grid; (0, {MAX_PERIOD_S:g}] s, a whole number of ns "
        "(default: the median step of the /mmam/truth stamps)",
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--lockstep", dest="lockstep", action="store_const", const=True, default=None,
        help="check completeness even if the data do not look like a lockstep bag",
    )
    which.add_argument(
        "--no-completeness", dest="lockstep", action="store_const", const=False,
        help="skip the completeness check of lockstep bags",
    )
    args = parser.parse_args(argv)
    try:
        repair_actions: list[str] = []
        if args.repair:
            result = repair_bag(args.bag)
            repair_actions = result.actions
        contents = inspect_bag(args.bag)
        completeness = check_bag_completeness(contents, period_ns=args.period, lockstep=args.lockstep)
        report = report_dict(contents, completeness)
    except CompletenessError as exc:  # (a BagError that does not name the bag itself)
        return fail(f"{args.bag}: {exc}")
    except BagError as exc:
        return fail(str(exc))
    except OSError as exc:
        return fail(f"{args.bag}: {exc.strerror or exc}")
    if args.repair:
        report["repair_actions"] = repair_actions
    if args.json:
        if print_json(report, "bag_check"):
            return 2
    else:
        print(format_report(report))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
