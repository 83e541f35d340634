"""Reading one sqlite3 storage file of a rosbag2 bag (pure, no rclpy): its committed messages,
checked (header, truncation, integrity, WAL journal), and what is wrong with it.
:mod:`mmam_bag.reader` puts the files of a bag together and checks what is common to both storages.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from pathlib import Path

from mmam_bag.mcap_storage import StoredMessage

__all__ = ["read_sqlite3_storage", "sqlite_truncation"]


def sqlite_truncation(file: Path) -> str | None:
    """A description of the truncation of a sqlite3 file, from its header, or None."""
    size = file.stat().st_size
    with open(file, "rb") as stream:
        header = stream.read(100)
    if len(header) < 100 or not header.startswith(b"SQLite format 3\x00"):
        return "not a sqlite3 database (bad or truncated header)"
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    # The header page count is valid when the change counter matches version-valid-for.
    if header[24:28] == header[92:96] and pages and size < pages * page_size:
        return f"truncated: {size} bytes, the header says {pages} pages of {page_size} bytes"
    if size % page_size:
        return f"truncated: {size} bytes is not a whole number of {page_size}-byte pages"
    return None


def read_sqlite3_storage(file: Path, topics: dict[str, str], problems: list[str],
                         recover: bool) -> tuple[list[StoredMessage], bool]:
    """The messages of one sqlite3 storage file, in row order, and whether it was closed cleanly
    (no uncheckpointed WAL journal). Works on a copy (opening a crashed WAL database replays its
    journal, which writes). Adds ``{topic: msgtype}`` of its CDR topics to ``topics`` and what is
    wrong to ``problems`` (each naming the file); a failed integrity check stops the read unless
    ``recover``."""
    out: list[StoredMessage] = []
    wal = Path(f"{file}-wal")
    closed_cleanly = not (wal.exists() and wal.stat().st_size > 0)
    if not closed_cleanly:
        problems.append(f"{file}: has an uncheckpointed WAL journal (not closed cleanly: recorder killed?)")
    truncation = sqlite_truncation(file)
    if truncation:
        problems.append(f"{file}: {truncation}")
    with tempfile.TemporaryDirectory(prefix="mmam_bag_") as scratch:
        # Work on a copy: opening a crashed WAL database replays its journal, which writes.
        copy = Path(scratch) / file.name
        shutil.copyfile(file, copy)
        if wal.exists():
            shutil.copyfile(wal, Path(f"{copy}-wal"))
        try:
            connection = sqlite3.connect(str(copy))
            try:
                # integrity_check (not quick_check): also that the timestamp index matches the rows.
                status = connection.execute("PRAGMA integrity_check").fetchall()
                if status != [("ok",)]:
                    problems.append(f"{file}: sqlite integrity check failed: {status[0][0]}")
                    if not recover:
                        return out, closed_cleanly
                ids = {}
                for topic_id, name, msgtype, fmt in connection.execute(
                    "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
                ):
                    if fmt != "cdr":
                        problems.append(f"{file}: topic {name} has serialization {fmt!r}, not cdr; skipped")
                        continue
                    topics.setdefault(str(name), str(msgtype))
                    ids[topic_id] = (str(name), str(msgtype))
                unknown = 0
                for topic_id, timestamp, data in connection.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY id"
                ):
                    if topic_id not in ids or not isinstance(timestamp, int) or not isinstance(data, bytes):
                        unknown += 1
                        continue
                    topic, msgtype = ids[topic_id]
                    out.append((timestamp, topic, msgtype, data))
                if unknown:
                    problems.append(f"{file}: {unknown} message rows with an unknown topic or bad fields (corrupt)")
            finally:
                connection.close()
        except sqlite3.DatabaseError as exc:
            problems.append(f"{file}: not a readable sqlite3 database ({exc})")
            return out, False
    return out, closed_cleanly
