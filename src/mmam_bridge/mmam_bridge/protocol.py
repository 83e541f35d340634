"""The rig's frame protocol, version 1 (docs/hardware_protocol.md). Pure: struct + zlib.

Three fixed-length little-endian frames, each ``header | payload | CRC-32``:

* header (4 bytes): magic ``b"MB"``, version ``1``, kind (1 sensor, 2 command, 3 vision);
* CRC-32 (IEEE 802.3, ``zlib.crc32``: reflected polynomial 0xEDB88320, init and final XOR
  0xFFFFFFFF) of every byte before it, appended little-endian.

The decoder never raises on junk: :func:`decode` returns a frame or a :class:`Drop` with its
:class:`DropReason`, and :class:`DropCounts` counts them. Checks in order: shorter than a
header or longer than any frame (``wrong_length``), magic, version, kind, the kind's length
(``wrong_length``), CRC, finite values (so a future version with another layout is reported
as ``wrong_version``, not ``bad_crc``, and every truncation is ``wrong_length``). Over a
byte stream (serial) :class:`StreamDeframer` finds the frames again after junk.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import struct
import zlib
from collections.abc import Iterator

from mmam_bridge.errors import BridgeError

__all__ = [
    "MAGIC", "VERSION", "Kind", "SensorFrame", "CommandFrame", "VisionFrame", "DropReason", "Drop",
    "DropCounts", "encode", "decode", "frame_length", "StreamDeframer", "STATUS_AMP_FAULT",
    "STATUS_END_STOP", "STATUS_WATCHDOG", "STATUS_ARMED", "COMMAND_ARM", "required_baud", "SERIAL_BAUD",
    "BITS_PER_BYTE", "BAUD_MARGIN",
]

MAGIC = b"MB"
VERSION = 1
"""Protocol version carried in every frame's third byte."""

STATUS_AMP_FAULT = 1 << 0
"""Sensor status bit: an amplifier reports a fault."""
STATUS_END_STOP = 1 << 1
"""Sensor status bit: a slide end-stop switch is closed."""
STATUS_WATCHDOG = 1 << 2
"""Sensor status bit: the device's command watchdog has tripped (outputs zeroed)."""
STATUS_ARMED = 1 << 3
"""Sensor status bit: the amplifiers are enabled."""
COMMAND_ARM = 1 << 0
"""Command flag bit: enable the amplifiers (0: disabled, outputs zero)."""


class Kind(enum.IntEnum):
    SENSOR = 1
    COMMAND = 2
    VISION = 3


_HEADER = struct.Struct("<2sBB")
_CRC = struct.Struct("<I")
_PAYLOADS = {
    Kind.SENSOR: struct.Struct("<IqffiHH"),   # seq, device_time_ns, accel_v, lvdt_v, encoder, status, reserved
    Kind.COMMAND: struct.Struct("<IIffHH"),   # seq, answers_seq, coil_v, base_v, flags, reserved
    Kind.VISION: struct.Struct("<IqffBBH"),   # seq, exposure_ns, u_px, v_px, valid, reserved, reserved
}


@dataclasses.dataclass(frozen=True)
class SensorFrame:
    """One device sample (every 2 ms).

    Attributes
    ----------
    seq : int
        Sample sequence number, 0..2^32-1, +1 per sample (wraps).
    device_time_ns : int
        The device clock at the sample instant [ns] (signed 64-bit).
    accel_v, lvdt_v : float
        Accelerometer and LVDT readings [V] (float32 on the wire).
    encoder_counts : int
        Base encoder count (signed 32-bit).
    status : int
        ``STATUS_*`` bits.
    """

    seq: int
    device_time_ns: int
    accel_v: float
    lvdt_v: float
    encoder_counts: int
    status: int = 0
    kind = Kind.SENSOR


@dataclasses.dataclass(frozen=True)
class CommandFrame:
    """One command (host to device).

    Attributes
    ----------
    seq : int
        Command sequence number (+1 per command sent, wraps).
    answers_seq : int
        The sensor ``seq`` this command answers.
    coil_v, base_v : float
        V_m and V_b [V], already saturated to +/-10 V by the host.
    flags : int
        ``COMMAND_ARM`` to enable the amplifiers.
    """

    seq: int
    answers_seq: int
    coil_v: float
    base_v: float
    flags: int = 0
    kind = Kind.COMMAND


