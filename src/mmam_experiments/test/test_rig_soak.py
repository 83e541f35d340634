"""rig_soak's checks on given figures (no run), and its reading of a frame log's clock."""

import pytest

from mmam_bridge.emulator_core import EmulatorConfig, RigEmulatorCore
from mmam_bridge.frame_log import DEVICE_TO_HOST, FrameLogWriter
from mmam_bridge.protocol import encode
from mmam_common.rig.params import load_rig_parameters
from mmam_experiments.checks.rig_soak import (
    OFFSET_RANGE_BOUND_MS,
    RSS_GROWTH_BOUND_MB,
    WARM_UP_S,
    clock_track,
    descendants,
    soak_checks,
)

START_NS = 1_700_000_000_000_000_000


def _results(**counts):
    check = {"duplicate": [0, 0], "late": [5, 5], "corrupt_dropped": [3, 4], "lost": [10, 12], "unseen": 2}
    check.update(counts)
    return {"counts_check": check, "failed": False, "failure": None, "emulator": {"sensor_held_at_end": 0}}


def _clock(offsets):
    return {"offset_ms": offsets, "longest_sensor_gap_ms": 4.0}


def test_the_checks_pass_within_their_bounds_and_name_each_failure():
    samples = {7: ("loop_host", [(10.0, 100.0), (WARM_UP_S, 110.0), (1800.0, 110.0 + RSS_GROWTH_BOUND_MB - 1)])}
    flat = _clock([(30.0, 5.0), (WARM_UP_S, 0.2), (1800.0, 0.2 + OFFSET_RANGE_BOUND_MS / 2)])
    figures, failures = soak_checks(_results(), samples, flat)
    assert failures == [] and figures["memory"]["loop_host[7]"]["growth_mb"] == RSS_GROWTH_BOUND_MB - 1
    samples[7][1].append((1810.0, 110.0 + RSS_GROWTH_BOUND_MB))
    drift = _clock([(WARM_UP_S, 0.0), (1800.0, OFFSET_RANGE_BOUND_MS)])
    bad = _results(lost=[10, 13], late=[6, 5])
    bad["failed"], bad["failure"] = True, "the bridge ended device_lost"
    _, failures = soak_checks(bad, samples, drift)
    assert any(f.startswith("memory: loop_host (pid 7) grew 20.0 MB after the warm-up") for f in failures)
    assert any(f.startswith("clock: the offset moved 1.000 ms") for f in failures)
    assert any(f.startswith("disarmed: the bridge ended device_lost (longest gap") for f in failures)
    assert any("counted 10 lost against 13 injected" in f for f in failures)
    assert any("counted 6 late against 5 injected" in f for f in failures)  # more than injected: never allowed


def test_clock_track_follows_the_offset_and_finds_the_longest_gap(tmp_path):
    device = RigEmulatorCore(load_rig_parameters(), EmulatorConfig())
    log = FrameLogWriter(tmp_path / "frames.log")
    for k in range(600):
        frame, _, _ = device.tick()
        gap = 30_000_000 if k == 400 else 0  # one frame 30 ms late
        log.write(DEVICE_TO_HOST, START_NS + frame.device_time_ns + 300_000 + gap, encode(frame), ("127.0.0.1", 1))
    log.write(DEVICE_TO_HOST, START_NS, b"not a frame", ("127.0.0.1", 9))
    log.close()
    track = clock_track(tmp_path / "frames.log", every_s=0.2)
    assert abs(track["longest_sensor_gap_ms"] - 32.0) < 1e-6
    assert [round(t, 3) for t, _ in track["offset_ms"]][:3] == [0.0, 0.2, 0.4]
    assert all(abs(o - (START_NS + 300_000) * 1e-6) < 0.01 for _, o in track["offset_ms"])


@pytest.mark.graph
def test_descendants_finds_a_child_with_its_memory():
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "import time; print('up', flush=True); time.sleep(30)"],
                             stdout=subprocess.PIPE, text=True)
    try:
        import os
        assert child.stdout is not None and child.stdout.readline() == "up\n"  # the interpreter is loaded
        found = {pid: (name, rss) for pid, name, rss in descendants(os.getpid())}
        assert child.pid in found and found[child.pid][1] > 1.0  # a Python interpreter: several MB
    finally:
        child.kill()
        child.wait()
