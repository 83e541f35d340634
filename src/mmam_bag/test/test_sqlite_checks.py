"""sqlite3 bags have no checksums: what the reader (and so bag_check) still catches, and what it cannot.

Each case changes one row of a closed bag through SQL (what a flipped bit in a row's payload
or column does) and checks the problem bag_check names; the last case is the documented
limit (docs/bags.md, "What sqlite3 corruption stays undetectable").
"""

from __future__ import annotations

import sqlite3
import struct

import pytest

from mmam_bag.bag_check import main
from mmam_bag.reader import BagError, inspect_bag, read_messages
from mmam_bag.typestore import get_typestore, stamped_header
from mmam_bag.writer import BagWriter

ACCEL, LVDT, VISION = "/mmam/accel", "/mmam/lvdt", "/mmam/vision"
N = 30


def _stamped(msgtype: str, k: int, **fields):
    return get_typestore().types[msgtype](stamped_header(k * 2_000_000, "tip"), **fields)


def write_bag(path):
    with BagWriter(path, storage="sqlite3", fsync=False) as writer:
        writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
        writer.add_topic(LVDT, "mmam_msgs/msg/LvdtStroke")
        writer.add_topic(VISION, "mmam_msgs/msg/VisionPosition")
        for k in range(N):
            t = 1_000_000 + k * 2_000_000
            writer.write_message(ACCEL, t, _stamped("mmam_msgs/msg/TipAcceleration", k, acceleration=float(k)))
            writer.write_message(LVDT, t, _stamped("mmam_msgs/msg/LvdtStroke", k, stroke=1e-3 * k))
            if k % 5 == 0:
                writer.write_message(VISION, t, _stamped("mmam_msgs/msg/VisionPosition", k, position=0.1, valid=True))
    return path / f"{path.name}_0.db3"


def _edit(db, sql, *args):
    connection = sqlite3.connect(str(db))
    try:
        connection.execute(sql, args)
        connection.commit()
    finally:
        connection.close()


def _row(db, topic, k):
    connection = sqlite3.connect(str(db))
    try:
        return connection.execute(
            "SELECT m.id, m.data FROM messages m JOIN topics t ON t.id = m.topic_id WHERE t.name = ? "
            "ORDER BY m.id LIMIT 1 OFFSET ?", (topic, k)).fetchone()
    finally:
        connection.close()


def _problems(bag, capsys):
    code = main([str(bag), "--no-completeness"])
    out = capsys.readouterr().out
    return code, out


def _flip(data: bytes, index: int, value: int) -> bytes:
    changed = bytearray(data)
    changed[index] = value
    return bytes(changed)


def test_a_clean_sqlite_bag_passes(tmp_path, capsys):
    bag = tmp_path / "clean"
    write_bag(bag)
    code, out = _problems(bag, capsys)
    assert code == 0 and "problems:  none" in out, out
    assert inspect_bag(bag).problems == []


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("bool_byte", f"{VISION}: 1 message(s) are not canonical CDR"),
        ("nanosec", f"{ACCEL}: 1 message(s) have an invalid header stamp"),
        ("stamp_ahead", f"{ACCEL}: header stamps go backwards 1 time(s)"),
        ("record_time", f"{ACCEL}: record times go backwards 1 time(s) in storage order"),
        ("topic_id", f"says {N} messages on {ACCEL}, the storage holds {N - 1}"),
        ("truncated_blob", f"{ACCEL}: 1 message(s) do not deserialize as mmam_msgs/msg/TipAcceleration"),
        ("trailing_bytes", f"{LVDT}: 1 message(s) do not deserialize as mmam_msgs/msg/LvdtStroke"),
        ("encapsulation", f"{ACCEL}: 1 message(s) do not deserialize as mmam_msgs/msg/TipAcceleration"),
        ("options", f"{ACCEL}: 1 message(s) are not canonical CDR"),
        ("deleted_row", f"says {2 * N + N // 5} messages, the storage holds {2 * N + N // 5 - 1} intact ones"),
    ],
)
def test_row_corruption_is_named_by_bag_check(tmp_path, capsys, case, expected):
    bag = tmp_path / case
    db = write_bag(bag)
    row_id, data = _row(db, VISION if case == "bool_byte" else LVDT if case == "trailing_bytes" else ACCEL, 3)
    if case == "bool_byte":
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", _flip(data, len(data) - 1, 2), row_id)
    elif case == "nanosec":  # nanosec (bytes 8..11, little endian) to 2e9
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?",
              data[:8] + struct.pack("<I", 2_000_000_000) + data[12:], row_id)
    elif case == "stamp_ahead":  # sec 0 -> 1: the next message goes back
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", _flip(data, 4, 1), row_id)
    elif case == "record_time":
        _edit(db, "UPDATE messages SET timestamp = timestamp + 1000000000 WHERE id = ?", row_id)
    elif case == "topic_id":  # an accel row moved to the LVDT topic (same CDR layout: decodes fine)
        _edit(db, "UPDATE messages SET topic_id = (SELECT id FROM topics WHERE name = ?) WHERE id = ?", LVDT, row_id)
    elif case == "truncated_blob":
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", data[:-3], row_id)
    elif case == "trailing_bytes":
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", data + bytes(8), row_id)
    elif case == "encapsulation":
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", _flip(data, 0, 0x40), row_id)
    elif case == "options":  # the encapsulation options bytes (2, 3) are 0 in ROS 2 CDR
        _edit(db, "UPDATE messages SET data = ? WHERE id = ?", _flip(data, 3, 0x02), row_id)
    elif case == "deleted_row":
        _edit(db, "DELETE FROM messages WHERE id = ?", row_id)
    code, out = _problems(bag, capsys)
    assert code == 1 and expected in out, out
    with pytest.raises(BagError, match=str(bag)):
        read_messages(bag)


def test_recovery_leaves_out_the_messages_that_fail_and_keeps_the_rest(tmp_path):
    bag = tmp_path / "bad"
    db = write_bag(bag)
    row_id, data = _row(db, ACCEL, 7)
    _edit(db, "UPDATE messages SET data = ? WHERE id = ?", data[:-3], row_id)
    accel = [m.message.acceleration for m in read_messages(bag, topics=[ACCEL], recover=True)]
    assert accel == [float(k) for k in range(N) if k != 7]


def test_a_changed_float_inside_a_row_stays_undetectable(tmp_path):
    # The limit of a format without checksums: a valid float64 changed into another valid one
    # (here the accel sample 3.0 -> 3.0000000000000004, one mantissa bit) reads back silently.
    bag = tmp_path / "silent"
    db = write_bag(bag)
    row_id, data = _row(db, ACCEL, 3)
    _edit(db, "UPDATE messages SET data = ? WHERE id = ?", _flip(data, len(data) - 8, data[-8] ^ 1), row_id)
    assert inspect_bag(bag).problems == []
    accel = [m.message.acceleration for m in read_messages(bag, topics=[ACCEL])]
    assert accel[3] != 3.0 and accel[3] == pytest.approx(3.0, rel=1e-15)
