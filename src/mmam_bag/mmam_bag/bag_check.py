"""``bag_check DIR [--repair] [--json]``: topics, counts, duration and problems of a bag.

Exit codes: 0 the bag is clean (or was repaired), 1 problems found (without ``--repair``),
2 bad arguments or nothing to check (no such directory, no storage file).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from mmam_bag.reader import BagContents, BagError, inspect_bag
from mmam_bag.repair import repair_bag
from mmam_common.cli import ArgumentParser as _Parser

__all__ = ["main", "report_dict", "format_report"]


def report_dict(contents: BagContents) -> dict:
    """The JSON-ready summary of an inspected bag."""
    times = [m.timestamp_ns for m in contents.messages]
    start = min(times) if times else None
    end = max(times) if times else None
    counts = contents.counts()
    return {
        "bag": str(contents.path),
        "storage": contents.storage,
        "files": [f.name for f in contents.files],
        "closed_cleanly": contents.closed_cleanly,
        "has_metadata": contents.has_metadata,
        "message_count": len(contents.messages),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if times else 0.0,
        "topics": {
            topic: {"type": msgtype, "count": counts.get(topic, 0)} for topic, msgtype in sorted(contents.topics.items())
        },
        "problems": list(contents.problems),
        "ok": not contents.problems,
    }


def format_report(report: dict) -> str:
    """Human-readable text of :func:`report_dict`."""
    lines = [
        f"bag:       {report['bag']} ({report['storage']}: {', '.join(report['files'])})",
        f"messages:  {report['message_count']} over {report['duration_s']:.3f} s",
        "topics:",
    ]
    width = max((len(t) for t in report["topics"]), default=0)
    for topic, entry in report["topics"].items():
        lines.append(f"  {topic:<{width}}  {entry['count']:>8}  {entry['type']}")
    if report["problems"]:
        lines.append("problems:")
        lines.extend(f"  - {p}" for p in report["problems"])
    else:
        lines.append("problems:  none")
    for action in report.get("repair_actions", []):
        lines.append(f"repaired:  {action}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (also raised as SystemExit by the console script)."""
    parser = _Parser(prog="bag_check", description="Check (and repair) a rosbag2 bag directory.")
    parser.add_argument("bag", help="bag directory (holding metadata.yaml and the .mcap/.db3 file)")
    parser.add_argument("--repair", action="store_true", help="write metadata.yaml / rewrite a crashed MCAP file")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    args = parser.parse_args(argv)
    try:
        repair_actions: list[str] = []
        if args.repair:
            result = repair_bag(args.bag)
            repair_actions = result.actions
        report = report_dict(inspect_bag(args.bag))
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {args.bag}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    if args.repair:
        report["repair_actions"] = repair_actions
    if args.json:
        print(json.dumps(report))
    else:
        print(format_report(report))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
