"""The calibration tool: offsets of the emulated device found from the rig at rest, within the
standard errors it reports (5 standard errors: a false failure has probability < 1e-6)."""

import math

import pytest

from mmam_bridge.calibrate import calibrate, capture_from_datagrams, main
from mmam_bridge.calibration import Calibration, load_calibration
from mmam_bridge.emulator_core import DeviceConstants, EmulatorConfig, RigEmulatorCore
from mmam_bridge.errors import BridgeError
from mmam_bridge.frame_log import CAMERA_TO_HOST, DEVICE_TO_HOST, FrameLogWriter
from mmam_bridge.protocol import SensorFrame, encode
from mmam_common.rig.params import load_rig_parameters

RIG = load_rig_parameters()
DEVICE = DeviceConstants()
NOMINAL = Calibration(DEVICE.accel_v_per_mps2, 0.0, DEVICE.lvdt_v_per_m, 0.0, DEVICE.encoder_counts_per_rev, 0,
                      1900.0, 300.0)  # sensitivities right, offsets and camera unknown


def _rest(seconds=2.0, slide=0.0, seed=1):
    core = RigEmulatorCore(RIG, EmulatorConfig(initial_slide_m=slide, seeds=(seed, seed + 1, seed + 2)))
    out = []
    for _ in range(int(seconds / 0.002)):
        frame, vision, _ = core.tick()
        out.append(("device", encode(frame)))
        out += [("camera", encode(v)) for v in vision]
    return out


def test_offsets_and_camera_scale_from_two_rest_positions():
    home = capture_from_datagrams(_rest())
    second = capture_from_datagrams(_rest(slide=0.05, seed=5))
    cal, notes = calibrate(home, NOMINAL, RIG.meters_per_motor_rad, second)
    assert abs(cal.accel_bias_v - DEVICE.accel_bias_v) < 5 * home.accel_se_v
    assert abs(cal.lvdt_zero_v - DEVICE.lvdt_zero_v) < 5 * home.lvdt_se_v
    assert cal.encoder_home_counts == DEVICE.encoder_home_counts
    assert abs(cal.camera_u0_px - DEVICE.camera_u0_px) < 5 * home.u_se_px
    # Scale: the two column means' errors over the encoder's travel, plus one count of quantisation.
    count_m = 2 * math.pi / DEVICE.encoder_counts_per_rev * RIG.meters_per_motor_rad
    bound = 5 * math.hypot(home.u_se_px, second.u_se_px) / 0.05 + DEVICE.camera_px_per_m * 2 * count_m / 0.05
    assert abs(cal.camera_px_per_m - DEVICE.camera_px_per_m) < bound
    assert cal.accel_volts_per_mps2 == NOMINAL.accel_volts_per_mps2
    assert any("camera scale" in n for n in notes)


def test_a_moving_rig_or_no_device_is_refused():
    moving = [("device", encode(SensorFrame(k, k, 0.0, 0.0, k // 10, 0))) for k in range(200)]
    with pytest.raises(BridgeError, match="the encoder moved"):
        capture_from_datagrams(moving)
    with pytest.raises(BridgeError, match="0 sensor frames"):
        capture_from_datagrams([("device", b"junk")])
    home = capture_from_datagrams(_rest(0.5))
    with pytest.raises(BridgeError, match="move it at least 10 mm"):
        calibrate(home, NOMINAL, RIG.meters_per_motor_rad, home)


def test_the_tool_writes_the_yaml_from_frame_logs(tmp_path, capsys, usage_error):
    paths = []
    for name, slide in (("home", 0.0), ("second", 0.03)):
        writer = FrameLogWriter(tmp_path / f"{name}.log")
        for channel, data in _rest(1.0, slide):
            writer.write(DEVICE_TO_HOST if channel == "device" else CAMERA_TO_HOST, 0, data)
        writer.close()
        paths.append(str(writer.path))
    out = tmp_path / "cal.yaml"
    assert main(["--out", str(out), "--log", paths[0], "--second-log", paths[1]]) == 0
    cal = load_calibration(out)
    assert cal.encoder_home_counts == DEVICE.encoder_home_counts
    assert cal.camera_px_per_m == pytest.approx(DEVICE.camera_px_per_m, rel=0.01)
    assert out.read_text().startswith("# Written by `calibrate`")
    assert "give exactly one of --log or --listen" in usage_error(main, ["--out", str(out)])


def test_a_strangers_frames_do_not_set_the_offsets(tmp_path):
    """Pinned peers: frames from another port (another encoder count and offsets) are ignored,
    in a live capture as in a frame log; without a sender (a serial line's log) nothing is checked."""
    from mmam_bridge.bridge_core import Peers

    device, camera, stranger = ("127.0.0.1", 47100), ("127.0.0.1", 47104), ("127.0.0.1", 40001)
    forged = [("device", encode(SensorFrame(k, k * 2_000_000, 4.0, 1.0, 777, 0)), stranger) for k in range(1, 200)]
    honest = [(channel, data, device if channel == "device" else camera) for channel, data in _rest(1.0)]
    mixed = [d for pair in zip(honest, forged) for d in pair] + honest[len(forged):]
    peers = Peers(device, camera)
    assert capture_from_datagrams(mixed, peers) == capture_from_datagrams(honest, peers)
    with pytest.raises(BridgeError, match="the encoder moved"):
        capture_from_datagrams(mixed)  # unpinned, the stranger's counts get in
    writer = FrameLogWriter(tmp_path / "mixed.log")
    for channel, data, source in mixed:
        writer.write(DEVICE_TO_HOST if channel == "device" else CAMERA_TO_HOST, 0, data, source)
    writer.close()
    out = tmp_path / "cal.yaml"
    assert main(["--out", str(out), "--log", str(writer.path)]) == 0
    assert load_calibration(out).encoder_home_counts == DEVICE.encoder_home_counts
    assert main(["--out", str(out), "--log", str(writer.path), "--device-source-port", "40001"]) == 0
    assert load_calibration(out).encoder_home_counts == 777  # the pinned port decides whose frames count
