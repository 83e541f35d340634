"""Fixtures of the mmam_plant_sim tests."""

from __future__ import annotations

import contextlib
import itertools
import os

import pytest

from mmam_testing.graph_harness import GraphHarness, claim_domain_id


@contextlib.contextmanager
def claimed_domain():
    """A ROS domain id claimed exclusively for the ``with`` block (graph_harness's flock)."""
    domain, lock = claim_domain_id()
    try:
        yield domain
    finally:
        if lock is not None:
            lock.close()


_harness_count = itertools.count()


class NamespacedHarness(GraphHarness):
    """A GraphHarness whose nodes also get a namespace unique to it.

    Topic names are relative, so even a process that lands on the same ROS domain (other
    test runs on the machine) cannot mix its traffic into this graph's data topics.
    """

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id=domain_id)
        self.namespace = f"/test_{os.getpid()}_{domain_id}_{next(_harness_count)}"

    @property
    def node_kwargs(self) -> dict:
        return {"context": self.context, "namespace": self.namespace}


@pytest.fixture
def graph():
    """A fresh GraphHarness (isolated context and ROS domain), closed after the test."""
    with claimed_domain() as domain:
        harness = NamespacedHarness(domain)
        try:
            yield harness
        finally:
            harness.close()


@pytest.fixture
def new_graph():
    """Factory of further harnesses (each on its own claimed domain), all closed at the end."""
    with contextlib.ExitStack() as stack:

        def make() -> GraphHarness:
            harness = NamespacedHarness(stack.enter_context(claimed_domain()))
            stack.callback(harness.close)
            return harness

        yield make


@pytest.fixture
def domain_env():
    """Environment for a child process on a claimed ROS domain."""
    with claimed_domain() as domain:
        yield dict(os.environ, ROS_DOMAIN_ID=str(domain))
