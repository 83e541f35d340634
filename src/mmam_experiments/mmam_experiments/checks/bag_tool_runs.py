"""The bag fuzz's tool runs: every bag-reading tool called in this process as its command line
would be, under a deadline (:class:`ToolRun`), and the classification of a run against the
tool's result on the unmutated bag (:func:`classify`; the categories of
:mod:`mmam_experiments.checks.bag_fuzz`)."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import shutil
import signal
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from rclpy.parameter import Parameter

from mmam_bag.bag_check import main as bag_check_main
from mmam_bag.player_node import PlayerNode
from mmam_bag.reader import BagError, read_bag
from mmam_common.rig.validation import ParameterError
from mmam_common.ros.in_process import InProcessGraph
from mmam_estimator.estimate_bag import main as estimate_bag_main
from mmam_experiments.runners.impulse_experiment import main as impulse_experiment_main
from mmam_ident.identify import main as identify_main

__all__ = ["CATEGORIES", "FAILURES", "PlayerTool", "ToolRun", "bag_messages", "classify", "tools"]

CATEGORIES = ("correct", "refused", "recovered", "value_change", "silent", "crash", "hang", "unclear")


FAILURES = ("silent", "crash", "hang", "unclear")


class _Timeout(BaseException):
    pass


@contextlib.contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    def expire(_signum: int, _frame: Any) -> None:
        raise _Timeout()

    # pytest-timeout (method signal) may own an ITIMER_REAL of its own: it is put back after.
    previous = signal.signal(signal.SIGALRM, expire)
    outer, _interval = signal.setitimer(signal.ITIMER_REAL, seconds)
    started = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer > 0:
            signal.setitimer(signal.ITIMER_REAL, max(1e-3, outer - (time.monotonic() - started)))


@dataclasses.dataclass
class ToolRun:
    """What one tool did on one bag: exit code, output, and a fingerprint of its result."""
    code: int | None
    out: str
    err: str
    result: Any = None
    crash: str = ""
    hang: bool = False
    recovered: bool = False


def _call(main: Callable[[list[str]], int], argv: list[str], timeout_s: float) -> ToolRun:
    out, err = io.StringIO(), io.StringIO()
    try:
        with _deadline(timeout_s), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 2
    except _Timeout:
        return ToolRun(None, out.getvalue(), err.getvalue(), hang=True)
    except Exception:  # a traceback: the failure this fuzz looks for
        return ToolRun(None, out.getvalue(), err.getvalue(), crash=traceback.format_exc(limit=4))
    return ToolRun(code, out.getvalue(), err.getvalue())


def _normalise(text: str, bag: Path) -> str:
    return text.replace(str(bag), "<bag>")


def _json_or_none(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return None


def _bag_digest(bag: Path) -> str:
    digest = hashlib.sha256()
    for message in read_bag(bag).messages:
        digest.update(message.topic.encode() + message.timestamp_ns.to_bytes(8, "little") + message.rawdata)
    return digest.hexdigest()


def _bag_check(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    run = _call(bag_check_main, [str(bag), "--json"], timeout_s)
    report = _json_or_none(run.out)
    if report is not None:
        report.pop("files", None)  # the storage file keeps the base bag's name in a copy
        run.result = json.loads(_normalise(json.dumps(report), bag))
    if run.code == 1 and report is not None and report.get("problems"):
        # problems found: the refusal is the report itself (exit 1), each problem names the file
        run.err = f"error: {report['bag']}: " + "; ".join(report["problems"])  # the report names the bag
    return run


def _estimate(bag: Path, work: Path, timeout_s: float, recover: bool = False) -> ToolRun:
    out = work / ("estimates_recover" if recover else "estimates")
    shutil.rmtree(out, ignore_errors=True)
    argv = ["--bag", str(bag), "--out", str(out), "--json"] + (["--recover"] if recover else [])
    run = _call(estimate_bag_main, argv, timeout_s)
    summary = _json_or_none(run.out)
    if run.code == 0 and summary is not None:
        run.recovered = bool(summary.get("recovered_from"))
        summary = {k: v for k, v in summary.items() if k not in ("bag", "out", "recovered_from")}
        run.result = (summary, _bag_digest(out))
    shutil.rmtree(out, ignore_errors=True)
    return run


def _estimate_recover(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    return _estimate(bag, work, timeout_s, recover=True)


def _impulse(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    run = _call(impulse_experiment_main, ["--from-bag", str(bag), "--json"], timeout_s)
    report = _json_or_none(run.out)
    run.result = None if report is None else {k: v for k, v in report.items() if k != "bag"}
    return run


def _identify(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    run = _call(identify_main, ["--bag", str(bag), "--duration", "1", "--estimation", "0.4", "--model", "arx",
                       "--physical", "tf", "--json"], timeout_s)
    report = _json_or_none(run.out)
    run.result = None if report is None else json.loads(_normalise(json.dumps(report), bag))
    return run


class PlayerTool:
    """The player node's bag reading (its constructor: read, select, steps) in one rclpy context."""
    def __init__(self) -> None:
        self._graph: Any = None

    def __call__(self, bag: Path, work: Path, timeout_s: float) -> ToolRun:

        if self._graph is None:
            self._graph = InProcessGraph()
        out, err = io.StringIO(), io.StringIO()
        node = None
        try:
            with _deadline(timeout_s):
                node = PlayerNode(**self._graph.node_kwargs, start_parameter_services=False,
                                  parameter_overrides=[Parameter("bag", value=str(bag))])
                steps = [(s.stamp_ns, s.record_ns, s.needs_ack, [(i.topic, i.stamp_ns, i.rawdata) for i in s.items])
                         for s in node.steps]
            return ToolRun(0, "", "", result=steps)
        except ParameterError as exc:  # what spin_node prints as `error: ...`, exit 2
            err.write(f"error: {exc}\n")
            return ToolRun(2, out.getvalue(), err.getvalue())
        except _Timeout:
            return ToolRun(None, "", "", hang=True)
        except Exception:
            return ToolRun(None, "", "", crash=traceback.format_exc(limit=4))
        finally:
            if node is not None:
                node.destroy_node()

    def close(self) -> None:
        if self._graph is not None:
            self._graph.close()
            self._graph = None


