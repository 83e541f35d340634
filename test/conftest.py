"""Graph-level test fixtures: an isolated ROS context and domain per test."""

from pathlib import Path

import pytest

from mmam_common.graph_harness import GraphHarness

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def graph():
    harness = GraphHarness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture()
def repo_root() -> Path:
    return REPO_ROOT
