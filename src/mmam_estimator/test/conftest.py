"""Fixtures of the mmam_estimator tests."""

import pytest

from mmam_common.graph_harness import GraphHarness


@pytest.fixture()
def graph():
    harness = GraphHarness()
    try:
        yield harness
    finally:
        harness.close()
