"""Frames: round trip, the CRC named, the fuzzed decoder, the stream deframer, the baud rate."""

import math
import struct
import zlib

import numpy as np
import pytest

from mmam_bridge.errors import BridgeError
from mmam_bridge.protocol import (
    BAUD_MARGIN,
    BITS_PER_BYTE,
    SERIAL_BAUD,
    CommandFrame,
    Drop,
    DropCounts,
    DropReason,
    Kind,
    SensorFrame,
    StreamDeframer,
    VisionFrame,
    decode,
    encode,
    frame_length,
    required_baud,
)


def _f32(x):
    return float(np.float32(x))


def _sensor(seq=7):
    return SensorFrame(seq, 123_456_789_012, 0.0031, -1.25, -42, 0b1010)


def _frames(rng, n):
    out = []
    for i in range(n):
        kind = i % 3
        if kind == 0:
            out.append(SensorFrame(i, int(rng.integers(-2**62, 2**62)), _f32(rng.normal()), _f32(rng.normal()),
                                   int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 16))))
        elif kind == 1:
            out.append(CommandFrame(i, int(rng.integers(0, 2**32)), _f32(rng.normal() * 5), _f32(rng.normal()), 1))
        else:
            out.append(VisionFrame(i, int(rng.integers(0, 2**62)), _f32(rng.normal() * 100), _f32(0.5), True))
    return out


def test_lengths_are_fixed_and_stated():
    # docs/hardware_protocol.md: 4 header + payload + 4 CRC.
    assert frame_length(Kind.SENSOR) == 4 + (4 + 8 + 4 + 4 + 4 + 2 + 2) + 4 == 36
    assert frame_length(Kind.COMMAND) == 4 + (4 + 4 + 4 + 4 + 2 + 2) + 4 == 28
    assert frame_length(Kind.VISION) == 4 + (4 + 8 + 4 + 4 + 1 + 1 + 2) + 4 == 32


def test_round_trip_of_every_kind():
    rng = np.random.default_rng(1)
    for frame in _frames(rng, 300):
        data = encode(frame)
        assert len(data) == frame_length(frame.kind)
        assert decode(data) == frame
        assert decode(data, frame.kind) == frame


def test_invalid_vision_frame_round_trips_with_nan_position():
    got = decode(encode(VisionFrame(3, 10, math.nan, math.nan, False)))
    assert isinstance(got, VisionFrame) and got.valid is False and math.isnan(got.u_px)


def test_the_crc_is_crc32_ieee_over_everything_before_it():
    assert zlib.crc32(b"123456789") == 0xCBF43926  # the CRC-32/ISO-HDLC check value
    data = encode(_sensor())
    assert data[:4] == b"MB\x01\x01"
    assert struct.unpack("<I", data[-4:])[0] == zlib.crc32(data[:-4])


@pytest.mark.parametrize(("frame", "match"), [
    (SensorFrame(-1, 0, 0.0, 0.0, 0), "seq: expected an integer in 0..2\\^32-1"),
    (SensorFrame(1, 0, math.nan, 0.0, 0), "accel_v: expected a finite float32"),
    (SensorFrame(1, 0, 0.0, 0.0, 2**31), "encoder_counts: .* outside int32"),
    (CommandFrame(1, 2**32, 0.0, 0.0), "answers_seq"),
    (CommandFrame(1, 0, math.inf, 0.0), "coil_v"),
])
def test_encode_refuses_what_the_wire_cannot_carry(frame, match):
    with pytest.raises(BridgeError, match=match):
        encode(frame)


def test_decoder_on_random_bytes_never_raises_and_counts_every_drop():
    rng = np.random.default_rng(2)
    counts = DropCounts()
    frames = 0
    n = 20_000
    for _ in range(n):
        length = int(rng.integers(0, 80))
        data = rng.integers(0, 256, length, dtype=np.uint8).tobytes()
        if rng.random() < 0.5 and length >= 4:  # give half of them a plausible header
            data = b"MB\x01" + bytes([int(rng.integers(0, 5))]) + data[4:]
        result = decode(data)
        if isinstance(result, Drop):
            counts.add(result)
        else:
            frames += 1
    assert frames + counts.total == n
    assert frames == 0  # a random 32-bit CRC match in 20 000 tries: probability < 5e-6
    assert counts.by_reason["bad_crc"] > 0 and counts.by_reason["wrong_length"] > 0
    assert counts.by_reason["bad_magic"] > 0 and counts.by_reason["wrong_kind"] > 0


