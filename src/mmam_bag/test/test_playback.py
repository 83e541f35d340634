"""Pure playback logic: selection/remap, stamps, steps, wall schedule, lockstep state machine."""

from __future__ import annotations

import dataclasses
import struct

import pytest

from mmam_bag.playback import (
    LockstepPlayback,
    PlaybackError,
    PlaybackItem,
    WallPlayback,
    build_steps,
    cdr_stamp_ns,
    parse_remap,
    prepare_items,
    wall_schedule_ns,
)

HEADER = "std_msgs/msg/Header"


@dataclasses.dataclass
class Raw:
    topic: str
    msgtype: str
    timestamp_ns: int
    rawdata: bytes


def cdr_with_stamp(stamp_ns: int, little: bool = True) -> bytes:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    endian = "<" if little else ">"
    return bytes([0, 1 if little else 0, 0, 0]) + struct.pack(endian + "iI", sec, nanosec) + b"\x00" * 8


TYPES = {"a/msg/Accel": HEADER, "a/msg/Vision": HEADER, "a/msg/NoHeader": "float64"}


def item(topic: str, stamp: int, record: int) -> PlaybackItem:
    return PlaybackItem(topic, topic, "a/msg/Accel", record, stamp, b"")


def test_cdr_stamp_both_endiannesses_and_no_header():
    assert cdr_stamp_ns(cdr_with_stamp(3_000_000_007), HEADER) == 3_000_000_007
    assert cdr_stamp_ns(cdr_with_stamp(12_345, little=False), "builtin_interfaces/msg/Time") == 12_345
    assert cdr_stamp_ns(cdr_with_stamp(5), "float64") is None
    assert cdr_stamp_ns(b"\x00\x01\x00\x00", HEADER) is None


def test_parse_remap():
    assert parse_remap("mmam/accel:=/replay/accel, /mmam/vision:=v") == {"/mmam/accel": "/replay/accel", "/mmam/vision": "v"}
    assert parse_remap("") == {}
    with pytest.raises(PlaybackError, match="bad entry 'mmam/accel'; expected 'from:=to'"):
        parse_remap("mmam/accel")
    with pytest.raises(PlaybackError, match="bad entry ':=x'"):
        parse_remap(":=x")


def test_prepare_items_selects_remaps_and_reads_stamps():
    messages = [
        Raw("/mmam/accel", "a/msg/Accel", 100, cdr_with_stamp(2_000_000)),
        Raw("/mmam/truth", "a/msg/Accel", 101, cdr_with_stamp(2_000_000)),
        Raw("/mmam/other", "a/msg/NoHeader", 102, cdr_with_stamp(9)),
    ]
    items = prepare_items(messages, TYPES, topics=["mmam/accel", "/mmam/other"], remap={"/mmam/accel": "/x"},
                          available=["/mmam/accel", "/mmam/truth", "/mmam/other"])
    assert [(i.topic, i.source_topic, i.stamp_ns) for i in items] == [
        ("/x", "/mmam/accel", 2_000_000), ("/mmam/other", "/mmam/other", 102)]
    with pytest.raises(PlaybackError,
                       match=r"topic '/mmam/nope' is not in the bag; it has: /mmam/accel, /mmam/other, /mmam/truth"):
        prepare_items(messages, TYPES, topics=["mmam/nope"], available=["/mmam/accel", "/mmam/truth", "/mmam/other"])


def test_steps_by_running_maximum_keep_late_samples_in_their_arrival_step():
    items = [
        item("/accel", 0, 10), item("/lvdt", 0, 11),
        item("/accel", 2, 20), item("/vision", 1, 21),  # late vision (exposed at 1) arrives in step 2
        item("/accel", 4, 30),
        item("/accel", 4, 31),  # equal stamp, consecutive: same step
    ]
    steps = build_steps(items)
    assert [s.stamp_ns for s in steps] == [0, 2, 4]
    assert [[i.topic for i in s.items] for s in steps] == [["/accel", "/lvdt"], ["/accel", "/vision"], ["/accel", "/accel"]]
    assert [s.record_ns for s in steps] == [10, 20, 30]
    assert all(s.needs_ack for s in steps)
    only_vision = build_steps(items, trigger_topics=["vision"])
    assert [s.needs_ack for s in only_vision] == [False, True, False]


def test_wall_schedule_original_timing_and_rate():
    steps = build_steps([item("/a", k, 1_000 + 2_000_000 * k) for k in range(5)])
    assert wall_schedule_ns(steps, 1.0) == [0, 2_000_000, 4_000_000, 6_000_000, 8_000_000]
    assert wall_schedule_ns(steps, 4.0) == [0, 500_000, 1_000_000, 1_500_000, 2_000_000]
    assert wall_schedule_ns(steps, 0.5) == [0, 4_000_000, 8_000_000, 12_000_000, 16_000_000]
    with pytest.raises(PlaybackError, match="rate: must be > 0"):
        wall_schedule_ns(steps, 0.0)
    playback = WallPlayback(steps, rate=2.0)
    assert playback.due(10**12) == []  # not started
    playback.start(1_000)
    assert [s.stamp_ns for s in playback.due(1_000)] == [0]
    assert playback.next_due_ns() == 1_000 + 1_000_000
    assert playback.due(1_000 + 999_999) == []
    assert [s.stamp_ns for s in playback.due(1_000 + 3_000_000)] == [1, 2, 3]
    assert not playback.done
    assert [s.stamp_ns for s in playback.due(10**9)] == [4]
    assert playback.done and playback.next_due_ns() is None


def test_lockstep_state_machine():
    steps = build_steps([item("/a", 2 * k, k) for k in range(3)])
    machine = LockstepPlayback(steps, timeout_s=1.0)
    assert machine.state == LockstepPlayback.READY
    first = machine.take_step(now_ns=0)
    assert first.stamp_ns == 0 and machine.state == LockstepPlayback.WAITING
    assert machine.take_step(now_ns=0) is None  # no second step before the ack
    assert not machine.on_ack(-1)  # an older stamp does not acknowledge
    assert machine.on_ack(0) and machine.state == LockstepPlayback.READY
    assert machine.take_step(now_ns=5).stamp_ns == 2
    assert not machine.on_ack(1)
    assert not machine.poll(now_ns=5 + 999_999_999)
    assert machine.poll(now_ns=5 + 1_000_000_000) and machine.timeouts == 1
    assert machine.take_step(now_ns=2_000_000_000).stamp_ns == 4
    assert machine.on_ack(7)  # a newer stamp acknowledges too
    assert machine.done and machine.acks == 2
    with pytest.raises(PlaybackError, match="lockstep_timeout: must be > 0"):
        LockstepPlayback(steps, timeout_s=0)


def test_lockstep_steps_without_trigger_need_no_ack():
    steps = build_steps([item("/clockish", 0, 0), item("/a", 2, 1)], trigger_topics=["/a"])
    machine = LockstepPlayback(steps)
    assert machine.take_step(0).stamp_ns == 0 and machine.state == LockstepPlayback.READY
    assert machine.take_step(0).stamp_ns == 2 and machine.state == LockstepPlayback.WAITING
