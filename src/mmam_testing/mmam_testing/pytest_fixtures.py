"""pytest fixtures shared by every package's tests (loaded by ``-p`` in pytest.ini).

``graph``: a fresh :class:`mmam_testing.graph_harness.GraphHarness` (isolated rclpy context on
an exclusively claimed ROS domain, one executor: mmam_common.ros.executors), closed after the test.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from mmam_testing.graph_harness import GraphHarness


@pytest.fixture()
def graph() -> Iterator[GraphHarness]:
    """An isolated rclpy graph for one test."""
    harness = GraphHarness()
    try:
        yield harness
    finally:
        harness.close()
