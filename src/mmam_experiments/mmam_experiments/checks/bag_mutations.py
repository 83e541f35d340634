"""The bag fuzz's inputs: its two base bags (a recorded lockstep graph run, a PRBS identification
run; MCAP and sqlite3 each) and its seeded mutations (:class:`Mutation`), for
:mod:`mmam_experiments.checks.bag_fuzz`."""

from __future__ import annotations

import contextlib
import dataclasses
import io
from pathlib import Path

import numpy as np
import yaml
from scipy import signal as sps

from mmam_bag.reader import read_bag
from mmam_bag.typestore import get_typestore, stamped_header
from mmam_bag.writer import BagWriter
from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.runners.impulse_experiment import main as impulse_experiment_main
from mmam_ident.physical import actuator_transfer_function
from mmam_ident.prbs import PrbsSignal

GRAPH_DURATION_S = 0.2
"""Simulated time of the base graph bag [s] (100 steps of 2 ms; the strike at 0.05 s)."""


IDENT_SAMPLES = 500
"""Samples of the base identification bag (1 s of 2 ms PRBS)."""


__all__ = ["GRAPH_DURATION_S", "IDENT_SAMPLES", "KINDS", "METADATA_EDITS", "Mutation", "make_base_bags",
           "make_mutations"]

KINDS = ("bitflip", "byteset", "truncate", "insert", "delete", "metadata")


_KIND_WEIGHTS = (0.35, 0.10, 0.15, 0.10, 0.10, 0.20)


METADATA_EDITS = (
    "delete", "truncate", "message_count", "topic_count", "topic_type", "storage_identifier",
    "file_path", "text_flip", "duration", "qos", "not_yaml",
)


def _convert(source: Path, target: Path, storage: str) -> Path:
    """``source`` rewritten with ``storage`` (same topics, record times and CDR bytes)."""
    contents = read_bag(source)
    with BagWriter(target, storage=storage, fsync=False) as writer:
        for topic, msgtype in contents.topics.items():
            writer.add_topic(topic, msgtype)
        for message in contents.messages:
            writer.write(message.topic, message.timestamp_ns, message.rawdata)
    return target


def _graph_bag(path: Path) -> Path:
    """A lockstep run of the whole graph in one process, recorded (``impulse_experiment --bag``)."""
    with contextlib.redirect_stdout(io.StringIO()):
        code = impulse_experiment_main(["--mode", "mmam", "--duration", str(GRAPH_DURATION_S), "--strike-time", "0.05",
                     "--bag", str(path), "--json"])
    if code != 0:
        raise RuntimeError(f"the base graph run failed (exit {code})")
    return path


def _ident_bag(path: Path) -> Path:
    """Commands and LVDT strokes of the Eq. 20 actuator driven by a PRBS (seeded noise)."""

    num, den = actuator_transfer_function(load_rig_parameters())
    num_d, den_d, _ = sps.cont2discrete((num, den), 0.002, "zoh")
    u = PrbsSignal(1.0, IDENT_SAMPLES).samples()
    y = sps.lfilter(np.ravel(num_d), np.ravel(den_d), u)
    y = y + np.random.default_rng(11).normal(0.0, 0.01 * y.std(), y.size)
    types = get_typestore().types

    with BagWriter(path, fsync=False) as writer:
        writer.add_topic("/mmam/command", "mmam_msgs/msg/ActuatorCommand")
        writer.add_topic("/mmam/lvdt", "mmam_msgs/msg/LvdtStroke")
        for k in range(u.size):
            t = 10**9 + k * 2_000_000
            writer.write_message("/mmam/lvdt", t + 1000, types["mmam_msgs/msg/LvdtStroke"](stamped_header(t), float(y[k])))
            writer.write_message("/mmam/command", t + 2000,
                                 types["mmam_msgs/msg/ActuatorCommand"](stamped_header(t), float(u[k]), 0.0))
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
