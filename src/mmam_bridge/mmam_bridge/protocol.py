"""The rig's frame protocol, versions 1 and 2 (docs/hardware_protocol.md). Pure: struct,
zlib and hashlib.

Three fixed-length little-endian frames. Version 1, ``header | payload | CRC-32``:

* header (4 bytes): magic ``b"MB"``, version ``1``, kind (1 sensor, 2 command, 3 vision);
* CRC-32 (IEEE 802.3, ``zlib.crc32``: reflected polynomial 0xEDB88320, init and final XOR
  0xFFFFFFFF) of every byte before it, appended little-endian.

Version 2 (authenticated), ``header | boot | payload | tag``: the header's version byte is
``2``; ``boot`` (u32) is the device's boot number, drawn at random at each boot (a command
carries the boot number of the device it answers); ``tag`` is the keyed BLAKE2s-64 MAC
(:class:`FrameKey`) of every byte before it. The tag replaces the CRC: it detects noise as
well (a corrupted frame passes with probability 2^-64 against 2^-32), and without the CRC a
sensor frame (44 bytes) still fits the serial line's 460 800 Bd with its margin of 2.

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
import hashlib
import hmac
import math
import os
import stat
import struct
import zlib
from collections.abc import Iterator

from mmam_bridge.errors import BridgeError
from mmam_common.rig.validation import ParameterError

__all__ = [
    "MAGIC", "VERSION", "Kind", "SensorFrame", "CommandFrame", "VisionFrame", "DropReason", "Drop",
    "DropCounts", "encode", "decode", "frame_length", "StreamDeframer", "STATUS_AMP_FAULT",
    "STATUS_END_STOP", "STATUS_WATCHDOG", "STATUS_ARMED", "COMMAND_ARM", "required_baud", "SERIAL_BAUD",
    "BITS_PER_BYTE", "BAUD_MARGIN", "VERSION_AUTHENTICATED", "TAG_BYTES", "FrameKey", "load_key",
    "KEY_BYTES_MIN", "KEY_BYTES_MAX",
]

MAGIC = b"MB"
VERSION = 1
"""Protocol version of the plain frames (CRC-32, no MAC), carried in every frame's third byte."""
VERSION_AUTHENTICATED = 2
"""Protocol version of the authenticated frames (boot number, keyed MAC)."""
TAG_BYTES = 8
"""MAC tag length [bytes]: 64 bits, so a forger's chance per datagram is 2^-64 (at 5 kHz of
forgeries, one success expected in 1e8 years), and a version-2 sensor frame (44 bytes) fits the
serial line with its margin (:func:`required_baud`)."""
KEY_BYTES_MIN = 16
"""Shortest key accepted [bytes] (128 bits)."""
KEY_BYTES_MAX = 32
"""Longest key accepted [bytes]: BLAKE2s's key limit."""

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
    boot : int or None
        The device's boot number (version 2); ``None`` in a version-1 frame.
    """

    seq: int
    device_time_ns: int
    accel_v: float
    lvdt_v: float
    encoder_counts: int
    status: int = 0
    boot: int | None = None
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
    boot : int or None
        The boot number of the device this command answers (version 2); ``None`` in version 1.
    """

    seq: int
    answers_seq: int
    coil_v: float
    base_v: float
    flags: int = 0
    boot: int | None = None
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
    boot : int or None
        The camera's boot number (version 2); ``None`` in version 1.
    """

    seq: int
    exposure_ns: int
    u_px: float
    v_px: float
    valid: bool
    boot: int | None = None
    kind = Kind.VISION


Frame = SensorFrame | CommandFrame | VisionFrame


_BOOT = struct.Struct("<I")


def frame_length(kind: Kind, version: int = VERSION) -> int:
    """Bytes on the wire of a frame of ``kind``: header + payload + CRC (version 1), or
    header + boot + payload + tag (version 2)."""
    if version == VERSION:
        return _HEADER.size + _PAYLOADS[kind].size + _CRC.size
    if version == VERSION_AUTHENTICATED:
        return _HEADER.size + _BOOT.size + _PAYLOADS[kind].size + TAG_BYTES
    raise BridgeError(f"version: expected {VERSION} or {VERSION_AUTHENTICATED}, got {version!r}")


_VERSIONS = (VERSION, VERSION_AUTHENTICATED)
_LENGTHS = {(version, kind): frame_length(kind, version) for version in _VERSIONS for kind in Kind}
_MAX_LENGTH = max(_LENGTHS.values())
_KIND_VALUES = frozenset(int(kind) for kind in Kind)


class FrameKey:
    """The shared key of authenticated (version-2) frames, and which versions to accept.

    Parameters
    ----------
    key : bytes
        ``KEY_BYTES_MIN`` to ``KEY_BYTES_MAX`` bytes (read it with :func:`load_key`).
    accept_v1 : bool
        Also take plain version-1 frames (a migration: docs/hardware_protocol.md); by
        default a version-1 frame is dropped as ``unauthenticated``.
    """

    def __init__(self, key: bytes, accept_v1: bool = False) -> None:
        if not isinstance(key, bytes) or not KEY_BYTES_MIN <= len(key) <= KEY_BYTES_MAX:
            raise BridgeError(f"key: expected {KEY_BYTES_MIN} to {KEY_BYTES_MAX} bytes, got "
                              f"{len(key) if isinstance(key, bytes) else type(key).__name__}")
        self._key = key
        self.accept_v1 = bool(accept_v1)

    def tag(self, body: bytes) -> bytes:
        """The ``TAG_BYTES`` MAC of ``body`` (keyed BLAKE2s, digest size ``TAG_BYTES``)."""
        return hashlib.blake2s(body, key=self._key, digest_size=TAG_BYTES).digest()

    def __repr__(self) -> str:  # never print the key
        return f"FrameKey(<{len(self._key)} bytes>, accept_v1={self.accept_v1})"


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The frame key in the file ``path``: hexadecimal text (whitespace ignored), 32 to 64
    digits, in a regular file that only its owner may read or write.

    Raises
    ------
    mmam_common.rig.validation.ParameterError
        If the file is missing, not a regular file, open to group or others, or not a key;
        the message names the file and the reason (never the key).
    """
    name = os.fspath(path)
    try:
        info = os.stat(name)
    except OSError as exc:
        raise ParameterError(f"key_file: cannot read {name!r}: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ParameterError(f"key_file: {name!r} is not a regular file")
    if info.st_mode & 0o077:
        raise ParameterError(f"key_file: {name!r} is open to group or others (mode {stat.S_IMODE(info.st_mode):04o}); "
                             f"a key must be readable by its owner only: chmod 600 {name}")
    try:
        with open(name, encoding="ascii") as f:
            text = "".join(f.read(4 * KEY_BYTES_MAX + 64).split())
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"key_file: cannot read {name!r}: {exc}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ParameterError(f"key_file: {name!r} does not hold hexadecimal text") from None
    if not KEY_BYTES_MIN <= len(key) <= KEY_BYTES_MAX:
        raise ParameterError(f"key_file: {name!r} holds {len(key)} bytes; a key is {KEY_BYTES_MIN} to "
                             f"{KEY_BYTES_MAX} bytes ({2 * KEY_BYTES_MIN} to {2 * KEY_BYTES_MAX} hex digits)")
    return key


class DropReason(enum.Enum):
    WRONG_LENGTH = "wrong_length"
    BAD_MAGIC = "bad_magic"
    WRONG_VERSION = "wrong_version"
    WRONG_KIND = "wrong_kind"
    BAD_CRC = "bad_crc"
    NON_FINITE = "non_finite"
    BAD_MAC = "bad_mac"
    UNAUTHENTICATED = "unauthenticated"
    NO_KEY = "no_key"
    FOREIGN_SOURCE = "foreign_source"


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


def encode(frame: Frame, key: FrameKey | None = None) -> bytes:
    """The wire bytes of ``frame``: version 1 without ``key``, version 2 (authenticated) with.

    Raises
    ------
    BridgeError
        If a field is out of its wire range or a value is not finite, or a version-2 frame
        has no boot number.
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
    if key is None:
        body = _HEADER.pack(MAGIC, VERSION, int(frame.kind)) + payload
        return body + _CRC.pack(zlib.crc32(body))
    if frame.boot is None:
        raise BridgeError("boot: a version-2 (authenticated) frame needs the boot number")
    body = _HEADER.pack(MAGIC, VERSION_AUTHENTICATED, int(frame.kind)) + _BOOT.pack(_u32("boot", frame.boot)) + payload
    return body + key.tag(body)


def decode(data: bytes, expect: Kind | None = None, key: FrameKey | None = None) -> Frame | Drop:
    """A frame from one datagram, or a :class:`Drop` (never raises on any bytes).

    Parameters
    ----------
    data : bytes
    expect : Kind, optional
        Accept only this kind (another kind is ``wrong_kind``).
    key : FrameKey, optional
        Verify version-2 frames with it (without a key a version-2 frame is ``no_key``); a
        version-1 frame is then taken only if ``key.accept_v1`` (else ``unauthenticated``).
    """
    n = len(data)
    if n < _HEADER.size or n > _MAX_LENGTH:
        return Drop(DropReason.WRONG_LENGTH, n)
    magic, version, kind_byte = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        return Drop(DropReason.BAD_MAGIC, n)
    if version not in _VERSIONS:
        return Drop(DropReason.WRONG_VERSION, n)
    if kind_byte not in _KIND_VALUES or (expect is not None and kind_byte != expect):
        return Drop(DropReason.WRONG_KIND, n)
    kind = Kind(kind_byte)
    if n != _LENGTHS[(version, kind)]:
        return Drop(DropReason.WRONG_LENGTH, n)
    boot: int | None = None
    if version == VERSION:
        (crc,) = _CRC.unpack_from(data, n - _CRC.size)
        if zlib.crc32(data[: n - _CRC.size]) != crc:
            return Drop(DropReason.BAD_CRC, n)
        if key is not None and not key.accept_v1:
            return Drop(DropReason.UNAUTHENTICATED, n)
        offset = _HEADER.size
    else:
        if key is None:
            return Drop(DropReason.NO_KEY, n)
        if not hmac.compare_digest(key.tag(data[: n - TAG_BYTES]), data[n - TAG_BYTES:]):
            return Drop(DropReason.BAD_MAC, n)
        (boot,) = _BOOT.unpack_from(data, _HEADER.size)
        offset = _HEADER.size + _BOOT.size
    fields = _PAYLOADS[kind].unpack_from(data, offset)
    frame: Frame
    if kind is Kind.SENSOR:
        seq, t_ns, accel, lvdt, counts, status, _ = fields
        if not (math.isfinite(accel) and math.isfinite(lvdt)):
            return Drop(DropReason.NON_FINITE, n)
        frame = SensorFrame(seq, t_ns, accel, lvdt, counts, status, boot)
    elif kind is Kind.COMMAND:
        seq, answers, coil, base, flags, _ = fields
        if not (math.isfinite(coil) and math.isfinite(base)):
            return Drop(DropReason.NON_FINITE, n)
        frame = CommandFrame(seq, answers, coil, base, flags, boot)
    else:
        seq, t_ns, u, v, valid, _, _ = fields
        if valid and not (math.isfinite(u) and math.isfinite(v)):
            return Drop(DropReason.NON_FINITE, n)
        frame = VisionFrame(seq, t_ns, u if valid else math.nan, v if valid else math.nan, bool(valid), boot)
    return frame


class StreamDeframer:
    """Frames out of a byte stream (the serial line): resynchronises on the magic after junk.

    Bytes that belong to no valid frame are counted in ``counts.skipped_bytes``; a candidate
    frame (magic, version and kind in place) that fails its CRC is counted as ``bad_crc`` and
    the search restarts one byte after its magic (so a frame hidden inside junk is still found).
    """

    def __init__(self, expect: Kind | None = None, key: FrameKey | None = None) -> None:
        self.expect = expect
        self.key = key
        self.counts = DropCounts()
        self._buffer = bytearray()

    def feed(self, data: bytes) -> Iterator[Frame]:
        """Add ``data``; yield every complete valid frame found (in order)."""
        for raw in self.feed_bytes(data):
            frame = decode(raw, self.expect, self.key)
            assert not isinstance(frame, Drop)
            yield frame

    def feed_bytes(self, data: bytes) -> Iterator[bytes]:
        """Add ``data``; yield the bytes of every complete valid frame found (in order), as
        they were on the line."""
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
            if version not in _VERSIONS or kind_byte not in _KIND_VALUES:
                self.counts.add(Drop(DropReason.WRONG_VERSION if version not in _VERSIONS else DropReason.WRONG_KIND, 0))
                self.counts.skipped_bytes += 1
                del buf[:1]
                continue
            n = _LENGTHS[(version, Kind(kind_byte))]
            if len(buf) < n:
                return
            raw = bytes(buf[:n])
            result = decode(raw, self.expect, self.key)
            if isinstance(result, Drop):
                self.counts.add(result)
                self.counts.skipped_bytes += 1
                del buf[:1]
                continue
            del buf[:n]
            yield raw


BITS_PER_BYTE = 10
"""UART framing: 1 start + 8 data + 1 stop bit, no parity (8N1)."""

BAUD_MARGIN = 2.0
"""Required ratio of line capacity to load in each direction: a sensor frame then takes at most
half the 2 ms period on the wire, leaving the other half for the host's reply and for jitter."""

SERIAL_BAUD = 460_800
"""The serial line's rate (a standard UART rate; docs/hardware_protocol.md "Serial")."""


def required_baud(period_s: float = 0.002, margin: float = BAUD_MARGIN, bits_per_byte: int = BITS_PER_BYTE,
                  version: int = VERSION) -> float:
    """The lowest baud at which one frame each way every ``period_s`` fits with ``margin``
    (frames of protocol ``version``).

    The busier direction decides (device to host: a sensor frame; host to device: a command
    frame; the line is full duplex, so the directions do not add). Camera results are not on
    the serial line (the camera is a device of its own).
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise BridgeError(f"period_s: expected a finite time > 0 in s, got {period_s!r}")
    device_bytes = frame_length(Kind.SENSOR, version)
    host_bytes = frame_length(Kind.COMMAND, version)
    return margin * bits_per_byte * max(device_bytes, host_bytes) / period_s
