"""Crash-safe rosbag2 bag writer (MCAP or sqlite3), no rclpy.

Why not rosbags' writer: it keeps every message in memory (MCAP: in a 1 MiB pending chunk;
sqlite3: in one transaction) until ``close()``, so a killed recorder loses all of a short
bag (docs/bags.md gives the measurement). This writer bounds the loss by time instead:

* MCAP: ``mcap.writer.Writer`` with chunking; every ``flush_period_s`` the open chunk is
  closed (chunk record + message indexes written), the stream flushed and ``fsync``-ed. A
  SIGKILL loses at most the last ``flush_period_s`` of messages; the file then has no
  summary/footer, which :func:`mmam_bag.reader.read_messages` (``recover=True``) and
  ``bag_check --repair`` handle.
* sqlite3: WAL journal, a commit every ``flush_period_s``; a kill loses at most the
  uncommitted tail. ``close()`` checkpoints and returns the file to a rollback journal, so
  the closed bag is one self-contained ``.db3``.

``close()`` writes the footer/summary (MCAP: schemas, channels, statistics, chunk indexes
and rosbag2's ``serialized_metadata`` record) and ``metadata.yaml`` (version 9).

Splitting, as rosbag2's ``max_bagfile_duration`` / ``max_bagfile_size``: with a limit set, the
bag is a sequence of storage files ``<bag>_0.mcap``, ``<bag>_1.mcap``, ...; when the open file
spans ``max_duration_s`` of record time, or has reached ``max_size_bytes`` on disk, it is closed
(footer, summary) and the next one opened, between two messages, so none is lost, and
``metadata.yaml`` lists every file. Why it matters: the MCAP writer keeps one chunk index
(about 1 KB) per chunk in memory until its file is closed, a chunk every ``flush_period_s``;
a closed file's index is freed, so the writer's memory is bounded by one file's chunks
(docs/bags.md, "Split bags").
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mmam_bag.errors import BagError
from mmam_bag.metadata import (
    METADATA_VERSION,
    ROS_DISTRO,
    FileRecord,
    TopicRecord,
    build_metadata,
    metadata_yaml_text,
    qos_dicts,
    qos_yaml,
    write_metadata_file,
)
from mmam_bag.typestore import TypestoreError, get_typestore, message_definition, type_hash

__all__ = ["BagWriter", "BagWriteError", "STORAGES", "storage_file_name"]

STORAGES = ("mcap", "sqlite3")
_SUFFIX = {"mcap": ".mcap", "sqlite3": ".db3"}

SQLITE_SCHEMA = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""
"""rosbag2's sqlite3 schema version 4 (Jazzy)."""

SQLITE_SCHEMA_VERSION = 4


class BagWriteError(BagError):
    """Bad use of :class:`BagWriter` (unknown topic/type/storage, existing path, closed bag)."""


def storage_file_name(bag_dir: str | os.PathLike[str], storage: str, index: int = 0) -> str:
    """rosbag2's name of a bag's storage file number ``index``: ``<dir name>_<index>.mcap`` / ``.db3``."""
    return f"{Path(bag_dir).name}_{index}{_SUFFIX[storage]}"


class _McapStorage:
    def __init__(self, file: Path, compression: str) -> None:
        from mcap.writer import CompressionType, Writer

        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        self.stream = open(file, "xb")
        # chunk_size is only a backstop: chunks are normally closed by the periodic flush.
        self.writer: Any = Writer(  # mcap's Writer is only partly annotated
            self.stream, chunk_size=4 * 1024 * 1024, compression=kinds[compression], enable_data_crcs=True
        )
        self.writer.start(profile="ros2", library="mmam_bag")
        self.schemas: dict[str, int] = {}
        self.sequence: dict[int, int] = {}

    def add_topic(self, record: TopicRecord) -> int:
        schema_id = self.schemas.get(record.msgtype)
        if schema_id is None:
            schema_id = self.writer.register_schema(
                name=record.msgtype,
                encoding="ros2msg",
                data=message_definition(record.msgtype).encode("utf-8"),
            )
            self.schemas[record.msgtype] = schema_id
        channel_id: int = self.writer.register_channel(
            topic=record.topic,
            message_encoding="cdr",
            schema_id=schema_id,
            metadata={
                "offered_qos_profiles": qos_yaml(record.offered_qos),
                "topic_type_hash": record.type_hash,
            },
        )
        self.sequence[channel_id] = 0
        return channel_id

    def write(self, channel_id: int, timestamp_ns: int, data: bytes) -> None:
        self.sequence[channel_id] += 1
        self.writer.add_message(
            channel_id=channel_id,
            log_time=timestamp_ns,
            data=data,
            publish_time=timestamp_ns,
            sequence=self.sequence[channel_id] & 0xFFFFFFFF,
        )

    def flush(self, sync: bool) -> None:
        self.writer.flush()
        if sync:
            os.fsync(self.stream.fileno())

    def size(self) -> int:
        """Bytes written to the file so far (the open chunk not included)."""
        return int(self.stream.tell())

    def close(self, serialized_metadata: str) -> None:
        self.writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        self.writer.finish()
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()


