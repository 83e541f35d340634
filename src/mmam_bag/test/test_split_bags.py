"""Split bags (rosbag2's max_bagfile_duration / max_bagfile_size): no message lost at a split,
every reader reads the files as one bag, a killed recorder's split bag is repaired, and the
writer's memory does not grow with the number of chunks once it splits."""

from __future__ import annotations

import gc
import shutil
import tracemalloc
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

from mmam_bag.bag_check import main as bag_check_main
from mmam_bag.reader import BagError, read_bag, read_messages, split_order
from mmam_bag.repair import repair_bag
from mmam_bag.typestore import get_typestore, stamped_header
from mmam_bag.writer import BagWriteError, BagWriter

ACCEL = "/mmam/accel"
LVDT = "/mmam/lvdt"
_SUFFIX = {"mcap": "mcap", "sqlite3": "db3"}


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _lvdt_message(k: int):
    return get_typestore().types["mmam_msgs/msg/LvdtStroke"](stamped_header(k * 2_000_000, "lvdt"), 1e-3 * k)


def _write_steps(writer: BagWriter, clock: FakeClock, accel_message, steps: range) -> None:
    """One accel and one lvdt message per 2 ms step, record time = step time (from 1 s)."""
    for k in steps:
        clock.now = k * 0.002
        t_ns = 1_000_000_000 + k * 2_000_000
        writer.write_message(ACCEL, t_ns, accel_message(k))
        writer.write_message(LVDT, t_ns + 1000, _lvdt_message(k))


def _split_bag(path: Path, storage: str, accel_message, n: int = 1000, **limits) -> BagWriter:
    clock = FakeClock()
    writer = BagWriter(path, storage=storage, flush_period_s=0.25, clock=clock, **limits)
    writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
    writer.add_topic(LVDT, "mmam_msgs/msg/LvdtStroke")
    _write_steps(writer, clock, accel_message, range(n))
    return writer


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_split_by_duration_loses_no_message_and_reads_as_one(tmp_path, storage, accel_message):
    bag = tmp_path / "bag"
    # 1000 steps of 2 ms (2 s) with a file every 0.5 s of record time: 4 files of 250 steps.
    _split_bag(bag, storage, accel_message, max_duration_s=0.5).close()
    names = [f"bag_{i}.{_SUFFIX[storage]}" for i in range(4)]
    assert sorted(p.name for p in bag.iterdir() if p.name != "metadata.yaml") == sorted(names)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == names
    assert [f["message_count"] for f in info["files"]] == [500, 500, 500, 500]
    assert [f["starting_time"]["nanoseconds_since_epoch"] for f in info["files"]] == [
        1_000_000_000 + i * 500_000_000 for i in range(4)]
    assert info["message_count"] == 2000
    # mmam_bag's checked reader: every message, once, in order, across the files.
    contents = read_bag(bag)
    assert [f.name for f in contents.files] == names and contents.problems == []
    assert contents.counts() == {ACCEL: 1000, LVDT: 1000}
    assert [m.message.acceleration for m in contents.messages if m.topic == ACCEL] == [float(k) for k in range(1000)]
    # rosbags' AnyReader on the directory reads the same bag.
    with AnyReader([bag], default_typestore=get_typestore()) as reader:
        counts: dict[str, int] = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
        stamps = [t for c, t, _raw in reader.messages() if c.topic == LVDT]
    assert counts == {ACCEL: 1000, LVDT: 1000}
    assert stamps == [1_000_000_000 + k * 2_000_000 + 1000 for k in range(1000)]
    assert bag_check_main([str(bag)]) == 0