@dataclasses.dataclass(frozen=True)
class VisionFrame:
    """One result of a smart camera (a device of its own, on its own UDP port; never on the
    serial line): the landmark as found by the camera.

    Attributes
    ----------
    seq : int
    exposure_ns : int
        Device clock at the exposure [ns].
    u_px, v_px : float
        Landmark centroid [px].
    valid : bool
        False when no landmark was found (u, v meaningless).
    """

    seq: int
    exposure_ns: int
    u_px: float
    v_px: float
    valid: bool
    kind = Kind.VISION


Frame = SensorFrame | CommandFrame | VisionFrame


def frame_length(kind: Kind) -> int:
    """Bytes on the wire of a frame of ``kind`` (header + payload + CRC)."""
    return _HEADER.size + _PAYLOADS[kind].size + _CRC.size


_LENGTHS = {kind: frame_length(kind) for kind in Kind}
_MAX_LENGTH = max(_LENGTHS.values())
_KIND_VALUES = frozenset(int(kind) for kind in Kind)


class DropReason(enum.Enum):
    WRONG_LENGTH = "wrong_length"
    BAD_MAGIC = "bad_magic"
    WRONG_VERSION = "wrong_version"
    WRONG_KIND = "wrong_kind"
    BAD_CRC = "bad_crc"
    NON_FINITE = "non_finite"


@dataclasses.dataclass(frozen=True)
class Drop:
    """A datagram that is not a frame, and why."""

    reason: DropReason
    length: int


@dataclasses.dataclass
class DropCounts:
    """Dropped datagrams by reason (and the bytes skipped by a stream deframer)."""

    by_reason: dict[str, int] = dataclasses.field(default_factory=lambda: {r.value: 0 for r in DropReason})
    skipped_bytes: int = 0

    def add(self, drop: Drop) -> None:
        self.by_reason[drop.reason.value] += 1

    @property
    def total(self) -> int:
        return sum(self.by_reason.values())


