"""BagWriter / reader round trips, metadata, schemas and the crash behaviour of the writers."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from mmam_bag.reader import BagError, bag_topics, inspect_bag, read_arrays, read_messages
from mmam_bag.typestore import get_typestore, message_definition, mmam_msg_dir, stamped_header, type_hash
from mmam_bag.writer import BagWriteError, BagWriter

ACCEL = "/mmam/accel"
VISION = "/mmam/vision"


def vision_message(k: int, position: float):
    cls = get_typestore().types["mmam_msgs/msg/VisionPosition"]
    return cls(stamped_header(k * 2_000_000, "camera"), position, True)


def write_sample_bag(path: Path, storage: str, accel_message, n: int = 50) -> None:
    with BagWriter(path, storage=storage) as writer:
        writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
        writer.add_topic(VISION, "mmam_msgs/msg/VisionPosition")
        for k in range(n):
            writer.write_message(ACCEL, 1_000_000_000 + k * 2_000_000, accel_message(k, 0.5 * k))
            if k % 5 == 0:
                writer.write_message(VISION, 1_000_000_000 + k * 2_000_000 + 1000, vision_message(k, -0.25 * k))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_and_anyreader(tmp_path, storage, accel_message):
    bag = tmp_path / "bag"
    write_sample_bag(bag, storage, accel_message)
    messages = list(read_messages(bag))
    assert len(messages) == 60
    stamps = [m.timestamp_ns for m in messages]
    assert stamps == sorted(stamps)
    accel = [m.message.acceleration for m in messages if m.topic == ACCEL]
    assert accel == [0.5 * k for k in range(50)]
    arrays = read_arrays(bag, "mmam/vision", ["position", "header.stamp.nanosec"])
    np.testing.assert_array_equal(arrays["position"], [-0.25 * k for k in range(0, 50, 5)])
    np.testing.assert_array_equal(arrays["stamp_ns"], [k * 2_000_000 for k in range(0, 50, 5)])
    np.testing.assert_array_equal(arrays["timestamp_ns"], [1_000_000_000 + k * 2_000_000 + 1000 for k in range(0, 50, 5)])
    assert bag_topics(bag) == {ACCEL: "mmam_msgs/msg/TipAcceleration", VISION: "mmam_msgs/msg/VisionPosition"}
    store = get_typestore()
    with AnyReader([bag], default_typestore=store) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        values = [
            reader.deserialize(raw, c.msgtype).acceleration
            for c, _t, raw in reader.messages()
            if c.topic == ACCEL
        ]
    assert counts == {ACCEL: 50, VISION: 10}
    assert values == accel


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_metadata_yaml_has_rosbag2_v9_fields(tmp_path, storage, accel_message):
    bag = tmp_path / "bag"
    write_sample_bag(bag, storage, accel_message)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for key in (
        "version", "storage_identifier", "relative_file_paths", "duration", "starting_time", "message_count",
        "topics_with_message_count", "compression_format", "compression_mode", "files", "custom_data", "ros_distro",
    ):
        assert key in info, key
    assert info["version"] == 9 and info["ros_distro"] == "jazzy" and info["storage_identifier"] == storage
    assert info["relative_file_paths"] == [f"bag_0.{'mcap' if storage == 'mcap' else 'db3'}"]
    assert info["message_count"] == 60
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 49 * 2_000_000
    by_topic = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert by_topic[ACCEL]["message_count"] == 50
    meta = by_topic[ACCEL]["topic_metadata"]
    assert meta["type_description_hash"] == type_hash("mmam_msgs/msg/TipAcceleration")
    assert meta["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert meta["serialization_format"] == "cdr"


def test_stamped_header_splits_the_stamp_into_seconds_and_nanoseconds():
    header = stamped_header(3 * 10**9 + 2_000_000, "tip")
    assert (header.stamp.sec, header.stamp.nanosec, header.frame_id) == (3, 2_000_000, "tip")
    assert header.__msgtype__ == "std_msgs/msg/Header"
    before = stamped_header(-1)
    assert (before.stamp.sec, before.stamp.nanosec, before.frame_id) == (-1, 999_999_999, "")


def test_type_hash_matches_rosidl_generated_hash():
    # The installed share/mmam_msgs/msg/*.json carries rosidl's own RIHS01 hash.
    generated = json.loads((mmam_msg_dir() / "PlantState.json").read_text())
    expected = {h["type_name"]: h["hash_string"] for h in generated["type_hashes"]}
    assert type_hash("mmam_msgs/msg/PlantState") == expected["mmam_msgs/msg/PlantState"]


def test_mcap_schema_holds_the_full_definition(tmp_path, accel_message):
    from mcap.reader import make_reader

    bag = tmp_path / "bag"
    write_sample_bag(bag, "mcap", accel_message)
    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        # The reference reader (what Foxglove's and PlotJuggler's readers implement) reads it all.
        assert sum(1 for _ in reader.iter_messages()) == 60
    schemas = {s.name: s for s in summary.schemas.values()}
    schema = schemas["mmam_msgs/msg/TipAcceleration"]
    text = schema.data.decode()
    assert schema.encoding == "ros2msg"
    assert text == message_definition("mmam_msgs/msg/TipAcceleration")
    assert text.startswith("std_msgs/Header header\nfloat64 acceleration\n")
    assert "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec" in text
    channels = {c.topic: c for c in summary.channels.values()}
    assert channels[ACCEL].message_encoding == "cdr"
    assert channels[ACCEL].metadata["topic_type_hash"].startswith("RIHS01_")
    assert "reliability: reliable" in channels[ACCEL].metadata["offered_qos_profiles"]
    assert summary.statistics.message_count == 60


def test_missing_topic_names_available_ones(tmp_path, accel_message):
    bag = tmp_path / "bag"
    write_sample_bag(bag, "mcap", accel_message)
    with pytest.raises(BagError, match=r"has no topic '/mmam/estimate'; it has: /mmam/accel, /mmam/vision"):
        read_messages(bag, topics=["/mmam/estimate"])
    with pytest.raises(BagError, match="has no field 'nope'"):
        read_arrays(bag, ACCEL, ["nope"])
    with pytest.raises(BagError, match="not numeric"):
        read_arrays(bag, ACCEL, ["header.frame_id"])


def test_reader_rejects_missing_and_non_bags(tmp_path):
    with pytest.raises(BagError, match="no such bag directory"):
        read_messages(tmp_path / "nothing")
    (tmp_path / "file").write_text("x")
    with pytest.raises(BagError, match="not a directory"):
        read_messages(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"no storage file"):
        read_messages(tmp_path / "empty")


def test_writer_rejects_bad_use(tmp_path, accel_message):
    with pytest.raises(BagWriteError, match="storage: unknown storage 'rosbag1'"):
        BagWriter(tmp_path / "a", storage="rosbag1")
    with pytest.raises(BagWriteError, match="flush_period_s: must be > 0"):
        BagWriter(tmp_path / "a", flush_period_s=0)
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagWriteError, match="exists already"):
        BagWriter(tmp_path / "exists")
    writer = BagWriter(tmp_path / "exists", overwrite=True)
    with pytest.raises(BagWriteError, match="unknown message type 'mmam_msgs/msg/Nope'"):
        writer.add_topic(ACCEL, "mmam_msgs/msg/Nope")
    writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
    with pytest.raises(BagWriteError, match="already added with type"):
        writer.add_topic(ACCEL, "mmam_msgs/msg/LvdtStroke")
    with pytest.raises(BagWriteError, match=r"/mmam/other: topic not added to the bag \(added: /mmam/accel\)"):
        writer.write("/mmam/other", 0, b"\x00\x01\x00\x00")
    with pytest.raises(BagWriteError, match="timestamp_ns must be an int >= 0"):
        writer.write(ACCEL, -1, b"\x00\x01\x00\x00")
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(BagWriteError, match="bag is closed"):
        writer.write_message(ACCEL, 0, accel_message(0))


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_unclosed_writer_loses_only_what_was_not_flushed(tmp_path, storage, accel_message):
    """What a SIGKILL leaves: copy the files while the writer is still open."""
    clock = FakeClock()
    writer = BagWriter(tmp_path / "live", storage=storage, flush_period_s=0.25, clock=clock)
    writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
    for k in range(100):  # 100 messages 2 ms apart: a flush at 0.25 s and 0.5 s
        clock.now = k * 0.002 * 3  # 6 ms per message -> flushes after k = 42 and k = 84
        writer.write_message(ACCEL, k, accel_message(k))
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)
    writer.close()
    with pytest.raises(BagError, match="metadata.yaml: missing"):
        read_messages(killed)
    recovered = [m.message.acceleration for m in read_messages(killed, recover=True)]
    # Flush happens inside write() once 0.25 s passed since the last one: after k=42 and k=84.
    assert recovered == [float(k) for k in range(85)]
    assert [m.timestamp_ns for m in read_messages(tmp_path / "live")] == list(range(100))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbags_writer_alone_loses_everything_on_a_kill(tmp_path, storage, accel_message):
    """The measurement behind the design choice (docs/bags.md): rosbags' Writer before close()."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = get_typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(tmp_path / "live", version=9, storage_plugin=plugin)
    writer.open()
    connection = writer.add_connection(ACCEL, "mmam_msgs/msg/TipAcceleration", typestore=store)
    for k in range(5000):  # 10 s of 2 ms samples, ~0.4 MB
        writer.write(connection, k, store.serialize_cdr(accel_message(k), "mmam_msgs/msg/TipAcceleration"))
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)
    writer.close()
    contents = inspect_bag(killed)
    assert len(contents.messages) == 0
    assert contents.problems



def test_data_section_crc_is_written_and_checked(tmp_path, accel_message):
    from mmam_bag.mcap_scan import OP_DATA_END, scan_mcap

    bag = tmp_path / "bag"
    write_sample_bag(bag, "mcap", accel_message)
    data = bytearray((bag / "bag_0.mcap").read_bytes())
    scan = scan_mcap(bag / "bag_0.mcap")
    assert scan.has_footer and scan.problems == []
    # Flip one byte of a message index record (outside any chunk, so no chunk CRC covers it).
    import struct

    position = 8
    while data[position] != 0x07:  # first MessageIndex record
        position += 9 + struct.unpack_from("<Q", data, position + 1)[0]
    assert data.find(bytes([OP_DATA_END])) > 0
    data[position + 20] ^= 0x01
    (bag / "bag_0.mcap").write_bytes(bytes(data))
    with pytest.raises(BagError, match="data section CRC mismatch"):
        list(read_messages(bag))


def test_typestore_falls_back_to_the_source_tree(monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", "")
    folder = mmam_msg_dir()
    assert folder.parts[-3:] == ("src", "mmam_msgs", "msg")
    assert (folder / "TipAcceleration.msg").is_file()