def test_each_file_of_a_split_mcap_bag_reads_alone(tmp_path, accel_message):
    from mcap.reader import make_reader

    bag = tmp_path / "bag"
    _split_bag(bag, "mcap", accel_message, max_duration_s=0.5).close()
    per_file = []
    for file in sorted(bag.glob("*.mcap"), key=split_order):
        with open(file, "rb") as stream:
            reader = make_reader(stream, validate_crcs=True)
            topics = {c.topic for c in reader.get_summary().channels.values()}
            per_file.append((topics, sum(1 for _ in reader.iter_messages())))
    assert per_file == [({ACCEL, LVDT}, 500)] * 4


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_split_by_size_keeps_every_file_near_the_limit(tmp_path, storage, accel_message):
    bag = tmp_path / "bag"
    limit = 20_000
    writer = _split_bag(bag, storage, accel_message, n=3000, max_size_bytes=limit)
    writer.close()
    assert len(writer.files) >= 3
    assert read_bag(bag).counts() == {ACCEL: 3000, LVDT: 3000}
    assert sum(f.message_count for f in writer.files) == 6000
    if storage == "mcap":  # sqlite3's file has its pages and indexes: the limit only starts the next file
        # Checked at each flush (0.25 s: 250 messages, about 9 kB compressed at most): a file passes
        # the limit by less than one flush period's chunk plus its closing summary.
        assert all((bag / f.path).stat().st_size < limit + 12_000 for f in writer.files[:-1])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_killed_split_bag_is_read_in_order_and_repaired(tmp_path, storage, accel_message):
    writer = _split_bag(tmp_path / "live", storage, accel_message, n=1100, max_duration_s=0.5)
    writer.flush()
    killed = tmp_path / "killed"  # what a SIGKILL leaves: no metadata.yaml, the last file open
    shutil.copytree(tmp_path / "live", killed)
    writer.close()
    with pytest.raises(BagError, match="metadata.yaml: missing"):
        read_messages(killed)
    contents = read_bag(killed, recover=True)
    assert [f.name for f in contents.files] == [f"live_{i}.{_SUFFIX[storage]}" for i in range(5)]
    assert contents.counts() == {ACCEL: 1100, LVDT: 1100}
    result = repair_bag(killed)
    assert result.message_count == 2200
    assert read_bag(killed).counts() == {ACCEL: 1100, LVDT: 1100}
    info = yaml.safe_load((killed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert [f["message_count"] for f in info["files"]] == [500, 500, 500, 500, 200]
    with AnyReader([killed], default_typestore=get_typestore()) as reader:
        assert sum(1 for _ in reader.messages()) == 2200


def test_split_order_sorts_by_the_file_number():
    names = ["b_10.mcap", "b_2.mcap", "b_0.mcap", "b_1.mcap"]
    assert [p.name for p in sorted(map(Path, names), key=split_order)] == ["b_0.mcap", "b_1.mcap", "b_2.mcap",
                                                                            "b_10.mcap"]


def test_split_limits_are_checked(tmp_path):
    with pytest.raises(BagWriteError, match="max_duration_s: must be a finite number >= 0"):
        BagWriter(tmp_path / "a", max_duration_s=-1.0)
    with pytest.raises(BagWriteError, match="max_duration_s"):
        BagWriter(tmp_path / "b", max_duration_s=float("nan"))
    with pytest.raises(BagWriteError, match="max_size_bytes: must be an int >= 0"):
        BagWriter(tmp_path / "c", max_size_bytes=1.5)  # type: ignore[arg-type]


def _traced_bytes_per_chunk(tmp_path: Path, accel_message, max_duration_s: float) -> float:
    """Python-allocated bytes the writer gains per chunk, between chunk 400 and chunk 1200.

    Deterministic (a fake clock, no thread): a chunk every 10 ms flush period (5 steps of two
    messages); measured right after a flush, when no chunk is open.
    """
    clock = FakeClock()
    writer = BagWriter(tmp_path / f"bag_{max_duration_s:g}", flush_period_s=0.01, clock=clock,
                       max_duration_s=max_duration_s, fsync=False)
    writer.add_topic(ACCEL, "mmam_msgs/msg/TipAcceleration")
    writer.add_topic(LVDT, "mmam_msgs/msg/LvdtStroke")
    raw = {ACCEL: bytes(get_typestore().serialize_cdr(accel_message(1), "mmam_msgs/msg/TipAcceleration")),
           LVDT: bytes(get_typestore().serialize_cdr(_lvdt_message(1), "mmam_msgs/msg/LvdtStroke"))}

    def chunks(first: int, last: int) -> int:
        for k in range(5 * first, 5 * last):
            clock.now = k * 0.002
            writer.write(ACCEL, 1_000_000_000 + k * 2_000_000, raw[ACCEL])
            writer.write(LVDT, 1_000_000_000 + k * 2_000_000 + 1000, raw[LVDT])
        writer.flush()
        gc.collect()
        return tracemalloc.get_traced_memory()[0]

    tracemalloc.start()
    try:
        chunks(0, 400)
        before = chunks(400, 400 + 1)  # the warm-up's last chunk: measured after a flush, as the end is
        after = chunks(401, 1201)
    finally:
        tracemalloc.stop()
        writer.close()
    return (after - before) / 800


def test_the_writer_memory_does_not_grow_with_the_chunks_once_it_splits(tmp_path, accel_message):
    # Negative control: one file keeps a chunk index per chunk (measured 0.49 kB with two
    # channels; 0.95 kB with the graph's ten).
    assert _traced_bytes_per_chunk(tmp_path, accel_message, 0.0) > 300
    # A file every 1 s (100 chunks): a closed file's index is freed. What stays per file is its
    # entry in the bag's file list (measured 0.28 kB: 2.8 B per chunk here; at the recorder's
    # default of a file per 600 s and a chunk per 0.25 s, 0.12 B per chunk, 1.7 kB an hour).
    assert _traced_bytes_per_chunk(tmp_path, accel_message, 1.0) < 10
