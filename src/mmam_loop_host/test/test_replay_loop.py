"""replay_loop: an attacked frame log replayed through the cores, with and without the foreign
datagrams, gives the same commands (network trust: no single foreign datagram steers the loop)."""

import dataclasses

import numpy as np
import pytest
from replay import record, settings

from mmam_bridge.bridge_core import Peers
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, FrameLogWriter, read_frame_log
from mmam_bridge.protocol import Kind, SensorFrame, VisionFrame, decode, encode
from mmam_loop_host.loop_core import LoopCore
from mmam_loop_host.replay_loop import compare, logged_commands, main, replay_commands, settings_from_params

STRANGER = ("127.0.0.1", 40001)


def _attacked(clean, path, seed=0):
    """``clean``'s records with foreign datagrams after each device frame: a forged next frame
    (another stroke), a frame 2^31 ahead, random bytes, and a forged camera frame."""
    rng = np.random.default_rng(seed)
    log = FrameLogWriter(path)
    injected = 0
    for r in read_frame_log(clean):
        log.write(r.direction, r.t_ns, r.data, r.source)
        if r.direction != DEVICE_TO_HOST:
            continue
        seq = decode(r.data, Kind.SENSOR).seq
        forged = [encode(SensorFrame((seq + 1) % 2**32, 0, 1.0, 3.0, 123, 0)),
                  encode(SensorFrame((seq + 2**31) % 2**32, 0, 0.0, 0.0, 0, 0)),
                  rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()]
        for data in forged:
            log.write(DEVICE_TO_HOST, r.t_ns + 1, data, STRANGER)
        log.write(CAMERA_TO_HOST, r.t_ns + 2, encode(VisionFrame(seq, 0, 900.0, 0.0, True)), STRANGER)
        injected += 4
    log.close()
    return injected


@pytest.mark.parametrize("mode", ["base", "mmam"])
def test_foreign_datagrams_change_no_command(tmp_path, mode):
    clean = record(tmp_path / "clean.log", mode, frames=300)
    injected = _attacked(clean, tmp_path / "attacked.log")
    s = settings(mode, auto_arm=True)
    report = compare(tmp_path / "attacked.log", s)
    assert report["same_commands"] and report["same_as_logged"]
    assert report["as_received"]["foreign"] == injected
    assert report["without_foreign"]["datagrams"] == report["as_received"]["datagrams"] - injected
    assert replay_commands(clean, s).commands == logged_commands(clean)
    assert report["as_received"]["digest"] == replay_commands(clean, s).digest


def test_without_pinned_peers_the_same_strangers_do_change_the_commands(tmp_path):
    """The negative control: the check above can fail. Unpinned, the forged frames are taken."""
    clean = record(tmp_path / "clean.log", "mmam", frames=300)
    _attacked(clean, tmp_path / "attacked.log")
    s = settings("mmam", auto_arm=True)
    open_door = dataclasses.replace(s, bridge=dataclasses.replace(s.bridge, peers=Peers()))
    assert replay_commands(tmp_path / "attacked.log", open_door).commands != logged_commands(clean)


def test_the_tool_refuses_what_it_cannot_read(tmp_path, capsys):
    params = tmp_path / "params.yaml"
    params.write_text("recorder:\n  ros__parameters: {}\n", encoding="utf-8")
    assert main([str(tmp_path / "none.log"), "--params", str(params)]) == 2
    assert "is not a file" in capsys.readouterr().err
    (tmp_path / "x.log").write_bytes(b"MMAMFLG2")
    assert main([str(tmp_path / "x.log"), "--params", str(params)]) == 2
    assert "no 'loop_host: ros__parameters:' section" in capsys.readouterr().err
    with pytest.raises(Exception, match="no 'loop_host"):
        settings_from_params(params)


def test_a_strangers_datagrams_in_a_device_silence_do_not_decide_when_it_is_lost(tmp_path):
    """80 ms without device frames (past the bridge's 50 ms sensor timeout): the stranger's
    datagrams every millisecond of it must not run the bridge's timer, so the loss, its zero
    commands and the disarm come at the same datagram with or without them."""
    clean = record(tmp_path / "clean.log", "mmam", frames=300)
    records = list(read_frame_log(clean))
    device_times = [r.t_ns for r in records if r.direction == DEVICE_TO_HOST]
    silence = (device_times[150], device_times[190])
    log = FrameLogWriter(tmp_path / "silent_attacked.log")
    injected = 0
    for r in records:
        if r.direction == DEVICE_TO_HOST and silence[0] <= r.t_ns < silence[1]:
            continue
        if r.direction == DEVICE_TO_HOST and r.t_ns == silence[1]:
            for t in range(silence[0], silence[1], 1_000_000):
                log.write(DEVICE_TO_HOST, t, encode(SensorFrame(1, 0, 0.0, 0.0, 0, 0)), STRANGER)
                injected += 1
        log.write(r.direction, r.t_ns, r.data, r.source)
    log.close()
    s = settings("mmam", auto_arm=True, sensor_timeout_s=0.05)  # the rig's timeout (the recording's is 1 s)
    report = compare(tmp_path / "silent_attacked.log", s)
    assert report["as_received"]["foreign"] == injected == 80
    assert report["same_commands"]
    lost = LoopCore(s)
    for r in read_frame_log(tmp_path / "silent_attacked.log"):
        if r.direction == DEVICE_TO_HOST and r.source != STRANGER:
            lost.on_datagram("device", r.data, r.t_ns, r.t_ns, r.source)
    assert lost.bridge.counts["device_lost"] == 1  # the silence did pass the timeout