def _u32(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**32:
        raise BridgeError(f"{name}: expected an integer in 0..2^32-1, got {value!r}")
    return value


def _finite32(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or abs(value) > 3.4e38:
        raise BridgeError(f"{name}: expected a finite float32, got {value!r}")
    return float(value)


def encode(frame: Frame) -> bytes:
    """The wire bytes of ``frame``.

    Raises
    ------
    BridgeError
        If a field is out of its wire range or a value is not finite.
    """
    if isinstance(frame, SensorFrame):
        if not -2**63 <= int(frame.device_time_ns) < 2**63:
            raise BridgeError(f"device_time_ns: {frame.device_time_ns!r} is outside int64")
        if not -2**31 <= int(frame.encoder_counts) < 2**31:
            raise BridgeError(f"encoder_counts: {frame.encoder_counts!r} is outside int32")
        payload = _PAYLOADS[Kind.SENSOR].pack(
            _u32("seq", frame.seq), int(frame.device_time_ns), _finite32("accel_v", frame.accel_v),
            _finite32("lvdt_v", frame.lvdt_v), int(frame.encoder_counts), int(frame.status) & 0xFFFF, 0)
    elif isinstance(frame, CommandFrame):
        payload = _PAYLOADS[Kind.COMMAND].pack(
            _u32("seq", frame.seq), _u32("answers_seq", frame.answers_seq), _finite32("coil_v", frame.coil_v),
            _finite32("base_v", frame.base_v), int(frame.flags) & 0xFFFF, 0)
    elif isinstance(frame, VisionFrame):
        if not -2**63 <= int(frame.exposure_ns) < 2**63:
            raise BridgeError(f"exposure_ns: {frame.exposure_ns!r} is outside int64")
        u = _finite32("u_px", frame.u_px) if frame.valid else 0.0
        v = _finite32("v_px", frame.v_px) if frame.valid else 0.0
        payload = _PAYLOADS[Kind.VISION].pack(_u32("seq", frame.seq), int(frame.exposure_ns), u, v,
                                              1 if frame.valid else 0, 0, 0)
    else:
        raise BridgeError(f"frame: expected a SensorFrame, CommandFrame or VisionFrame, got {type(frame).__name__}")
    body = _HEADER.pack(MAGIC, VERSION, int(frame.kind)) + payload
    return body + _CRC.pack(zlib.crc32(body))


def decode(data: bytes, expect: Kind | None = None) -> Frame | Drop:
    """A frame from one datagram, or a :class:`Drop` (never raises on any bytes).

    Parameters
    ----------
    data : bytes
    expect : Kind, optional
        Accept only this kind (another kind is ``wrong_kind``).
    """
    n = len(data)
    if n < _HEADER.size or n > _MAX_LENGTH:
        return Drop(DropReason.WRONG_LENGTH, n)
    magic, version, kind_byte = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        return Drop(DropReason.BAD_MAGIC, n)
    if version != VERSION:
        return Drop(DropReason.WRONG_VERSION, n)
    if kind_byte not in _KIND_VALUES or (expect is not None and kind_byte != expect):
        return Drop(DropReason.WRONG_KIND, n)
    if n != _LENGTHS[Kind(kind_byte)]:
        return Drop(DropReason.WRONG_LENGTH, n)
    (crc,) = _CRC.unpack_from(data, n - _CRC.size)
    if zlib.crc32(data[: n - _CRC.size]) != crc:
        return Drop(DropReason.BAD_CRC, n)
    kind = Kind(kind_byte)
    fields = _PAYLOADS[kind].unpack_from(data, _HEADER.size)
    frame: Frame
    if kind is Kind.SENSOR:
        seq, t_ns, accel, lvdt, counts, status, _ = fields
        if not (math.isfinite(accel) and math.isfinite(lvdt)):
            return Drop(DropReason.NON_FINITE, n)
        frame = SensorFrame(seq, t_ns, accel, lvdt, counts, status)
    elif kind is Kind.COMMAND:
        seq, answers, coil, base, flags, _ = fields
        if not (math.isfinite(coil) and math.isfinite(base)):
            return Drop(DropReason.NON_FINITE, n)
        frame = CommandFrame(seq, answers, coil, base, flags)
    else:
        seq, t_ns, u, v, valid, _, _ = fields
        if valid and not (math.isfinite(u) and math.isfinite(v)):
            return Drop(DropReason.NON_FINITE, n)
        frame = VisionFrame(seq, t_ns, u if valid else math.nan, v if valid else math.nan, bool(valid))
    return frame


class StreamDeframer:
    """Frames out of a byte stream (the serial line): resynchronises on the magic after junk.

    Bytes that belong to no valid frame are counted in ``counts.skipped_bytes``; a candidate
    frame (magic, version and kind in place) that fails its CRC is counted as ``bad_crc`` and
    the search restarts one byte after its magic (so a frame hidden inside junk is still found).
    """

    def __init__(self, expect: Kind | None = None) -> None:
        self.expect = expect
        self.counts = DropCounts()
        self._buffer = bytearray()

    def feed(self, data: bytes) -> Iterator[Frame]:
        """Add ``data``; yield every complete valid frame found (in order)."""
        self._buffer += data
        buf = self._buffer
        while True:
            start = buf.find(MAGIC)
            if start < 0:
                keep = 1 if buf.endswith(MAGIC[:1]) else 0
                self.counts.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return
            if start:
                self.counts.skipped_bytes += start
                del buf[:start]
            if len(buf) < _HEADER.size:
                return
            version, kind_byte = buf[2], buf[3]
            if version != VERSION or kind_byte not in _KIND_VALUES:
                self.counts.add(Drop(DropReason.WRONG_VERSION if version != VERSION else DropReason.WRONG_KIND, 0))
                self.counts.skipped_bytes += 1
                del buf[:1]
                continue
            n = _LENGTHS[Kind(kind_byte)]
            if len(buf) < n:
                return
            result = decode(bytes(buf[:n]), self.expect)
            if isinstance(result, Drop):
                self.counts.add(result)
                self.counts.skipped_bytes += 1
                del buf[:1]
                continue
            del buf[:n]
            yield result


BITS_PER_BYTE = 10
"""UART framing: 1 start + 8 data + 1 stop bit, no parity (8N1)."""

BAUD_MARGIN = 2.0
"""Required ratio of line capacity to load in each direction: a sensor frame then takes at most
half the 2 ms period on the wire, leaving the other half for the host's reply and for jitter."""

SERIAL_BAUD = 460_800
"""The serial line's rate (a standard UART rate; docs/hardware_protocol.md "Serial")."""


def required_baud(period_s: float = 0.002, margin: float = BAUD_MARGIN, bits_per_byte: int = BITS_PER_BYTE) -> float:
    """The lowest baud at which one frame each way every ``period_s`` fits with ``margin``.

    The busier direction decides (device to host: a sensor frame; host to device: a command
    frame; the line is full duplex, so the directions do not add). Camera results are not on
    the serial line (the camera is a device of its own).
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise BridgeError(f"period_s: expected a finite time > 0 in s, got {period_s!r}")
    device_bytes = _LENGTHS[Kind.SENSOR]
    host_bytes = _LENGTHS[Kind.COMMAND]
    return margin * bits_per_byte * max(device_bytes, host_bytes) / period_s
