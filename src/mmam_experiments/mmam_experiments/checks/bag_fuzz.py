"""Seeded bag mutations through every bag-reading tool (issue 13; test/faults/test_bag_fuzz.py).

A mutation (bit flips, a byte set, a truncation, inserted or deleted bytes, an edit of
``metadata.yaml``) is applied to a copy of a base bag, MCAP or sqlite3, and every tool that
reads bags runs on the copy, in this process, exactly as its command line would:

* ``bag_check`` (``--json``), ``estimate_bag`` (``--json``, and ``--recover``),
  ``impulse_experiment --from-bag`` (``--json``) and the ``player`` (its node's constructor,
  which reads the bag and builds the steps) on a recorded lockstep graph run;
* ``identify`` (``--json``) on a PRBS identification bag (the same mutation, re-scaled to it).

Each run is classified against the tool's result on the unmutated bag:

``correct``
    exit 0 and exactly the original result (report, output bag, player steps);
``refused``
    exit != 0 with an ``error: ...`` line on stderr (or bag_check's problems) naming the bag,
    no traceback;
``recovered``
    ``--recover`` only: exit 0, a result that differs, and the problems read past reported
    (``recovered_from``);
``value_change``
    sqlite3 only: exit 0 with a different result, where the bag's messages differ from the
    original only inside row payloads that still decode as valid, canonical messages: the
    documented limit of a format without checksums (docs/bags.md);
``silent``, ``crash``, ``hang``, ``unclear``
    a different result without a reported problem; an exception escaping the tool; no
    answer within ``timeout_s``; a non-zero exit without an error naming the bag. These
    are the failures: none is allowed.

Run it with ``python -m mmam_experiments.checks.bag_fuzz --mutations 1000 --seed 13 [--json]``
(``scripts/fault_bags.sh``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "CATEGORIES",
    "FAILURES",
    "FuzzResult",
    "Mutation",
    "make_base_bags",
    "make_mutations",
    "run_fuzz",
]

CATEGORIES = ("correct", "refused", "recovered", "value_change", "silent", "crash", "hang", "unclear")
FAILURES = ("silent", "crash", "hang", "unclear")

GRAPH_DURATION_S = 0.2
"""Simulated time of the base graph bag [s] (100 steps of 2 ms; the strike at 0.05 s)."""
IDENT_SAMPLES = 500
"""Samples of the base identification bag (1 s of 2 ms PRBS)."""

KINDS = ("bitflip", "byteset", "truncate", "insert", "delete", "metadata")
_KIND_WEIGHTS = (0.35, 0.10, 0.15, 0.10, 0.10, 0.20)
METADATA_EDITS = (
    "delete", "truncate", "message_count", "topic_count", "topic_type", "storage_identifier",
    "file_path", "text_flip", "duration", "qos", "not_yaml",
)


# -- base bags ---------------------------------------------------------------------------------


def _convert(source: Path, target: Path, storage: str) -> Path:
    """``source`` rewritten with ``storage`` (same topics, record times and CDR bytes)."""
    from mmam_bag.reader import read_bag
    from mmam_bag.writer import BagWriter

    contents = read_bag(source)
    with BagWriter(target, storage=storage, fsync=False) as writer:
        for topic, msgtype in contents.topics.items():
            writer.add_topic(topic, msgtype)
        for message in contents.messages:
            writer.write(message.topic, message.timestamp_ns, message.rawdata)
    return target


def _graph_bag(path: Path) -> Path:
    """A lockstep run of the whole graph in one process, recorded (``impulse_experiment --bag``)."""
    from mmam_experiments.runners.impulse_experiment import main

    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["--mode", "mmam", "--duration", str(GRAPH_DURATION_S), "--strike-time", "0.05",
                     "--bag", str(path), "--json"])
    if code != 0:
        raise RuntimeError(f"the base graph run failed (exit {code})")
    return path


def _ident_bag(path: Path) -> Path:
    """Commands and LVDT strokes of the Eq. 20 actuator driven by a PRBS (seeded noise)."""
    from scipy import signal as sps

    from mmam_bag.typestore import get_typestore
    from mmam_bag.writer import BagWriter
    from mmam_common.params import load_rig_parameters
    from mmam_ident.physical import actuator_transfer_function
    from mmam_ident.prbs import PrbsSignal

    num, den = actuator_transfer_function(load_rig_parameters())
    num_d, den_d, _ = sps.cont2discrete((num, den), 0.002, "zoh")
    u = PrbsSignal(1.0, IDENT_SAMPLES).samples()
    y = sps.lfilter(np.ravel(num_d), np.ravel(den_d), u)
    y = y + np.random.default_rng(11).normal(0.0, 0.01 * y.std(), y.size)
    store = get_typestore()
    types = store.types

    def header(t_ns: int) -> Any:
        return types["std_msgs/msg/Header"](types["builtin_interfaces/msg/Time"](t_ns // 10**9, t_ns % 10**9), "")

    with BagWriter(path, fsync=False) as writer:
        writer.add_topic("/mmam/command", "mmam_msgs/msg/ActuatorCommand")
        writer.add_topic("/mmam/lvdt", "mmam_msgs/msg/LvdtStroke")
        for k in range(u.size):
            t = 10**9 + k * 2_000_000
            writer.write_message("/mmam/lvdt", t + 1000, types["mmam_msgs/msg/LvdtStroke"](header(t), float(y[k])))
            writer.write_message("/mmam/command", t + 2000,
                                 types["mmam_msgs/msg/ActuatorCommand"](header(t), float(u[k]), 0.0))
    return path


def make_base_bags(directory: Path) -> dict[str, dict[str, Path]]:
    """``{storage: {"graph": bag, "ident": bag}}`` for mcap and sqlite3, written under ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    graph = _graph_bag(directory / "graph_mcap")
    ident = _ident_bag(directory / "ident_mcap")
    return {
        "mcap": {"graph": graph, "ident": ident},
        "sqlite3": {"graph": _convert(graph, directory / "graph_sqlite3", "sqlite3"),
                    "ident": _convert(ident, directory / "ident_sqlite3", "sqlite3")},
    }


