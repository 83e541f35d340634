"""Fixtures of the fault suite (test/faults): ``faults``, the whole graph with an injector."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from mmam_experiments.runners.fault_graph import FaultGraph


@pytest.fixture()
def faults() -> Iterator[FaultGraph]:
    """The lockstep graph of :class:`~mmam_experiments.runners.fault_graph.FaultGraph`, stopping at 0.3 s
    of simulated time, on its own claimed ROS domain; closed after the test."""
    graph = FaultGraph(duration_s=0.3)
    try:
        yield graph
    finally:
        graph.close()
