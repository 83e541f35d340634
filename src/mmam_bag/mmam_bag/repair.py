"""Repair of a bag whose recorder was killed (pure, no rclpy).

After a SIGKILL a bag has no ``metadata.yaml`` and, for MCAP, no summary/footer (rosbags'
readers refuse it). :func:`repair_bag` makes it readable by ordinary readers again:

* MCAP: the intact messages (complete chunks with a valid CRC) are rewritten into a new,
  properly closed MCAP file (schemas, channels and channel metadata kept verbatim, summary,
  rosbag2 ``serialized_metadata`` record); the original is kept beside it as
  ``<file>.damaged`` (it is not listed in ``metadata.yaml``, so readers ignore it).
* sqlite3: the WAL journal's committed transactions are checkpointed into the database,
  which goes back to a rollback journal; rows of unknown topics are reported, not deleted.

Then ``metadata.yaml`` (version 9) is written from what the storage holds.
"""

from __future__ import annotations

import dataclasses
import os
import sqlite3
from pathlib import Path
from typing import Any

import yaml

from mmam_bag.mcap_scan import scan_mcap
from mmam_bag.metadata import (
    METADATA_FILE,
    FileRecord,
    TopicRecord,
    build_metadata,
    metadata_yaml_text,
    qos_dicts,
    write_metadata_file,
)
from mmam_bag.reader import BagError, inspect_bag
from mmam_bag.typestore import TypestoreError, type_hash

__all__ = ["RepairResult", "repair_bag"]


@dataclasses.dataclass
class RepairResult:
    """What :func:`repair_bag` did.

    Attributes
    ----------
    bag : Path
    actions : list of str
        Human-readable steps taken (empty: nothing needed repair).
    message_count : int
        Messages in the repaired bag.
    problems_before : list of str
        The problems found before repair.
    """

    bag: Path
    actions: list[str]
    message_count: int
    problems_before: list[str]


def _parse_qos(text: str | None) -> list[dict[str, Any]]:
    if not text:
        return qos_dicts(None)
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError:
        return qos_dicts(None)
    return loaded if isinstance(loaded, list) and all(isinstance(x, dict) for x in loaded) else qos_dicts(None)


def _hash_for(msgtype: str, stored: str | None) -> str:
    if stored:
        return stored
    try:
        return type_hash(msgtype)
    except TypestoreError:
        return ""


def _repair_mcap(file: Path, actions: list[str]) -> tuple[list[TopicRecord], int, int, bool]:
    from mcap.writer import CompressionType, Writer

    scan = scan_mcap(file)
    records: dict[int, TopicRecord] = {}
    for channel in scan.channels.values():
        schema = scan.schemas.get(channel.schema_id)
        if schema is None:
            continue
        records[channel.id] = TopicRecord(
            channel.topic,
            schema.name,
            _hash_for(schema.name, channel.metadata.get("topic_type_hash")),
            _parse_qos(channel.metadata.get("offered_qos_profiles")),
        )
    messages = [m for m in scan.messages if m[0] in records]
    for channel_id, _t, _d in messages:
        records[channel_id].message_count += 1
    times = [t for _c, t, _d in messages]
    start, end = (min(times), max(times)) if times else (0, 0)
    if scan.has_footer and not scan.problems:
        return list(records.values()), start, end, False
    temporary = file.with_name(file.name + ".repairing")
    with open(temporary, "wb") as stream:
        writer: Any = Writer(stream, compression=CompressionType.ZSTD, enable_data_crcs=True)  # partly annotated
        writer.start(profile="ros2", library="mmam_bag repair")
        schema_ids = {}
        for schema in scan.schemas.values():
            schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids = {}
        for channel in scan.channels.values():
            if channel.id in records:
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_ids[channel.schema_id], channel.metadata
                )
        for channel_id, log_time, data in messages:
            writer.add_message(channel_ids[channel_id], log_time, data, log_time)
        info = build_metadata(
            storage_identifier="mcap",
            file_name=file.name,
            topics=list(records.values()),
            start_ns=start,
            end_ns=end,
        )["rosbag2_bagfile_information"]
        writer.add_metadata("rosbag2", {"serialized_metadata": metadata_yaml_text(info)})
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
    damaged = file.with_name(file.name + ".damaged")
    os.replace(file, damaged)
    os.replace(temporary, file)
    actions.append(
        f"rewrote {file.name} with a summary and footer ({len(messages)} intact messages); "
        f"original kept as {damaged.name}"
    )
    return list(records.values()), start, end, True


def _repair_sqlite(file: Path, actions: list[str]) -> tuple[list[TopicRecord], int, int, bool]:
    wal = Path(f"{file}-wal")
    had_wal = wal.exists()
    try:
        connection = sqlite3.connect(str(file))
        try:
            records: dict[int, TopicRecord] = {}
            for topic_id, name, msgtype, qos_text, stored_hash in connection.execute(
                "SELECT id, name, type, offered_qos_profiles, type_description_hash FROM topics"
            ):
                records[topic_id] = TopicRecord(
                    str(name), str(msgtype), _hash_for(str(msgtype), stored_hash), _parse_qos(qos_text)
                )
            for topic_id, count in connection.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id"):
                if topic_id in records:
                    records[topic_id].message_count = int(count)
            start, end = connection.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
            connection.commit()
            connection.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            connection.execute("PRAGMA journal_mode=DELETE")
        finally:
            connection.close()
    except sqlite3.DatabaseError as exc:
        raise BagError(f"{file}: cannot repair, not a readable sqlite3 database ({exc})") from None
    if had_wal:
        actions.append(f"checkpointed the WAL journal of {file.name} into the database")
    return list(records.values()), int(start or 0), int(end or 0), had_wal


def repair_bag(bag_dir: str | os.PathLike[str]) -> RepairResult:
    """Make a crashed or damaged bag readable by ordinary readers (rosbags ``AnyReader``, ``ros2 bag``).

    Parameters
    ----------
    bag_dir : path-like
        The bag directory.

    Returns
    -------
    RepairResult

    Raises
    ------
    BagError
        If there is nothing to repair from (no directory, no storage file, unreadable database).
    """
    before = inspect_bag(bag_dir)
    bag = before.path
    actions: list[str] = []
    merged: dict[str, TopicRecord] = {}
    files: list[FileRecord] = []
    for file in before.files:  # a split bag: each file alone, then the bag's totals
        if before.storage == "mcap":
            found, first, last, _changed = _repair_mcap(file, actions)
        else:
            found, first, last, _changed = _repair_sqlite(file, actions)
        files.append(FileRecord(file.name, first, last, sum(t.message_count for t in found)))
        for record in found:
            total = merged.setdefault(record.topic, dataclasses.replace(record, message_count=0))
            total.message_count += record.message_count
    topics = list(merged.values())
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    count = sum(t.message_count for t in topics)
    needs_metadata = not before.has_metadata or bool(actions) or any(METADATA_FILE in p for p in before.problems)
    if needs_metadata:
        custom = (before.metadata or {}).get("custom_data") if before.metadata else None
        document = build_metadata(
            storage_identifier=before.storage,
            files=files,
            topics=topics,
            start_ns=start,
            end_ns=end,
            custom_data=custom if isinstance(custom, dict) else None,
        )
        write_metadata_file(bag, document)
        actions.append(f"wrote {METADATA_FILE} ({count} messages on {len(topics)} topics)")
    return RepairResult(bag, actions, count, list(before.problems))
