"""bag_check command line and repair of crashed bags (in-process)."""

from __future__ import annotations

import json
import shutil

import pytest
from rosbags.highlevel import AnyReader

from mmam_bag.bag_check import main
from mmam_bag.reader import BagError, read_messages
from mmam_bag.repair import repair_bag
from mmam_bag.typestore import get_typestore
from mmam_bag.writer import BagWriter

ACCEL = "/mmam/accel"


def crashed_bag(tmp_path, storage, accel_message, n=40):
    """Copy of an open bag after a flush: what SIGKILL leaves (plus an unflushed tail)."""
    clock = [0.0]
    writer = BagWriter(tmp_path / "live", storage=storage, flush_period_s=1.0, clock=lambda: clock[0])
    writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
    for k in range(n):
        writer.write_message(ACCEL, 10 + k, accel_message(k))
    writer.flush()
    for k in range(n, n + 5):  # never flushed: lost
        writer.write_message(ACCEL, 10 + k, accel_message(k))
    bag = tmp_path / "crashed"
    shutil.copytree(tmp_path / "live", bag)
    writer.close()
    return bag


def test_clean_bag_report_text_and_json(tmp_path, capsys, accel_message):
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
        for k in range(11):
            writer.write_message(ACCEL, 1_000_000_000 + k * 100_000_000, accel_message(k))
    assert main([str(bag)]) == 0
    text = capsys.readouterr().out
    assert "messages:  11 over 1.000 s" in text and "/mmam/accel" in text and "problems:  none" in text
    assert main([str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["message_count"] == 11 and report["duration_s"] == pytest.approx(1.0)
    assert report["topics"] == {ACCEL: {"type": "mmam_msgs/msg/TipAcceleration", "count": 11}}


def test_bad_arguments_give_one_error_line_and_exit_2(tmp_path, capsys, usage_error):
    assert usage_error(main, ["--bogus"]) == "error: the following arguments are required: bag\n"
    assert main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {tmp_path / 'missing'}: no such bag directory\n"


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_repair_of_a_crashed_bag(tmp_path, capsys, storage, accel_message):
    bag = crashed_bag(tmp_path, storage, accel_message)
    assert main([str(bag), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert not report["ok"] and not report["has_metadata"] and report["message_count"] == 40
    assert any("not closed cleanly" in p for p in report["problems"])
    with pytest.raises(BagError, match="not closed cleanly"):
        list(read_messages(bag))

    assert main([str(bag), "--repair", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["message_count"] == 40 and report["repair_actions"]
    assert [m.message.acceleration for m in read_messages(bag)] == [float(k) for k in range(40)]
    with AnyReader([bag], default_typestore=get_typestore()) as reader:
        assert [t for _c, t, _r in reader.messages()] == [10 + k for k in range(40)]
    # A second repair finds nothing to do.
    assert repair_bag(bag).actions == []
