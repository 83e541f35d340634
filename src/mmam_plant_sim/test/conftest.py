"""Fixtures of the mmam_plant_sim tests."""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from pathlib import Path

import pytest

from mmam_common.graph_harness import GraphHarness, next_domain_id

_LOCK_DIR = Path(tempfile.gettempdir()) / "mmam_test_domains"


@contextlib.contextmanager
def claimed_domain():
    """A ROS domain id no other process using this helper holds (flock on a lock file).

    ``next_domain_id`` alone derives ids from the process id, so two pytest processes
    started close together reuse each other's domains and see each other's traffic; the
    lock makes the claim exclusive across processes. Falls back to ``next_domain_id`` if
    every id is taken.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    start = next_domain_id()
    for offset in range(100):
        domain = 1 + (start - 1 + offset) % 100
        handle = open(_LOCK_DIR / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    yield next_domain_id()


@pytest.fixture
def graph():
    """A fresh GraphHarness (isolated context and ROS domain), closed after the test."""
    with claimed_domain() as domain:
        harness = GraphHarness(domain_id=domain)
        try:
            yield harness
        finally:
            harness.close()


@pytest.fixture
def new_graph():
    """Factory of further harnesses (each on its own claimed domain), all closed at the end."""
    with contextlib.ExitStack() as stack:

        def make() -> GraphHarness:
            harness = GraphHarness(domain_id=stack.enter_context(claimed_domain()))
            stack.callback(harness.close)
            return harness

        yield make


@pytest.fixture
def domain_env():
    """Environment for a child process on a claimed ROS domain."""
    with claimed_domain() as domain:
        yield dict(os.environ, ROS_DOMAIN_ID=str(domain))
