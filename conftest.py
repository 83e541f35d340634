"""The test tiers (docs/architecture.md, "Tests"): a test that starts a ROS graph (an rclpy
context) or a process (``subprocess``, ``multiprocessing``) must carry the ``graph`` marker, so
that ``scripts/test.sh --fast`` (not graph, not slow) never starts one. The check is here, at
the root of every test path, so that the tier cannot drift: an unmarked test that starts one
fails, naming what it started.
"""

from __future__ import annotations

import multiprocessing.process
import os
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy.context

_current: dict[str, Any] = {"item": None, "started": []}


def _recording(what: str, original: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if _current["item"] is not None:
            _current["started"].append(what)
        return original(*args, **kwargs)

    wrapper.__wrapped__ = original  # type: ignore[attr-defined]
    return wrapper


def pytest_configure(config: pytest.Config) -> None:
    # The sweeps' journals (mmam_experiments.execution) of the tests go to a folder of their own.
    os.environ.setdefault("MMAM_SWEEP_JOURNAL", tempfile.mkdtemp(prefix="mmam_test_sweeps_"))
    subprocess.Popen.__init__ = _recording("a process (subprocess)", subprocess.Popen.__init__)  # type: ignore[method-assign]
    multiprocessing.process.BaseProcess.start = _recording(  # type: ignore[method-assign]
        "a process (multiprocessing)", multiprocessing.process.BaseProcess.start)
    rclpy.context.Context.init = _recording("a ROS graph (rclpy context)", rclpy.context.Context.init)  # type: ignore[method-assign]


def _check(item: pytest.Item) -> None:
    started = sorted(set(_current["started"]))
    if started and item.get_closest_marker("graph") is None:
        report = os.environ.get("MMAM_TIER_REPORT")
        if report:  # listing mode, to find the unmarked tests in one run
            with open(report, "a", encoding="utf-8") as file:
                file.write(f"{item.nodeid}\t{', '.join(started)}\n")
            return
        pytest.fail(f"{item.nodeid} starts {', '.join(started)} without the `graph` marker "
                    "(@pytest.mark.graph, or pytestmark in its module)", pytrace=False)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    _current["item"], _current["started"] = item, []
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    result = yield
    _check(item)
    return result


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item) -> Iterator[None]:
    try:
        return (yield)
    finally:
        _current["item"] = None
