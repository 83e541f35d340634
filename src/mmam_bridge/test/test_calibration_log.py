"""Calibration YAML and the raw frame log with its replay."""

import math

import pytest

from mmam_bridge.bridge_core import BridgeCore
from mmam_bridge.calibration import Calibration, load_calibration, save_calibration
from mmam_bridge.errors import BridgeError
from mmam_bridge.faults import FaultConfig, FaultInjector
from mmam_bridge.frame_log import (
    CAMERA_TO_HOST,
    DEVICE_TO_HOST,
    HOST_TO_DEVICE,
    FrameLogWriter,
    LogSummary,
    read_frame_log,
    replay_into_core,
)
from mmam_bridge.node_params import default_calibration_file
from mmam_bridge.protocol import SensorFrame, VisionFrame, encode
from mmam_bridge.replay_frames import main


def test_calibration_round_trip_and_the_shipped_file(tmp_path):
    cal = Calibration(0.01, 0.2, 900.0, -0.1, 4096, 17, 1500.0, 300.5)
    path = save_calibration(tmp_path / "c.yaml", cal, "written by a test")
    assert path.read_text().startswith("# written by a test\n")
    assert load_calibration(path) == cal
    assert load_calibration(default_calibration_file()).encoder_home_counts == 1000


@pytest.mark.parametrize(("text", "match"), [
    ("accel: {volts_per_mps2: 0.01}\n", "accel.bias_v is missing"),
    ("[1, 2]\n", "expected a mapping"),
    ("a: b: c\n", "not YAML"),
])
def test_bad_calibration_files_are_clear_errors(tmp_path, text, match):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(BridgeError, match=match):
        load_calibration(path)


def test_calibration_values_are_checked(tmp_path):
    with pytest.raises(BridgeError, match="accel_volts_per_mps2: expected a finite non-zero"):
        Calibration(accel_volts_per_mps2=0.0)
    with pytest.raises(BridgeError, match="cannot|No such file"):
        load_calibration(tmp_path / "missing.yaml")
    doc = Calibration().as_document()
    doc["lvdt"]["gain"] = 1
    from mmam_bridge.calibration import calibration_from_document
    with pytest.raises(BridgeError, match="unknown key lvdt.gain"):
        calibration_from_document(doc)


def _log(tmp_path, n=500):
    injector = FaultInjector(FaultConfig(loss=0.05, corrupt=0.02, duplicate=0.02, reorder=0.02, seed=4))
    writer = FrameLogWriter(tmp_path / "frames.log", flush_every=7)
    for k in range(1, n + 1):
        for t, data in injector.push(encode(SensorFrame(k, k * 2_000_000, 0.0, 0.0, 0)), k * 2_000_000 + 10):
            writer.write(DEVICE_TO_HOST, t, data)
        writer.write(HOST_TO_DEVICE, k * 2_000_000 + 20, b"command bytes")
        if k % 15 == 0:
            writer.write(CAMERA_TO_HOST, k * 2_000_000, encode(VisionFrame(k, k * 2_000_000, 320.0, 0.0, True)))
    writer.close()
    return writer.path


def test_frame_log_round_trip_and_replay_gives_the_live_counts(tmp_path):
    path = _log(tmp_path)
    records = list(read_frame_log(path))
    assert {r.direction for r in records} == {0, 1, 2}
    live = BridgeCore(Calibration())
    for r in records:
        if r.direction == DEVICE_TO_HOST:
            live.on_sensor_datagram(r.data, r.t_ns)
        elif r.direction == CAMERA_TO_HOST:
            live.on_vision_datagram(r.data, r.t_ns)
    replayed = replay_into_core(path)
    live_report = live.report()
    for key in ("sensor_frames", "sensor_drops", "vision_frames", "clock"):
        assert replayed[key] == live_report[key]
    assert replayed["sensor_frames"]["lost"] > 0 and replayed["sensor_drops"]["bad_crc"] > 0
    assert replayed["commands_logged"] == 500 and replayed["truncated"] is False


def test_a_log_cut_by_a_crash_reads_up_to_the_cut(tmp_path):
    path = _log(tmp_path, 50)
    data = path.read_bytes()
    path.write_bytes(data[:-5])
    summary = LogSummary()
    records = list(read_frame_log(path, summary))
    assert summary.truncated and len(records) == len(list(read_frame_log(tmp_path / "frames.log")))
    (tmp_path / "x.log").write_bytes(b"not a log")
    with pytest.raises(BridgeError, match="not a frame log"):
        list(read_frame_log(tmp_path / "x.log"))


def test_replay_tool_prints_the_counts_and_rejects_junk(tmp_path, capsys):
    path = _log(tmp_path, 100)
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    assert '"samples":' in out and math.isfinite(float(out.split('"samples": ')[1].split(",")[0]))
    (tmp_path / "x.log").write_bytes(b"junk")
    assert main([str(tmp_path / "x.log")]) == 2
    assert "not a frame log" in capsys.readouterr().err