def test_every_truncation_and_extension_is_wrong_length():
    for frame in _frames(np.random.default_rng(3), 3):
        data = encode(frame)
        for cut in range(len(data)):
            assert decode(data[:cut]) == Drop(DropReason.WRONG_LENGTH, cut)
        assert decode(data + b"\x00").reason is DropReason.WRONG_LENGTH


def test_every_single_bit_flip_is_dropped_with_its_reason():
    for frame in _frames(np.random.default_rng(4), 3):
        data = encode(frame)
        for bit in range(8 * len(data)):
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            result = decode(bytes(flipped))
            assert isinstance(result, Drop)
            byte = bit // 8
            expected = (DropReason.BAD_MAGIC if byte < 2 else DropReason.WRONG_VERSION if byte == 2
                        else None if byte == 3 else DropReason.BAD_CRC)
            if expected is None:  # kind byte: another known kind has another length, else unknown
                assert result.reason in (DropReason.WRONG_KIND, DropReason.WRONG_LENGTH)
            else:
                assert result.reason is expected


def test_random_multi_bit_errors_are_all_dropped_seeded():
    rng = np.random.default_rng(5)
    data = encode(_sensor())
    for _ in range(5000):
        flipped = bytearray(data)
        for bit in rng.choice(8 * len(data), size=int(rng.integers(2, 9)), replace=False):
            flipped[bit // 8] ^= 1 << (bit % 8)
        assert isinstance(decode(bytes(flipped)), Drop)


def test_wrong_version_and_expected_kind():
    data = bytearray(encode(_sensor()))
    data[2] = 3
    assert decode(bytes(data)).reason is DropReason.WRONG_VERSION
    data[2] = 2  # a version-2 header on a version-1 body: not a version-2 frame's length
    assert decode(bytes(data)).reason is DropReason.WRONG_LENGTH
    assert decode(encode(_sensor()), Kind.COMMAND).reason is DropReason.WRONG_KIND


def test_a_valid_crc_over_a_nan_is_dropped_as_non_finite():
    body = b"MB\x01\x01" + struct.pack("<IqffiHH", 1, 0, math.nan, 0.0, 0, 0, 0)
    assert decode(body + struct.pack("<I", zlib.crc32(body))).reason is DropReason.NON_FINITE


def test_stream_deframer_recovers_every_intact_frame_among_junk_and_flips():
    rng = np.random.default_rng(6)
    frames = _frames(rng, 600)
    stream = bytearray()
    intact = []
    for frame in frames:
        data = bytearray(encode(frame))
        if rng.random() < 0.1:
            data[int(rng.integers(4, len(data)))] ^= 0x10  # corrupt the payload/CRC
        else:
            intact.append(frame)
        if rng.random() < 0.2:
            stream += rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8).tobytes()
        stream += data
    deframer = StreamDeframer()
    got = []
    position = 0
    while position < len(stream):  # arbitrary chunking, as a serial port delivers
        step = int(rng.integers(1, 64))
        got += list(deframer.feed(bytes(stream[position:position + step])))
        position += step
    # Junk may contain a valid-looking frame only with a CRC match (~2^-32): none here.
    assert got == intact
    assert deframer.counts.by_reason["bad_crc"] >= len(frames) - len(intact)


def test_the_serial_baud_carries_a_frame_each_way_every_2_ms_with_margin():
    needed = required_baud(0.002)
    # Busier direction: a 36-byte sensor frame every 2 ms, 10 bits a byte (8N1), margin 2.
    assert needed == BAUD_MARGIN * BITS_PER_BYTE * 36 / 0.002 == 360_000
    assert SERIAL_BAUD >= needed
    frame_time = BITS_PER_BYTE * frame_length(Kind.SENSOR) / SERIAL_BAUD
    assert frame_time <= 0.002 / BAUD_MARGIN
    assert SERIAL_BAUD in (115200, 230400, 460800, 921600)  # a standard UART rate
    with pytest.raises(BridgeError, match="period_s"):
        required_baud(0.0)