class _Sqlite3Storage:
    def __init__(self, file: Path) -> None:
        self.file = file
        self.connection = sqlite3.connect(str(file))
        self.connection.execute("PRAGMA journal_mode=WAL")
        self.connection.execute("PRAGMA synchronous=NORMAL")
        self.connection.executescript(SQLITE_SCHEMA)
        self.connection.execute(
            "INSERT INTO schema(schema_version, ros_distro) VALUES (?, ?)", (SQLITE_SCHEMA_VERSION, ROS_DISTRO)
        )
        self.connection.commit()
        self.types: set[str] = set()
        self.topic_count = 0

    def add_topic(self, record: TopicRecord) -> int:
        if record.msgtype not in self.types:
            self.connection.execute(
                "INSERT INTO message_definitions(topic_type, encoding, encoded_message_definition,"
                " type_description_hash) VALUES (?, ?, ?, ?)",
                (record.msgtype, "ros2msg", message_definition(record.msgtype), record.type_hash),
            )
            self.types.add(record.msgtype)
        self.topic_count += 1
        self.connection.execute(
            "INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)",
            (
                self.topic_count,
                record.topic,
                record.msgtype,
                record.serialization_format,
                qos_yaml(record.offered_qos),
                record.type_hash,
            ),
        )
        self.connection.commit()
        return self.topic_count

    def write(self, topic_id: int, timestamp_ns: int, data: bytes) -> None:
        self.connection.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", (topic_id, timestamp_ns, data)
        )

    def flush(self, sync: bool) -> None:
        self.connection.commit()

    def size(self) -> int:
        """Bytes of the database and its WAL journal on disk."""
        return sum(os.path.getsize(f) for f in (self.file, Path(f"{self.file}-wal")) if f.exists())

    def close(self, serialized_metadata: str) -> None:
        self.connection.execute(
            "INSERT INTO metadata(metadata_version, metadata) VALUES (?, ?)", (METADATA_VERSION, serialized_metadata)
        )
        self.connection.commit()
        self.connection.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        self.connection.execute("PRAGMA journal_mode=DELETE")
        self.connection.close()


