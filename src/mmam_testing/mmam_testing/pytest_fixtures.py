"""pytest fixtures shared by every package's tests (loaded by ``-p`` in pytest.ini).

``graph``: a fresh :class:`mmam_testing.graph_harness.GraphHarness` (isolated rclpy context on
an exclusively claimed ROS domain, one executor: mmam_common.ros.executors), closed after the test.

``usage_error``: ``usage_error(main, argv)`` runs a tool's ``main`` on a command line it must
refuse as every tool's parser does (:class:`mmam_common.cli.ArgumentParser`), and returns the
one error line.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import pytest

from mmam_common.cli import EXIT_CONFIG
from mmam_testing.graph_harness import GraphHarness


@pytest.fixture()
def graph() -> Iterator[GraphHarness]:
    """An isolated rclpy graph for one test."""
    harness = GraphHarness()
    try:
        yield harness
    finally:
        harness.close()


UsageError = Callable[[Callable[[Any], Any], Sequence[str]], str]


@pytest.fixture()
def usage_error(capsys: pytest.CaptureFixture[str]) -> UsageError:
    """``usage_error(main, argv)``: ``main(argv)`` exits 2 (SystemExit) with nothing on stdout and
    one ``error: ...`` line on stderr; that line (with its newline)."""

    def run(main: Callable[[Any], Any], argv: Sequence[str]) -> str:
        capsys.readouterr()  # what the test printed before: not this call's
        with pytest.raises(SystemExit) as exit_info:
            main(list(argv))
        assert exit_info.value.code == EXIT_CONFIG
        out, err = capsys.readouterr()
        assert out == "" and err.startswith("error: ") and err.count("\n") == 1, (out, err)
        return err

    return run