# (name, base bag, run)
def tools(player: PlayerTool) -> list[tuple[str, str, Callable[[Path, Path, float], ToolRun]]]:
    """The bag-reading tools, each with the base bag it reads."""
    return [
        ("bag_check", "graph", _bag_check),
        ("estimate_bag", "graph", _estimate),
        ("estimate_bag --recover", "graph", _estimate_recover),
        ("impulse_experiment --from-bag", "graph", _impulse),
        ("player", "graph", player),
        ("identify", "ident", _identify),
    ]


def bag_messages(bag: Path) -> list[tuple[str, int, str, bytes]] | None:
    try:
        return [(m.topic, m.timestamp_ns, m.msgtype, m.rawdata) for m in read_bag(bag).messages]
    except (BagError, OSError):
        return None


def _only_payload_values_changed(bag: Path, original: list[tuple[str, int, str, bytes]]) -> bool:
    """The bag reads cleanly and differs from the original only in the bytes of some payloads."""
    mutated = bag_messages(bag)
    if mutated is None or len(mutated) != len(original):
        return False
    return all(a[:3] == b[:3] and len(a[3]) == len(b[3]) for a, b in zip(mutated, original))


def classify(run: ToolRun, reference: ToolRun, bag: Path, storage: str,
             original_messages: list[tuple[str, int, str, bytes]]) -> str:
    """One of :data:`CATEGORIES` for a tool's run on a mutated bag (see the module docstring)."""
    if run.hang:
        return "hang"
    if run.crash or "Traceback" in run.err:
        return "crash"
    if run.code == reference.code and run.result == reference.result and run.result is not None:
        return "correct"
    if run.code != 0:
        names_bag = str(bag) in run.err
        return "refused" if names_bag and any(line.startswith("error:") for line in run.err.splitlines()) else "unclear"
    if run.recovered:
        return "recovered"
    if storage == "sqlite3" and _only_payload_values_changed(bag, original_messages):
        return "value_change"
    return "silent"