class BagWriter:
    """Write a rosbag2 bag that survives a crash of the writing process.

    Parameters
    ----------
    path : path-like
        The bag directory to create (rosbag2 layout: ``<path>/<name>_0.mcap`` or ``.db3``
        plus ``metadata.yaml``). It must not exist unless ``overwrite``.
    storage : {"mcap", "sqlite3"}
    flush_period_s : float
        Longest time [s] a written message stays only in memory (> 0): the worst-case loss
        of a SIGKILL, measured on ``clock``.
    overwrite : bool
        Replace an existing directory.
    compression : {"zstd", "lz4", "none"}
        MCAP chunk compression (ignored for sqlite3).
    fsync : bool
        ``fsync`` the file at every flush (survives an OS crash, not only a process kill).
    clock : callable, optional
        Monotonic time source [s] for the flush period; ``time.monotonic`` by default
        (tests inject their own).
    custom_data : dict of str to str, optional
        rosbag2 ``custom_data`` of ``metadata.yaml``.
    max_duration_s : float
        Split (module docstring) when the open file's messages span this much record time [s];
        0: no split by time (rosbag2's ``max_bagfile_duration``).
    max_size_bytes : int
        Split when the open file holds this many bytes on disk; 0: no split by size (rosbag2's
        ``max_bagfile_size``). Checked at each flush, so a file may pass it by one flush
        period's messages.

    Raises
    ------
    BagWriteError
        For an unknown storage/compression, a non-positive flush period, a negative split
        limit, or an existing path without ``overwrite``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        storage: str = "mcap",
        flush_period_s: float = 0.25,
        overwrite: bool = False,
        *,
        compression: str = "zstd",
        fsync: bool = True,
        clock: Callable[[], float] = time.monotonic,
        custom_data: dict[str, str] | None = None,
        max_duration_s: float = 0.0,
        max_size_bytes: int = 0,
    ) -> None:
        if storage not in STORAGES:
            raise BagWriteError(f"storage: unknown storage {storage!r}; expected one of {', '.join(STORAGES)}")
        if compression not in ("zstd", "lz4", "none"):
            raise BagWriteError(f"compression: unknown {compression!r}; expected zstd, lz4 or none")
        if not (isinstance(flush_period_s, (int, float)) and flush_period_s > 0):
            raise BagWriteError(f"flush_period_s: must be > 0 s, got {flush_period_s!r}")
        if isinstance(max_duration_s, bool) or not isinstance(max_duration_s, (int, float)) or not (
                0 <= max_duration_s < float("inf")):
            raise BagWriteError(f"max_duration_s: must be a finite number >= 0 s (0: no split), got {max_duration_s!r}")
        if isinstance(max_size_bytes, bool) or not isinstance(max_size_bytes, int) or max_size_bytes < 0:
            raise BagWriteError(f"max_size_bytes: must be an int >= 0 (0: no split), got {max_size_bytes!r}")
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagWriteError(f"{self.path}: exists already (pass overwrite=True to replace it)")
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        for key, value in (custom_data or {}).items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagWriteError(f"custom_data: keys and values must be strings, got {key!r}: {value!r}")
        self.storage = storage
        self.flush_period_s = float(flush_period_s)
        self.custom_data = dict(custom_data or {})
        self._fsync = fsync
        self._clock = clock
        self.max_duration_ns = round(float(max_duration_s) * 1e9)
        self.max_size_bytes = max_size_bytes
        self._compression = compression
        self.path.mkdir(parents=True)
        self.files: list[FileRecord] = []
        """The storage files so far, the open one last."""
        self._topics: dict[str, tuple[int, TopicRecord]] = {}
        self._storage: Any = None
        self._open_file()
        self._start_ns: int | None = None
        self._end_ns = 0
        self._size_reached = False
        self._last_flush = clock()
        self._closed = False

    @property
    def file_name(self) -> str:
        """The open (after close: the last) storage file's name."""
        return self.files[-1].path

    def _open_file(self) -> None:
        record = FileRecord(storage_file_name(self.path, self.storage, len(self.files)))
        file = self.path / record.path
        self._storage = _McapStorage(file, self._compression) if self.storage == "mcap" else _Sqlite3Storage(file)
        self.files.append(record)
        # Every topic is declared in every file, so that each file reads alone.
        self._topics = {topic: (self._storage.add_topic(topic_record), topic_record)
                        for topic, (_id, topic_record) in self._topics.items()}

    def _close_file(self) -> None:
        self._storage.close(metadata_yaml_text(self.metadata_document()["rosbag2_bagfile_information"]))

    def split(self) -> None:
        """Close the open storage file and go on in the next one (as the limits do; module docstring)."""
        self._check_open()
        self._close_file()
        self._open_file()
        self._size_reached = False
        self._last_flush = self._clock()

    # -- topics -----------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, str]:
        """``{topic: msgtype}`` of the topics added so far."""
        return {topic: record.msgtype for topic, (_id, record) in self._topics.items()}

    def add_topic(self, topic: str, msgtype: str, qos: Any = None) -> None:
        """Add a topic (once; adding it again with the same type is a no-op).

        Parameters
        ----------
        topic : str
            Name as it should appear in the bag (e.g. ``/mmam/accel``).
        msgtype : str
            ``package/msg/Name``, known to :func:`mmam_bag.typestore.get_typestore`.
        qos : optional
            Offered QoS (see :func:`mmam_bag.metadata.qos_dicts`).

        Raises
        ------
        BagWriteError
            If the type is unknown, the topic exists with another type, or the bag is closed.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise BagWriteError(f"topic: expected a non-empty string, got {topic!r}")
        existing = self._topics.get(topic)
        if existing is not None:
            if existing[1].msgtype != msgtype:
                raise BagWriteError(f"{topic}: already added with type {existing[1].msgtype}, not {msgtype}")
            return
        try:
            record = TopicRecord(topic, msgtype, type_hash(msgtype), qos_dicts(qos))
        except TypestoreError as exc:
            raise BagWriteError(f"{topic}: {exc}") from None
        self._topics[topic] = (self._storage.add_topic(record), record)

    # -- messages ---------------------------------------------------------------------
    def write(self, topic: str, timestamp_ns: int, rawdata: bytes) -> None:
        """Write one CDR-serialized message (as ``rclpy.serialization.serialize_message`` gives).

        Parameters
        ----------
        topic : str
            An added topic.
        timestamp_ns : int
            Record (receive) time [ns], >= 0.
        rawdata : bytes
            CDR bytes, encapsulation header included.

        Raises
        ------
        BagWriteError
            For an unknown topic, a negative or non-integer timestamp, or a closed bag.
        """
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            known = ", ".join(sorted(self._topics)) or "none"
            raise BagWriteError(f"{topic}: topic not added to the bag (added: {known})")
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, int) or timestamp_ns < 0:
            raise BagWriteError(f"{topic}: timestamp_ns must be an int >= 0, got {timestamp_ns!r}")
        current = self.files[-1]
        if current.message_count and (self._size_reached or (
                self.max_duration_ns and timestamp_ns - current.start_ns >= self.max_duration_ns)):
            self.split()
            current = self.files[-1]
            entry = self._topics[topic]
        topic_id, record = entry
        self._storage.write(topic_id, timestamp_ns, bytes(rawdata))
        record.message_count += 1
        current.add(timestamp_ns)
        self._start_ns = timestamp_ns if self._start_ns is None else min(self._start_ns, timestamp_ns)
        self._end_ns = max(self._end_ns, timestamp_ns)
        self.flush_if_due()

    def write_message(self, topic: str, timestamp_ns: int, message: Any) -> None:
        """Serialize a rosbags-typestore message with the typestore and :meth:`write` it."""
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            known = ", ".join(sorted(self._topics)) or "none"
            raise BagWriteError(f"{topic}: topic not added to the bag (added: {known})")
        rawdata = get_typestore().serialize_cdr(message, entry[1].msgtype)
        self.write(topic, timestamp_ns, bytes(rawdata))

    # -- durability -------------------------------------------------------------------
    def flush_if_due(self) -> bool:
        """Flush when ``flush_period_s`` has passed since the last flush; returns whether it did.

        Call it from a timer too, so that the last messages reach the disk when no more
        arrive.
        """
        if self._closed:
            return False
        now = self._clock()
        if now - self._last_flush >= self.flush_period_s:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Make everything written so far durable (MCAP: close the chunk, flush, fsync; sqlite3: commit)."""
        self._check_open()
        self._storage.flush(self._fsync)
        self._last_flush = self._clock()
        if self.max_size_bytes and self._storage.size() >= self.max_size_bytes:
            self._size_reached = True  # split before the next message: an empty file is never opened

    def metadata_document(self) -> dict[str, Any]:
        """The ``metadata.yaml`` document for the messages written so far."""
        return build_metadata(
            storage_identifier=self.storage,
            files=self.files,
            topics=[record for _id, record in self._topics.values()],
            start_ns=self._start_ns or 0,
            end_ns=self._end_ns,
            custom_data=self.custom_data,
        )

    def close(self) -> None:
        """Write the footer/summary and ``metadata.yaml``; further calls do nothing."""
        if self._closed:
            return
        self._closed = True
        self._close_file()
        write_metadata_file(self.path, self.metadata_document())

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def message_count(self) -> int:
        """Messages written so far."""
        return sum(record.message_count for _id, record in self._topics.values())

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f"{self.path}: bag is closed")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
