"""Command-line plumbing shared by every mmam tool: usage errors as one line, exit code 2."""

from __future__ import annotations

import argparse
import sys


class ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one ``error: ...`` line and exits 2."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse hook
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def fail(message: str) -> int:
    """Print ``error: message`` on stderr; return the exit code 2."""
    sys.stderr.write(f"error: {message}\n")
    return 2
