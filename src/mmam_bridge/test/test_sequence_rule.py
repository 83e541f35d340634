"""The sequence rule: no single frame, and no stream injected beside a live device, moves the
stream; a device that restarts is followed (docs/hardware_protocol.md, "Sequence rule")."""

import pytest

from mmam_bridge.errors import BridgeError
from mmam_bridge.sequence import JUMP_FRAMES, QUIET_PERIODS, RESYNC_FRAMES, SequenceTracker

T = 2_000_000  # the sensor period [ns]


def _live(tracker, first, n, t0=0):
    """``n`` in-order device frames from ``first``, one per period from ``t0``; their arrivals."""
    return [tracker.on_frame(first + i, t0 + i * T) for i in range(n)]


def test_one_frame_far_ahead_is_held_and_the_device_goes_on():
    t = SequenceTracker()
    _live(t, 0, 10)
    assert t.on_frame(2**31 + 9, 10 * T).kind == "candidate"
    arrivals = _live(t, 10, 100, 10 * T)
    assert all(a.kind == "new" and a.gap == 0 for a in arrivals)
    assert t.highest == 109 and t.counts.lost == 0 and t.counts.candidate == 1 and t.counts.restarts == 0


def test_a_jump_inside_the_window_is_a_gap_and_one_beyond_is_a_candidate():
    t = SequenceTracker()
    t.on_frame(0, 0)
    arrival = t.on_frame(JUMP_FRAMES, T)
    assert (arrival.kind, arrival.gap) == ("new", JUMP_FRAMES - 1)
    assert t.on_frame(2 * JUMP_FRAMES + 1, 2 * T).kind == "candidate"


def test_a_far_behind_frame_is_a_candidate_not_a_late_one():
    t = SequenceTracker(window=64)
    _live(t, 1000, 5)
    assert t.on_frame(10, 5 * T).kind == "candidate"
    assert t.counts.late == 0 and t.counts.stale == 0


def test_a_stream_injected_beside_a_live_device_never_moves_it():
    # The forger sends consistent frames at 5 kHz (10 per device period) from 2^31 on.
    t = SequenceTracker()
    forged = 2**31
    for k in range(500):
        assert t.on_frame(k, k * T).kind == "new"
        for j in range(10):
            assert t.on_frame(forged, k * T + (j + 1) * T // 11).kind == "candidate"
            forged += 1
    assert t.highest == 499 and t.counts.restarts == 0 and t.counts.lost == 0


def test_a_restarted_count_is_followed_after_the_resync_frames():
    t = SequenceTracker()
    _live(t, 0, 5000)
    quiet_start = 5000 * T + QUIET_PERIODS * T  # the device was quiet while it restarted
    arrivals = _live(t, 1, RESYNC_FRAMES + 2, quiet_start)
    kinds = [a.kind for a in arrivals]
    assert kinds == ["candidate"] * (RESYNC_FRAMES - 1) + ["new"] * 3
    assert arrivals[RESYNC_FRAMES - 1].restart and not arrivals[RESYNC_FRAMES].restart
    assert t.highest == RESYNC_FRAMES + 2 and t.counts.restarts == 1


def test_a_chain_broken_by_the_current_stream_starts_again():
    t = SequenceTracker(quiet_ns=0)  # quiet always: only the chain length counts
    _live(t, 0, 10)
    for i in range(RESYNC_FRAMES - 1):
        assert t.on_frame(10_000 + i, None).kind == "candidate"
    assert t.on_frame(10, None).kind == "new"  # the current stream breaks the chain
    assert t.on_frame(10_000 + RESYNC_FRAMES, None).kind == "candidate"
    assert t.counts.restarts == 0


def test_without_arrival_times_nothing_moves_the_stream():
    t = SequenceTracker()
    t.on_frame(0)
    assert all(t.on_frame(10_000 + i).kind == "candidate" for i in range(3 * RESYNC_FRAMES))


def test_a_new_boot_number_moves_over_at_once_and_an_old_one_is_a_replay():
    t = SequenceTracker()
    _live_boot = [t.on_frame(k, k * T, boot=111) for k in range(100)]
    assert all(a.kind == "new" for a in _live_boot)
    # A new boot beside the live device: held.
    assert t.on_frame(1, 100 * T, boot=222).kind == "candidate"
    assert t.on_frame(100, 100 * T + 1, boot=111).kind == "new"
    # The device reboots (quiet meanwhile): its first frame of boot 222 moves the stream.
    reboot = 101 * T + QUIET_PERIODS * T
    arrival = t.on_frame(1, reboot, boot=222)
    assert arrival.kind == "new" and arrival.restart and t.boot == 222
    # Frames of boot 111 recorded earlier and replayed: never taken, even when 222 is quiet.
    later = reboot + 10 * QUIET_PERIODS * T
    assert [t.on_frame(k, later + k, boot=111).kind for k in range(100, 120)] == ["replayed"] * 20
    assert t.counts.replayed == 20 and t.counts.restarts == 1 and t.boot == 222


def test_bad_parameters_are_refused():
    with pytest.raises(BridgeError, match="jump"):
        SequenceTracker(window=16, jump=16)
    with pytest.raises(BridgeError, match="resync"):
        SequenceTracker(resync=0)
    with pytest.raises(BridgeError, match="quiet_ns"):
        SequenceTracker(quiet_ns=-1)
    with pytest.raises(BridgeError, match="boot"):
        SequenceTracker().on_frame(1, 0, boot=-5)