# -- mutations ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One seeded change of a bag, defined relative to the file it hits (so it applies to any bag).

    Attributes
    ----------
    index : int
    storage : str
        ``mcap`` or ``sqlite3``: the base bags it applies to.
    kind : str
        One of :data:`KINDS`.
    where : tuple of float
        Positions as fractions of the storage file's size, in [0, 1).
    values : tuple of int
        Bit numbers, byte values or lengths, by kind.
    edit : str
        For ``metadata``: one of :data:`METADATA_EDITS`.
    """

    index: int
    storage: str
    kind: str
    where: tuple[float, ...] = ()
    values: tuple[int, ...] = ()
    edit: str = ""

    def describe(self) -> str:
        """One line for reports."""
        if self.kind == "metadata":
            return f"#{self.index} {self.storage} metadata.yaml: {self.edit}"
        spots = ", ".join(f"{w:.4f}" for w in self.where)
        return f"#{self.index} {self.storage} {self.kind} at {spots} of the file {list(self.values)}"

    def apply(self, bag: Path) -> None:
        """Change the bag directory ``bag`` (a copy) in place."""
        if self.kind == "metadata":
            _edit_metadata(bag / "metadata.yaml", self.edit, self.values)
            return
        file = next(p for p in sorted(bag.iterdir()) if p.suffix in (".mcap", ".db3"))
        data = bytearray(file.read_bytes())
        size = len(data)
        spots = [min(size - 1, int(w * size)) for w in self.where]
        if self.kind == "bitflip":
            for spot, bit in zip(spots, self.values):
                data[spot] ^= 1 << bit
        elif self.kind == "byteset":
            data[spots[0]] = self.values[0]
        elif self.kind == "truncate":
            del data[spots[0]:]
        elif self.kind == "insert":
            data[spots[0]:spots[0]] = bytes(self.values)
        elif self.kind == "delete":
            del data[spots[0]:spots[0] + self.values[0]]
        file.write_bytes(bytes(data))


def _edit_metadata(file: Path, edit: str, values: tuple[int, ...]) -> None:
    text = file.read_text(encoding="utf-8")
    document = yaml.safe_load(text)
    info = document["rosbag2_bagfile_information"]
    if edit == "delete":
        file.unlink()
        return
    if edit == "truncate":
        file.write_text(text[: values[0] % max(1, len(text))], encoding="utf-8")
        return
    if edit == "text_flip":
        raw = bytearray(text.encode("utf-8"))
        raw[values[0] % len(raw)] ^= 1 << (values[1] % 8)
        file.write_bytes(bytes(raw))
        return
    if edit == "not_yaml":
        file.write_text("rosbag2_bagfile_information: [unclosed\n", encoding="utf-8")
        return
    topics = info["topics_with_message_count"]
    entry = topics[values[0] % len(topics)]
    if edit == "message_count":
        info["message_count"] = int(info["message_count"]) + (values[1] % 5) + 1
    elif edit == "topic_count":
        entry["message_count"] = int(entry["message_count"]) + (values[1] % 5) + 1
    elif edit == "topic_type":
        entry["topic_metadata"]["type"] = "mmam_msgs/msg/ExternalForce"
    elif edit == "storage_identifier":
        info["storage_identifier"] = "rosbag_v1"
    elif edit == "file_path":
        info["relative_file_paths"] = ["missing_0" + Path(info["relative_file_paths"][0]).suffix]
    elif edit == "duration":  # unused by readers: the result must not change
        info["duration"] = {"nanoseconds": int(values[1]) * 1000}
        info["starting_time"] = {"nanoseconds_since_epoch": int(values[1])}
    elif edit == "qos":  # unused by readers: the result must not change
        entry["topic_metadata"]["offered_qos_profiles"] = []
    file.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")


def make_mutations(n: int, seed: int) -> list[Mutation]:
    """``n`` seeded mutations, alternately for MCAP and sqlite3 bags."""
    rng = np.random.default_rng(seed)
    result = []
    for index in range(n):
        storage = ("mcap", "sqlite3")[index % 2]
        kind = str(rng.choice(KINDS, p=_KIND_WEIGHTS))
        if kind == "bitflip":
            count = int(rng.integers(1, 4))
            mutation = Mutation(index, storage, kind, tuple(rng.random(count).tolist()),
                                tuple(rng.integers(0, 8, count).tolist()))
        elif kind == "byteset":
            mutation = Mutation(index, storage, kind, (float(rng.random()),), (int(rng.integers(0, 256)),))
        elif kind == "truncate":
            mutation = Mutation(index, storage, kind, (float(rng.random()),))
        elif kind == "insert":
            length = int(rng.integers(1, 17))
            mutation = Mutation(index, storage, kind, (float(rng.random()),),
                                tuple(rng.integers(0, 256, length).tolist()))
        elif kind == "delete":
            mutation = Mutation(index, storage, kind, (float(rng.random()),), (int(rng.integers(1, 17)),))
        else:
            mutation = Mutation(index, storage, kind, (), tuple(rng.integers(0, 2**16, 2).tolist()),
                                str(rng.choice(METADATA_EDITS)))
        result.append(mutation)
    return result


# -- tools ---------------------------------------------------------------------------------------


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
    from mmam_bag.reader import read_bag

    digest = hashlib.sha256()
    for message in read_bag(bag).messages:
        digest.update(message.topic.encode() + message.timestamp_ns.to_bytes(8, "little") + message.rawdata)
    return digest.hexdigest()


def _bag_check(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    from mmam_bag.bag_check import main

    run = _call(main, [str(bag), "--json"], timeout_s)
    report = _json_or_none(run.out)
    if report is not None:
        report.pop("files", None)  # the storage file keeps the base bag's name in a copy
        run.result = json.loads(_normalise(json.dumps(report), bag))
    if run.code == 1 and report is not None and report.get("problems"):
        # problems found: the refusal is the report itself (exit 1), each problem names the file
        run.err = f"error: {report['bag']}: " + "; ".join(report["problems"])  # the report names the bag
    return run


def _estimate(bag: Path, work: Path, timeout_s: float, recover: bool = False) -> ToolRun:
    from mmam_estimator.estimate_bag import main

    out = work / ("estimates_recover" if recover else "estimates")
    shutil.rmtree(out, ignore_errors=True)
    argv = ["--bag", str(bag), "--out", str(out), "--json"] + (["--recover"] if recover else [])
    run = _call(main, argv, timeout_s)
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
    from mmam_experiments.runners.impulse_experiment import main

    run = _call(main, ["--from-bag", str(bag), "--json"], timeout_s)
    report = _json_or_none(run.out)
    run.result = None if report is None else {k: v for k, v in report.items() if k != "bag"}
    return run


def _identify(bag: Path, work: Path, timeout_s: float) -> ToolRun:
    from mmam_ident.identify import main

    run = _call(main, ["--bag", str(bag), "--duration", "1", "--estimation", "0.4", "--model", "arx",
                       "--physical", "tf", "--json"], timeout_s)
    report = _json_or_none(run.out)
    run.result = None if report is None else json.loads(_normalise(json.dumps(report), bag))
    return run


class _Player:
    """The player node's bag reading (its constructor: read, select, steps) in one rclpy context."""

    def __init__(self) -> None:
        self._graph: Any = None

    def __call__(self, bag: Path, work: Path, timeout_s: float) -> ToolRun:
        from rclpy.parameter import Parameter

        from mmam_bag.player_node import PlayerNode
        from mmam_common.params import ParameterError

        if self._graph is None:
            from mmam_common.in_process import InProcessGraph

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
def tools(player: _Player) -> list[tuple[str, str, Callable[[Path, Path, float], ToolRun]]]:
    """The bag-reading tools, each with the base bag it reads."""
    return [
        ("bag_check", "graph", _bag_check),
        ("estimate_bag", "graph", _estimate),
        ("estimate_bag --recover", "graph", _estimate_recover),
        ("impulse_experiment --from-bag", "graph", _impulse),
        ("player", "graph", player),
        ("identify", "ident", _identify),
    ]


