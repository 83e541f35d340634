"""Checked reading of rosbag2 bags (MCAP or sqlite3), with recovery of crashed recordings.
Each storage is read by its own module (:mod:`mmam_bag.mcap_storage`, :mod:`mmam_bag.sqlite3_storage`);
the checks common to both (record order, canonical CDR, the counts of ``metadata.yaml``) are here.

Pure module (no rclpy). :func:`read_messages` refuses a damaged bag with a :class:`BagError`
that names the file and what is wrong, unless ``recover=True``: then it returns every
complete message it can prove intact (MCAP chunks whose CRC holds; committed sqlite3
transactions). :func:`inspect_bag` reports topics, counts and problems without raising for
bad content (``bag_check`` prints it).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, TypeAlias, cast

import numpy as np
import yaml
from numpy.typing import NDArray

from mmam_bag.errors import BagError
from mmam_bag.mcap_storage import read_mcap_storage
from mmam_bag.metadata import METADATA_FILE
from mmam_bag.sqlite3_storage import read_sqlite3_storage
from mmam_bag.typestore import get_typestore

__all__ = [
    "BagError",
    "BagMessage",
    "BagContents",
    "bag_topics",
    "inspect_bag",
    "read_bag",
    "read_messages",
    "read_arrays",
    "select_messages",
    "split_order",
    "verify_messages",
]

_Row: TypeAlias = tuple[int, int, str, str, bytes]
"""One message read from a storage file: (timestamp [ns], file order, topic, msgtype, CDR bytes)."""


@dataclasses.dataclass
class BagMessage:
    """One recorded message.

    Attributes
    ----------
    topic : str
    timestamp_ns : int
        Record (receive) time [ns].
    msgtype : str
        ``package/msg/Name``.
    rawdata : bytes
        CDR bytes.
    """

    topic: str
    timestamp_ns: int
    msgtype: str
    rawdata: bytes

    @functools.cached_property
    def message(self) -> Any:
        """The message deserialized with :func:`mmam_bag.typestore.get_typestore` (on first access, then cached).

        Raises
        ------
        BagError
            If the bytes do not deserialize as ``msgtype`` or the type is unknown.
        """
        try:
            return get_typestore().deserialize_cdr(self.rawdata, self.msgtype)
        except Exception as exc:  # rosbags raises SerdeError, KeyError, TypesysError ...
            raise BagError(
                f"{self.topic} at {self.timestamp_ns} ns: cannot deserialize as {self.msgtype}: {exc}"
            ) from None


@dataclasses.dataclass
class BagContents:
    """Everything read from a bag (see :func:`read_bag`).

    Attributes
    ----------
    path : Path
        The bag directory.
    storage : str
        ``mcap`` or ``sqlite3``.
    files : list of Path
        Storage files read.
    topics : dict of str to str
        ``{topic: msgtype}``.
    messages : list of BagMessage
        Time-ordered (stable: equal timestamps keep file order).
    problems : list of str
        Everything wrong (empty for a clean bag).
    has_metadata : bool
        Whether ``metadata.yaml`` was there and readable.
    closed_cleanly : bool
        Whether every storage file was properly closed (MCAP footer; sqlite3 without a WAL tail).
    metadata : dict or None
        The parsed ``rosbag2_bagfile_information``.
    """

    path: Path
    storage: str
    files: list[Path]
    topics: dict[str, str]
    messages: list[BagMessage]
    problems: list[str]
    has_metadata: bool
    closed_cleanly: bool
    metadata: dict[str, Any] | None = None

    def counts(self) -> dict[str, int]:
        """Messages per topic (every topic, zeros included)."""
        result = {topic: 0 for topic in self.topics}
        for message in self.messages:
            result[message.topic] += 1
        return result


def _load_metadata(bag: Path, problems: list[str]) -> dict[str, Any] | None:
    file = bag / METADATA_FILE
    if not file.is_file():
        problems.append(
            f"{file}: missing (the bag was not closed cleanly: recorder killed?); "
            "read it with recover=True or run `bag_check --repair`"
        )
        return None
    try:
        document = yaml.safe_load(file.read_text(encoding="utf-8"))
        info = document["rosbag2_bagfile_information"]
        if not isinstance(info, dict) or not isinstance(info.get("relative_file_paths"), list):
            raise TypeError("relative_file_paths is not a list")
        int(info["message_count"])
        str(info["storage_identifier"])
        return info
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        problems.append(f"{file}: not a valid rosbag2 metadata file ({type(exc).__name__}: {exc})")
        return None


def split_order(file: Path) -> tuple[int, str]:
    """Sort key of a split bag's storage files without ``metadata.yaml``: by the number after the
    last ``_`` (``x_2.mcap`` before ``x_10.mcap``), then by name."""
    number = file.stem.rpartition("_")[2]
    return (int(number) if number.isdigit() else -1, file.name)


def _storage_files(bag: Path, info: dict[str, Any] | None) -> tuple[str, list[Path]]:
    if info is not None:
        files = [bag / str(name) for name in info["relative_file_paths"]]
        storage = str(info["storage_identifier"])
    else:
        files = sorted(bag.glob("*.mcap"), key=split_order) or sorted(bag.glob("*.db3"), key=split_order)
        storage = "mcap" if files and files[0].suffix == ".mcap" else "sqlite3"
    if not files:
        raise BagError(f"{bag}: no storage file (*.mcap or *.db3) in the bag directory")
    for file in files:
        if not file.is_file():
            raise BagError(f"{file}: storage file listed in {METADATA_FILE} does not exist")
    if storage not in ("mcap", "sqlite3"):
        raise BagError(f"{bag}: unsupported storage_identifier {storage!r} (expected mcap or sqlite3)")
    return storage, files


def read_bag(bag_dir: str | os.PathLike[str], recover: bool = False) -> BagContents:
    """Read a whole bag, checked.

    Parameters
    ----------
    bag_dir : path-like
        The bag directory (holding ``metadata.yaml`` and the storage file, or the files of a
        split bag: read as one bag, in time order).
    recover : bool
        ``False``: any problem raises. ``True``: return every intact message and list the
        problems in :attr:`BagContents.problems`.

    Raises
    ------
    BagError
        If the directory is missing or has no storage file; with ``recover=False`` also
        for any problem (truncation, corruption, no ``metadata.yaml``, counts that disagree
        with ``metadata.yaml``), naming the file.
    """
    contents = _read(bag_dir, recover)
    if not recover and contents.problems:
        raise BagError("; ".join(contents.problems))
    return contents


def _read(bag_dir: str | os.PathLike[str], recover: bool) -> BagContents:
    bag = Path(bag_dir)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag directory")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a directory (a rosbag2 bag is a directory with metadata.yaml)")
    problems: list[str] = []
    info = _load_metadata(bag, problems)
    storage, files = _storage_files(bag, info)
    topics: dict[str, str] = {}
    rows: list[_Row] = []
    closed = True
    for file in files:
        first = len(rows)
        if storage == "mcap":
            stored, closed_file = read_mcap_storage(file, topics, problems)
        else:
            stored, closed_file = read_sqlite3_storage(file, topics, problems, recover)
        closed &= closed_file
        rows += [(timestamp, first + i, topic, msgtype, data) for i, (timestamp, topic, msgtype, data) in enumerate(stored)]
        _check_record_order(file, rows[first:], problems)
    rows.sort(key=lambda row: (row[0], row[1]))
    messages = [BagMessage(topic, timestamp, msgtype, data) for timestamp, _i, topic, msgtype, data in rows]
    messages = verify_messages(bag, messages, problems, drop_bad=recover)
    if info is not None:
        expected = int(info["message_count"])
        if expected != len(messages):
            problems.append(
                f"{bag / METADATA_FILE}: says {expected} messages, the storage holds {len(messages)} intact ones"
            )
        counted: dict[str, int] = {}
        for message in messages:
            counted[message.topic] = counted.get(message.topic, 0) + 1
        for entry in info.get("topics_with_message_count") or []:
            try:
                name = str(entry["topic_metadata"]["name"])
                msgtype = str(entry["topic_metadata"]["type"])
                listed = int(entry["message_count"])
            except (KeyError, TypeError, ValueError):
                problems.append(f"{bag / METADATA_FILE}: malformed topics_with_message_count entry")
                continue
            topics.setdefault(name, msgtype)
            if topics[name] != msgtype:
                problems.append(f"{bag / METADATA_FILE}: {name} is {msgtype}, the storage says {topics[name]}")
            if listed != counted.get(name, 0) and expected == len(messages):
                problems.append(
                    f"{bag / METADATA_FILE}: says {listed} messages on {name}, the storage holds {counted.get(name, 0)}"
                )
    return BagContents(bag, storage, files, topics, messages, problems, info is not None, closed, info)


def _check_record_order(file: Path, rows: Sequence[_Row], problems: list[str]) -> None:
    """Per topic, a recorder writes in receive order: record times never go back in a file.

    (Across topics they may: a writer that records header stamps as record times, e.g.
    ``impulse_experiment --bag``, writes a late vision sample with its earlier exposure time.)
    """
    last: dict[str, int] = {}
    backwards: dict[str, list[tuple[int, int, int]]] = {}
    for i, (timestamp, _order, topic, _msgtype, _data) in enumerate(rows):
        previous = last.get(topic)
        if previous is not None and timestamp < previous:
            backwards.setdefault(topic, []).append((i, previous, timestamp))
        last[topic] = timestamp
    for topic, events in sorted(backwards.items()):
        i, before, after = events[0]
        problems.append(
            f"{file}: {topic}: record times go backwards {len(events)} time(s) in storage order (first at message "
            f"{i}: {before} then {after} ns): corrupt, or a recorder clock that jumped back"
        )


def _stamp_of(message: Any) -> tuple[int, int] | None:
    """``(sec, nanosec)`` of a message's ``header.stamp`` (or ``rosgraph_msgs/Clock``'s clock), else None."""
    stamp = getattr(getattr(message, "header", None), "stamp", None)
    if stamp is None:
        stamp = getattr(message, "clock", None)
    if stamp is None or not hasattr(stamp, "nanosec"):
        return None
    return int(stamp.sec), int(stamp.nanosec)


def _is_canonical(store: Any, rawdata: bytes, decoded: Any, msgtype: str) -> bool:
    """Whether ``rawdata`` is ``decoded`` serialized again, up to the content of padding bytes.

    Fast CDR (rclpy) leaves alignment padding uninitialised (e.g. the 5 bytes after a
    ``"camera"`` frame_id hold stale buffer bytes) and pads the message to a multiple of 4
    bytes (rosbags does not), so the bytes may differ there: a difference
    is accepted where the canonical byte is 0 and the decoder ignores the byte (set to 0xFF it
    decodes to the same message). Anything else (a bool byte not 0/1, a changed encapsulation
    header, a length that differs) is not canonical.
    """
    canonical = bytes(store.serialize_cdr(decoded, msgtype))
    if canonical == rawdata:
        return True
    extra = len(rawdata) - len(canonical)
    if extra and not (0 < extra < 4 and len(rawdata) % 4 == 0):  # Fast DDS pads the whole message to 4 bytes
        return False
    rawdata = rawdata[: len(canonical)]
    if canonical == rawdata:
        return True
    differ = np.flatnonzero(np.frombuffer(canonical, np.uint8) != np.frombuffer(rawdata, np.uint8))
    probe = np.frombuffer(canonical, np.uint8).copy()
    if differ[0] < 4 or probe[differ].any():
        return False
    probe[differ] = 0xFF
    return bool(bytes(store.serialize_cdr(store.deserialize_cdr(probe.tobytes(), msgtype), msgtype)) == canonical)


def verify_messages(
    bag: Path, messages: list[BagMessage], problems: list[str], drop_bad: bool = False
) -> list[BagMessage]:
    """Check every message of a known type; the messages that pass (all of them unless ``drop_bad``).

    Checks, per message: it deserializes as its type; serialized again it gives the same bytes
    but for the content of padding bytes (:func:`_is_canonical`: the encapsulation header,
    bools 0 or 1, no trailing bytes; a flipped bit there is caught); its ``header.stamp``
    (or ``/clock``'s time) is a valid time (``sec >= 0``, ``nanosec < 10^9``). Per topic:
    header stamps never go back in record order (every graph topic has one publisher that
    stamps in order; a re-send repeats a stamp, and a re-send of an earlier stamp is no fault
    either). Found problems are appended to ``problems`` (one line per topic and kind).
    Messages of a type the typestore does not know are not checked.

    Parameters
    ----------
    bag : Path
        For the messages.
    messages : list of BagMessage
        Time-ordered (record time).
    problems : list of str
        Appended to.
    drop_bad : bool
        Leave out the messages that fail a per-message check (recovery); stamps going back
        drop nothing (which of the two is wrong cannot be told).
    """
    store = get_typestore()
    bad: dict[tuple[str, str], list[int]] = {}
    kept = []
    last_stamp: dict[str, tuple[int, int]] = {}
    sent: dict[str, set[tuple[int, int]]] = {}
    backwards: dict[str, list[tuple[int, int, int]]] = {}
    for message in messages:
        if message.msgtype not in store.types:
            kept.append(message)
            continue
        try:
            decoded = store.deserialize_cdr(message.rawdata, message.msgtype)
            canonical = _is_canonical(store, message.rawdata, decoded, message.msgtype)
        except Exception:  # rosbags raises SerdeError, struct.error, UnicodeDecodeError ...
            bad.setdefault((message.topic, f"do not deserialize as {message.msgtype}"), []).append(message.timestamp_ns)
            continue
        if not canonical:
            bad.setdefault((message.topic, "are not canonical CDR (bytes differ when serialized again)"),
                           []).append(message.timestamp_ns)
            continue
        stamp = _stamp_of(decoded)
        if stamp is not None and not (stamp[0] >= 0 and 0 <= stamp[1] < 1_000_000_000):
            bad.setdefault((message.topic, "have an invalid header stamp (sec < 0 or nanosec >= 1e9)"),
                           []).append(message.timestamp_ns)
            continue
        message.__dict__["message"] = decoded  # the cached_property's value: decoded once
        kept.append(message)
        if stamp is None:
            continue
        seen = sent.setdefault(message.topic, set())
        previous = last_stamp.get(message.topic)
        if previous is not None and stamp < previous:
            # A stamp seen before is a re-send (identical: no fault; different bytes: a conflict,
            # which bag_check's completeness check names for lockstep bags).
            if stamp in seen:
                continue
            backwards.setdefault(message.topic, []).append((message.timestamp_ns, *stamp))
        seen.add(stamp)
        last_stamp[message.topic] = stamp
    for (topic, what), times in sorted(bad.items()):
        problems.append(
            f"{bag}: {topic}: {len(times)} message(s) {what} (first recorded at {times[0]} ns)"
            + ("; left out" if drop_bad else "")
        )
    for topic, events in sorted(backwards.items()):
        record_ns, sec, nanosec = events[0]
        problems.append(
            f"{bag}: {topic}: header stamps go backwards {len(events)} time(s) (first to {sec}.{nanosec:09d} s, "
            f"recorded at {record_ns} ns): corrupt, or a publisher stamping out of order"
        )
    return kept if drop_bad else messages


def inspect_bag(bag_dir: str | os.PathLike[str]) -> BagContents:
    """Read a bag in recovery mode and report its problems instead of raising for them.

    Raises
    ------
    BagError
        Only when there is nothing to inspect (no directory, no storage file).
    """
    return _read(bag_dir, recover=True)


def bag_topics(bag_dir: str | os.PathLike[str]) -> dict[str, str]:
    """``{topic: msgtype}`` of a (clean) bag.

    Raises
    ------
    BagError
        As :func:`read_bag` with ``recover=False``.
    """
    return dict(read_bag(bag_dir).topics)


def _select(contents: BagContents, topics: Sequence[str] | None) -> set[str] | None:
    if topics is None:
        return None
    if isinstance(topics, str):
        topics = [topics]
    wanted = set()
    for topic in topics:
        name = topic if topic in contents.topics else "/" + topic.lstrip("/")
        if name not in contents.topics:
            available = ", ".join(sorted(contents.topics)) or "none"
            raise BagError(f"{contents.path}: has no topic {topic!r}; it has: {available}")
        wanted.add(name)
    return wanted


def read_messages(
    bag_dir: str | os.PathLike[str],
    topics: Sequence[str] | None = None,
    recover: bool = False,
) -> Iterator[BagMessage]:
    """The bag's messages in time order (stable for equal timestamps).

    Parameters
    ----------
    bag_dir : path-like
    topics : sequence of str, optional
        Only these topics; a leading ``/`` may be left out (``mmam/accel`` matches
        ``/mmam/accel``). ``None``: all.
    recover : bool
        See :func:`read_bag`.

    Raises
    ------
    BagError
        For a damaged bag (unless ``recover``), or a requested topic the bag does not
        have (the message lists the topics it has). Raised on the call, before iteration.
    """
    return iter(select_messages(read_bag(bag_dir, recover=recover), topics))


def select_messages(contents: BagContents, topics: Sequence[str] | None = None) -> list[BagMessage]:
    """The messages of a read bag on ``topics`` (as :func:`read_messages`, without reading again).

    Raises
    ------
    BagError
        For a topic the bag does not have (the message lists the topics it has).
    """
    wanted = _select(contents, topics)
    return [m for m in contents.messages if wanted is None or m.topic in wanted]


def _field(message: Any, path: str, topic: str) -> Any:
    value = message
    for part in path.split("."):
        if not hasattr(value, part):
            raise BagError(f"{topic}: message type {message.__msgtype__} has no field {path!r}")
        value = getattr(value, part)
    return value


def read_arrays(
    bag_dir: str | os.PathLike[str],
    topic: str,
    fields: Sequence[str],
    recover: bool = False,
) -> dict[str, NDArray[Any]]:
    """One topic's messages as numpy arrays.

    Parameters
    ----------
    bag_dir : path-like
    topic : str
        A leading ``/`` may be left out.
    fields : sequence of str
        Numeric field names, dotted for nested fields (``header.stamp.sec``). Fixed-size
        array fields give a 2-D array (n, size).
    recover : bool
        See :func:`read_bag`.

    Returns
    -------
    dict of str to ndarray
        ``"timestamp_ns"`` (int64, record time [ns], shape (n,)), ``"stamp_ns"`` (int64,
        ``header.stamp`` [ns], only for types with a header) and one float64 array per field.

    Raises
    ------
    BagError
        For a damaged bag, a missing topic (naming the available ones), a field the type
        does not have, or a non-numeric field.
    """
    contents = read_bag(bag_dir, recover=recover)
    (name,) = cast(set[str], _select(contents, [topic]))  # a set for a list of topics
    messages = [m for m in contents.messages if m.topic == name]
    result: dict[str, NDArray[Any]] = {
        "timestamp_ns": np.array([m.timestamp_ns for m in messages], dtype=np.int64)
    }
    decoded = [m.message for m in messages]
    fielddef = get_typestore().fielddefs.get(contents.topics[name])
    if fielddef is None:
        raise BagError(f"{name}: message type {contents.topics[name]} is unknown to the type store")
    has_header = any(field_name == "header" for field_name, _desc in fielddef[1])
    if has_header and decoded:
        result["stamp_ns"] = np.array(
            [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in decoded], dtype=np.int64
        )
    elif has_header:
        result["stamp_ns"] = np.zeros(0, dtype=np.int64)
    for path in fields:
        values = [_field(m, path, name) for m in decoded]
        try:
            result[path] = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            raise BagError(f"{name}: field {path!r} is not numeric") from None
    return result
