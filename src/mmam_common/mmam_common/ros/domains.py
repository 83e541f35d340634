"""ROS domain ids for isolated graphs: one per test harness or per multi-process run.

Pure module (no rclpy). A domain is *claimed* with an exclusive, non-blocking ``flock`` on
``DOMAIN_LOCK_DIR/<id>.lock``, held until the handle is closed or the process dies, so two
graphs on one machine (two pytest processes, a demo and a test) never share a domain.

* Graph tests (``mmam_testing.graph_harness``) take ids 1-100.
* Multi-process runs (``mmam_experiments``, ``scripts/*.sh``) take 215-232, valid Fast DDS
  domains on Linux that the tests never use.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import random
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Self

__all__ = ["MAX_DOMAIN_ID", "DOMAIN_LOCK_DIR", "RUN_DOMAINS", "DomainLease", "claim_domain_id", "claim_run_domain",
           "next_domain_id"]

_counter = itertools.count()

RUN_DOMAINS = tuple(range(215, 233))
"""Domains of multi-process runs (215-232)."""

MAX_DOMAIN_ID = 232
"""Largest valid ROS domain id on Linux (Fast DDS: 0-101 and 215-232; the ports of higher ids overflow)."""


def next_domain_id() -> int:
    """A ROS domain id for a new harness, distinct within this process and across processes.

    Valid Fast DDS domain ids on Linux are 0-101 (and 215-232); this takes 1-100, starting
    from the process id so that two pytest processes are unlikely to overlap.
    """
    base = int(os.environ.get("MMAM_TEST_DOMAIN_BASE", os.getpid()))
    return 1 + (base + next(_counter)) % 100


DOMAIN_LOCK_DIR = Path(tempfile.gettempdir()) / "mmam_test_domains"
"""Lock files ``<id>.lock``: a harness holds an exclusive flock on its domain's file."""


def claim_domain_id(start: int | None = None) -> tuple[int, IO[str] | None]:
    """Claim a ROS domain id no other harness on this machine holds.

    Tries ids from :func:`next_domain_id` on, taking an exclusive, non-blocking ``flock`` on
    ``DOMAIN_LOCK_DIR/<id>.lock`` (released when the returned handle is closed, or when the
    process dies). Two pytest processes started together therefore never share a domain.

    Returns
    -------
    (int, file or None)
        The domain id and the open lock file (None if every id was taken, in which case the
        id is unclaimed).
    """
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    first = next_domain_id() if start is None else start
    for offset in range(100):
        domain = 1 + (first - 1 + offset) % 100
        handle = _lock(domain)
        if handle is not None:
            return domain, handle
    return first, None


def _lock(domain: int) -> IO[str] | None:
    """The open lock file of ``domain`` with an exclusive, non-blocking ``flock`` taken, or None
    when another process holds it."""
    handle = open(DOMAIN_LOCK_DIR / f"{domain}.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle




def claim_run_domain(requested: int | None = None, candidates: Sequence[int] = RUN_DOMAINS) -> tuple[int, IO[str]]:
    """Claim a domain for a multi-process run: ``requested``, or a free one of ``candidates``.

    Returns
    -------
    (int, file)
        The domain and its open lock file (keep it open for the run).

    Raises
    ------
    RuntimeError
        When ``requested`` is held by another run, or every candidate is.
    """
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    order = [requested] if requested is not None else random.sample(list(candidates), len(candidates))
    for domain in order:
        handle = _lock(domain)
        if handle is not None:
            return domain, handle
    if requested is not None:
        raise RuntimeError(f"ROS domain {requested} is in use by another mmam run (lock {DOMAIN_LOCK_DIR}/{requested}.lock)")
    raise RuntimeError(f"every ROS domain {candidates[0]}-{candidates[-1]} is in use by other mmam runs")


class DomainLease:
    """The part of a graph that holds its domain's lock file: released by :meth:`release_domain`
    (the graph's ``close``); a graph is a context manager that closes itself."""

    _domain_lock: IO[str] | None = None

    def release_domain(self) -> None:
        """Close the lock file: another run may take the domain."""
        if self._domain_lock is not None:
            self._domain_lock.close()
            self._domain_lock = None

    def close(self) -> None:
        self.release_domain()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
