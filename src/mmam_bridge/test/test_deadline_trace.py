"""The emulator's deadline trace: each miss put down to one cause, in bounded memory."""

import hashlib
import heapq

from mmam_bridge.emulator_core import EmulatorConfig, RigEmulatorCore
from mmam_bridge.rig_emulator import DEVICE_LATE_NS, DeadlineTrace, LatencyHistogram, _Emulator, build_parser
from mmam_common.rig.params import load_rig_parameters
from mmam_testing.ports import free_udp_ports

PERIOD = 2_000_000


def _run(trace: DeadlineTrace, frames: int, late: dict[int, int], unanswered: set[int],
         answered_after: set[int]) -> None:
    """Frame k is due at k T and leaves ``late.get(k, 0.3 ms)`` after it; the host answers it
    0.5 ms later unless k is ``unanswered``, or after the next tick for ``answered_after``."""
    for k in range(frames):
        if k > 0 and (k - 1 in unanswered or k - 1 in answered_after or late.get(k - 1, 0) >= DEVICE_LATE_NS):
            trace.missed_tick(k - 1)
            if k - 1 in answered_after:
                trace.answered(k - 1, k * PERIOD + 100_000)
        sent = k * PERIOD + late.get(k, 300_000)
        trace.sent(k, k * PERIOD, sent)
        if k not in unanswered and k not in answered_after and late.get(k, 0) < DEVICE_LATE_NS:
            trace.answered(k, sent + 500_000)


def test_each_miss_has_one_cause_and_the_ticks_after_the_host_stopped_are_not_counted():
    trace = DeadlineTrace(keep=8)
    late = {5: DEVICE_LATE_NS + 200_000, 40: DEVICE_LATE_NS}
    _run(trace, 100, late, unanswered={20, 21} | set(range(90, 100)), answered_after={30, 31, 32})
    report = trace.report()
    # frames 90..99: the host had stopped (nothing after 89 answered): not its misses
    assert report["misses_by_cause"] == {"device_late": 2, "answered_late": 3, "never_answered": 2}
    assert report["first_missed_seqs"] == [5, 20, 21, 30, 31, 32, 40]
    assert report["latest_frame"] == {"seq": 5, "send_late_ms": (DEVICE_LATE_NS + 200_000) * 1e-6}
    assert len(trace.frames) <= 8 and len(trace.missed) <= 8


def test_histogram_quantiles_are_bin_edges_and_the_last_bin_holds_the_tail():
    h = LatencyHistogram()
    assert h.report() is None
    for value in [5_000] * 98 + [250_000, 10**12]:
        h.add(value)
    assert h.quantile_ms(0.5) == 0.01
    assert h.quantile_ms(0.99) == 0.26
    assert h.report() == {"p50": 0.01, "p99": 0.26, "max": 1e6}
    assert h.counts[-1] == 1


def test_frames_lost_on_the_way_leave_no_entry_behind():
    # Every 7th frame is never sent (lost in the injector): nothing waits for it to be traced.
    trace = DeadlineTrace(keep=8)
    for k in range(2000):
        if k % 7:
            trace.sent(k, k * PERIOD, k * PERIOD + 300_000)
        if k % 5 == 0:
            trace.missed_tick(k)
    assert len(trace.frames) <= 8 and len(trace.missed) <= 8


def test_each_frame_the_injector_sends_is_traced_once_on_its_own_first_copy():
    # Reordering holds a frame back and sends it after the next intact one: its trace must follow
    # it there, not stay with the frame it leaves behind, nor be lost.
    device, host, camera, control, camera_source = free_udp_ports(5)
    args = build_parser().parse_args(["--device-port", str(device), "--host-port", str(host), "--camera-port",
                                      str(camera), "--control-port", str(control), "--camera-source-port",
                                      str(camera_source), "--loss", "0.05", "--corrupt", "0.05", "--duplicate",
                                      "0.1", "--reorder", "0.3", "--fault-seed", "7"])
    emulator = _Emulator(args, RigEmulatorCore(load_rig_parameters(), EmulatorConfig()))
    try:
        # Datagrams far apart in bits, so that a corrupted copy (one bit flipped) names its frame.
        frames = {seq: hashlib.sha256(b"%d" % seq).digest() for seq in range(400)}
        for seq, data in frames.items():
            emulator._queue_sensor(data, seq, seq * PERIOD)
        items = [heapq.heappop(emulator._outbox) for _ in range(len(emulator._outbox))]
    finally:
        emulator.close()
    traced = [(trace[0], data) for _, _, data, _, trace in items if trace is not None]
    injected = emulator.sensor_faults.injected
    assert injected["reordered"] > 20 and injected["duplicated"] > 10 and injected["corrupted"] > 5
    for seq, data in traced:
        flipped = sum(bin(a ^ b).count("1") for a, b in zip(data, frames[seq]))
        assert flipped <= 1, f"frame {seq}'s trace went with another frame's datagram"
    seqs = [seq for seq, _ in traced]
    assert len(seqs) == len(set(seqs))
    # Every frame that left at least once is traced; a lost one, and the one still held, are not.
    sent = {seq for seq, data in frames.items() if any(
        sum(bin(a ^ b).count("1") for a, b in zip(d, data)) <= 1 for _, _, d, _, _ in items)}
    assert set(seqs) == sent
    assert len(sent) == 400 - injected["lost"] - emulator.sensor_faults.held