# -- classification -------------------------------------------------------------------------------


def _messages(bag: Path) -> list[tuple[str, int, str, bytes]] | None:
    from mmam_bag.reader import BagError, read_bag

    try:
        return [(m.topic, m.timestamp_ns, m.msgtype, m.rawdata) for m in read_bag(bag).messages]
    except (BagError, OSError):
        return None


def _only_payload_values_changed(bag: Path, original: list[tuple[str, int, str, bytes]]) -> bool:
    """The bag reads cleanly and differs from the original only in the bytes of some payloads."""
    mutated = _messages(bag)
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


# -- the run --------------------------------------------------------------------------------------


@dataclasses.dataclass
class FuzzResult:
    """Counts per tool and category, and the failing cases."""

    mutations: int
    seed: int
    counts: dict[str, dict[str, int]]
    by_storage: dict[str, dict[str, dict[str, int]]]
    failures: list[str]
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def markdown(self) -> str:
        """The table of docs/reliability.md ("Bags and tools")."""
        columns = ("correct", "refused", "recovered", "value_change", "silent", "crash", "hang", "unclear")
        lines = ["| tool | storage | " + " | ".join(columns) + " |", "|---|---|" + "---:|" * len(columns)]
        for tool, per_storage in self.by_storage.items():
            for storage, counts in per_storage.items():
                lines.append(f"| {tool} | {storage} | " + " | ".join(str(counts.get(c, 0)) for c in columns) + " |")
        return "\n".join(lines) + "\n"


