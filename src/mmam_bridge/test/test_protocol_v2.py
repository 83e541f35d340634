"""Version-2 frames: the boot number and the keyed MAC, the key file, v1 where configured,
the serial line still carrying them, and the bridge and device cores speaking them."""

import os

import numpy as np
import pytest

from mmam_bridge.bridge_core import BridgeCore
from mmam_bridge.calibration import Calibration
from mmam_bridge.emulator_core import RigEmulatorCore
from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import (
    SERIAL_BAUD,
    TAG_BYTES,
    CommandFrame,
    Drop,
    DropReason,
    FrameKey,
    Kind,
    SensorFrame,
    StreamDeframer,
    VisionFrame,
    decode,
    encode,
    frame_length,
    load_key,
    required_baud,
)
from mmam_common.rig.params import load_rig_parameters
from mmam_common.rig.validation import ParameterError

KEY = FrameKey(bytes(range(32)))
T = 2_000_000


def _frames(boot=0xDEADBEEF):
    return [SensorFrame(7, 123_456_789, 0.25, -1.5, -42, 0b1010, boot),
            CommandFrame(8, 7, 1.5, -2.0, 1, boot),
            VisionFrame(9, 987_654_321, 320.5, 240.0, True, boot)]


def test_lengths_and_the_serial_line():
    assert frame_length(Kind.SENSOR, 2) == 4 + 4 + 28 + TAG_BYTES == 44
    assert frame_length(Kind.COMMAND, 2) == 4 + 4 + 20 + TAG_BYTES == 36
    assert frame_length(Kind.VISION, 2) == 4 + 4 + 24 + TAG_BYTES == 40
    # The documented line still carries version 2 with the margin of 2.
    assert required_baud(version=2) == 2 * 10 * 44 / 0.002 <= SERIAL_BAUD
    with pytest.raises(BridgeError, match="version"):
        frame_length(Kind.SENSOR, 3)


def test_round_trip_keeps_the_boot_number():
    for frame in _frames():
        data = encode(frame, KEY)
        assert data[2] == 2 and len(data) == frame_length(frame.kind, 2)
        assert decode(data, frame.kind, KEY) == frame


def test_a_version_2_frame_needs_a_boot_number():
    with pytest.raises(BridgeError, match="boot"):
        encode(SensorFrame(1, 0, 0.0, 0.0, 0), KEY)


def test_another_key_and_every_single_bit_flip_are_dropped():
    other = FrameKey(bytes(range(1, 33)))
    for frame in _frames():
        data = encode(frame, KEY)
        assert decode(data, None, other).reason is DropReason.BAD_MAC
        for bit in range(8 * len(data)):
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            assert isinstance(decode(bytes(flipped), None, KEY), Drop)


def test_random_tags_never_pass():
    rng = np.random.default_rng(5)
    body = encode(_frames()[0], KEY)[:-TAG_BYTES]
    for _ in range(20_000):
        forged = body + rng.integers(0, 256, TAG_BYTES, dtype=np.uint8).tobytes()
        assert decode(forged, Kind.SENSOR, KEY).reason is DropReason.BAD_MAC


def test_version_1_only_where_configured_and_version_2_only_with_a_key():
    plain = encode(SensorFrame(1, 0, 0.0, 0.0, 0))
    assert decode(plain, Kind.SENSOR, KEY).reason is DropReason.UNAUTHENTICATED
    assert decode(plain, Kind.SENSOR, FrameKey(bytes(range(32)), accept_v1=True)) == SensorFrame(1, 0, 0.0, 0.0, 0)
    assert decode(encode(_frames()[0], KEY), Kind.SENSOR).reason is DropReason.NO_KEY


def test_the_key_is_never_printed():
    assert "00010203" not in repr(KEY) and "32 bytes" in repr(KEY)
    with pytest.raises(BridgeError, match="key"):
        FrameKey(b"short")


def test_the_deframer_finds_version_2_frames_among_junk():
    rng = np.random.default_rng(3)
    frames = [f for _ in range(20) for f in _frames()]
    stream = b"".join(rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8).tobytes() + encode(f, KEY)
                      for f in frames)
    deframer = StreamDeframer(key=KEY)
    found = [f for i in range(0, len(stream), 17) for f in deframer.feed(stream[i:i + 17])]
    assert found == frames


def _key_file(tmp_path, text, mode=0o600):
    path = tmp_path / "frame.key"
    path.write_text(text)
    os.chmod(path, mode)
    return path


def test_load_key_reads_a_private_hex_file(tmp_path):
    assert load_key(_key_file(tmp_path, bytes(range(32)).hex() + "\n")) == bytes(range(32))


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o644])
def test_a_key_file_open_to_group_or_others_is_refused(tmp_path, mode):
    with pytest.raises(ParameterError, match="open to group or others.*chmod 600"):
        load_key(_key_file(tmp_path, bytes(range(32)).hex(), mode))


@pytest.mark.parametrize("text, match", [("zz" * 16, "hexadecimal"), ("ab" * 8, "holds 8 bytes"),
                                         ("ab" * 40, "holds 40 bytes")])
def test_a_key_file_without_a_key_is_refused(tmp_path, text, match):
    with pytest.raises(ParameterError, match=match):
        load_key(_key_file(tmp_path, text))


def test_a_missing_key_file_or_a_directory_is_refused(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_key(tmp_path / "absent.key")
    with pytest.raises(ParameterError, match="not a regular file"):
        load_key(tmp_path)


CAL = Calibration(accel_volts_per_mps2=0.0102, accel_bias_v=0.0, lvdt_volts_per_m=1000.0, lvdt_zero_v=0.0,
                  encoder_counts_per_rev=2000, encoder_home_counts=1000, camera_px_per_m=2000.0, camera_u0_px=320.0)


def test_bridge_and_device_speak_version_2_and_a_replayed_boot_is_never_taken():
    rig = load_rig_parameters()
    device = RigEmulatorCore(rig, boot=1111)
    bridge = BridgeCore(CAL, key=KEY)
    recorded = []
    for k in range(50):
        frame, _, _ = device.tick()
        data = encode(frame, KEY)
        recorded.append(data)
        assert bridge.on_sensor_datagram(data, (k + 1) * T) is not None
        command = decode(bridge.on_tick((k + 1) * T + 1) or bridge.estop((k + 1) * T + 1, held=False), Kind.COMMAND, KEY)
        assert isinstance(command, CommandFrame) and command.boot == 1111
        assert device.on_command(command, (k + 1) * T + 2)
    # The device reboots with a new boot number; commands for the old boot are ignored there.
    rebooted = RigEmulatorCore(rig, boot=2222)
    assert not rebooted.on_command(CommandFrame(1, 1, 0.0, 0.0, 0, 1111), 0)
    assert rebooted.rejected_wrong_boot == 1
    start = 60 * T
    frame, _, _ = rebooted.tick()
    assert bridge.on_sensor_datagram(encode(frame, KEY), start) is not None
    assert bridge.sensor_seq.boot == 2222 and bridge.sensor_seq.counts.restarts == 1
    # Authentic frames of the earlier boot, replayed: counted, never published.
    assert all(bridge.on_sensor_datagram(data, start + T + i) is None for i, data in enumerate(recorded))
    assert bridge.report()["sensor_frames"]["replayed"] == len(recorded)
    # A version-1 frame is not taken by a bridge with a key.
    assert bridge.on_sensor_datagram(encode(SensorFrame(2, 0, 0.0, 0.0, 0)), start + 2 * T) is None
    assert bridge.report()["sensor_drops"]["unauthenticated"] == 1
