"""Sequence counts (lost / late / duplicate) and the fault injector's counts matching them."""

import numpy as np
import pytest

from mmam_bridge.errors import BridgeError
from mmam_bridge.faults import FaultConfig, FaultInjector
from mmam_bridge.protocol import Drop, DropCounts, Kind, SensorFrame, decode, encode
from mmam_bridge.sequence import SequenceTracker


def test_in_order_stream_has_nothing_to_count():
    t = SequenceTracker()
    for s in range(100):
        assert t.on_frame(s).kind == "new"
    assert t.counts.as_dict() == {"received": 100, "lost": 0, "late": 0, "duplicate": 0, "stale": 0,
                                  "candidate": 0, "replayed": 0, "restarts": 0}


def test_gap_is_lost_until_the_frame_comes_late():
    t = SequenceTracker()
    for s in (0, 1, 4):
        t.on_frame(s)
    assert t.counts.lost == 2
    assert t.on_frame(2).kind == "late"
    assert (t.counts.lost, t.counts.late) == (1, 1)
    assert t.on_frame(2).kind == "duplicate"
    assert t.on_frame(4).kind == "duplicate"
    assert t.counts.duplicate == 2 and t.counts.lost == 1


def test_wrap_around_is_not_a_gap():
    t = SequenceTracker()
    for s in (2**32 - 2, 2**32 - 1, 0, 1):
        assert t.on_frame(s).kind == "new"
    assert t.counts.lost == 0
    t.on_frame(3)
    assert t.counts.lost == 1


def test_bad_sequence_numbers_are_refused():
    with pytest.raises(BridgeError, match="seq"):
        SequenceTracker().on_frame(-1)
    with pytest.raises(BridgeError, match="window"):
        SequenceTracker(window=0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_receiver_counts_equal_the_injected_faults(seed):
    config = FaultConfig(loss=0.05, corrupt=0.01, duplicate=0.02, reorder=0.02, jitter_s=0.002, seed=seed)
    injector = FaultInjector(config)
    sent = []
    n = 5000
    for k in range(n):
        sent += injector.push(encode(SensorFrame(k, k * 2_000_000, 0.0, 0.0, 0)), k * 2_000_000)
    times = [t for t, _ in sent]
    assert times == sorted(times)  # jitter never reorders
    tracker, drops = SequenceTracker(), DropCounts()
    for _, data in sent:
        result = decode(data, Kind.SENSOR)
        if isinstance(result, Drop):
            drops.add(result)
        else:
            tracker.on_frame(result.seq)
    inj = injector.injected
    assert inj["lost"] > 0 and inj["corrupted"] > 0 and inj["duplicated"] > 0 and inj["reordered"] > 0
    # Frames after the last one received cannot be known lost; a frame still held (reordered)
    # at the end was never sent. The last frame is received unless it was faulted.
    held = injector.held
    tail = n - 1 - tracker.highest
    assert drops.total == inj["corrupted"] and drops.by_reason["bad_crc"] > 0.8 * inj["corrupted"]
    assert tracker.counts.duplicate == inj["duplicated"]
    assert tracker.counts.late == inj["reordered"] - held
    assert tracker.counts.lost + tail == inj["lost"] + inj["corrupted"] + held
    assert tracker.counts.received == n - inj["lost"] - inj["corrupted"] - held


def test_fault_config_is_checked():
    with pytest.raises(BridgeError, match="loss: expected a probability"):
        FaultConfig(loss=1.0)
    with pytest.raises(BridgeError, match="must be < 1"):
        FaultConfig(loss=0.5, corrupt=0.5)
    with pytest.raises(BridgeError, match="jitter_s"):
        FaultConfig(jitter_s=-1)


def test_no_faults_pass_every_frame_unchanged():
    injector = FaultInjector(FaultConfig())
    out = [injector.push(bytes([k]), k) for k in range(10)]
    assert out == [[(k, bytes([k]))] for k in range(10)]
    assert np.all([injector.injected[key] == 0 for key in ("lost", "corrupted", "duplicated", "reordered")])