def run_fuzz(mutations: list[Mutation], base: dict[str, dict[str, Path]], work: Path,
             timeout_s: float = 120.0, progress: bool = False) -> FuzzResult:
    """Every mutation through every tool; counts and failures (with the mutation that caused them)."""
    started = time.monotonic()
    player = _Player()
    runners = tools(player)
    counts: dict[str, dict[str, int]] = {name: dict.fromkeys(CATEGORIES, 0) for name, _b, _r in runners}
    by_storage = {name: {s: dict.fromkeys(CATEGORIES, 0) for s in ("mcap", "sqlite3")} for name, _b, _r in runners}
    failures: list[str] = []
    try:
        references = {(storage, name): run(base[storage][which], work, timeout_s)
                      for storage in base for name, which, run in runners}
        for (storage, name), reference in references.items():
            if reference.crash or reference.hang or reference.result is None:
                raise RuntimeError(f"{name} fails on the unmutated {storage} bag: {reference.crash or reference.err}")
        originals = {(s, w): _messages(base[s][w]) or [] for s in base for w in ("graph", "ident")}
        for count, mutation in enumerate(mutations, start=1):
            copies = {}
            for which in ("graph", "ident"):
                copy = work / f"m{mutation.index:05d}_{which}"
                shutil.rmtree(copy, ignore_errors=True)
                shutil.copytree(base[mutation.storage][which], copy)
                mutation.apply(copy)
                copies[which] = copy
            for name, which, run in runners:
                outcome = run(copies[which], work, timeout_s)
                category = classify(outcome, references[(mutation.storage, name)], copies[which], mutation.storage,
                                    originals[(mutation.storage, which)])
                counts[name][category] += 1
                by_storage[name][mutation.storage][category] += 1
                if category in FAILURES:
                    detail = (outcome.crash or outcome.err or outcome.out).strip().splitlines()[-3:]
                    failures.append(f"{name}: {category}: {mutation.describe()}: {' | '.join(detail)}")
            for copy in copies.values():
                shutil.rmtree(copy, ignore_errors=True)
            if progress:
                print(f"bag_fuzz: {count}/{len(mutations)} mutations, {len(failures)} failures", file=sys.stderr,
                      flush=True)
    finally:
        player.close()
    return FuzzResult(len(mutations), -1, counts, by_storage, failures, time.monotonic() - started)


def main(argv: list[str] | None = None) -> int:
    """``python -m mmam_experiments.checks.bag_fuzz``: the fuzz, its table (or JSON), exit 1 on any failure."""
    from mmam_common.cli import MAX_SEED, ArgumentParser, number_in, print_json

    parser = ArgumentParser(prog="bag_fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--mutations", type=number_in(1, 100_000, integer=True), default=1000,
                        help="mutations, half MCAP, half sqlite3; [1, 100000] (1000)")
    parser.add_argument("--seed", type=number_in(0, MAX_SEED, integer=True), default=13,
                        help=f"seed of the mutations; [0, {MAX_SEED}] (13)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="mmam_bag_fuzz_") as scratch:
        work = Path(scratch)
        base = make_base_bags(work / "base")
        result = run_fuzz(make_mutations(args.mutations, args.seed), base, work, progress=not args.quiet)
    result.seed = args.seed
    if args.json:
        code = print_json(result.to_dict(), "bag_fuzz")
        if code:
            return code
    else:
        print(f"{result.mutations} mutations (seed {result.seed}), {result.wall_s:.0f} s")
        print(result.markdown(), end="")
        for line in result.failures:
            print(f"FAILURE: {line}")
    return 1 if result.failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
