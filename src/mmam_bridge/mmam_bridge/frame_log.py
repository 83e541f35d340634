"""The bridge's raw frame log (both directions), and playing it back (the library of
``replay_frames``, :mod:`mmam_bridge.replay_frames`).

File format (docs/hardware_protocol.md "Frame log"): the 8 bytes ``b"MMAMFLG2"``, then one
record per datagram: ``direction`` u8 (0 device -> host, 1 host -> device, 2 camera -> host),
host time when received or sent [ns] i64, length u16, the sender's IPv4 address (4 bytes) and
port u16 (``0.0.0.0:0``: none, a serial line or a sent frame), the bytes as they were on the
wire (junk and foreign datagrams included: a replay meets the same drops). Little-endian. Logs
of the first format, ``b"MMAMFLG1"`` (no sender), are still read; their records have no source. A record cut short by a crash
ends the log; the reader counts it (``truncated``) and stops there, so the log is usable up
to the crash.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, NamedTuple

from mmam_bridge.bridge_core import BridgeCore, Peers
from mmam_bridge.calibration import Calibration, load_calibration
from mmam_bridge.errors import BridgeError

__all__ = ["FrameLogWriter", "FrameRecord", "LogSummary", "read_frame_log", "replay_into_core", "send_frames",
           "DEVICE_TO_HOST", "HOST_TO_DEVICE", "CAMERA_TO_HOST"]

LOG_MAGIC = b"MMAMFLG2"
LOG_MAGIC_V1 = b"MMAMFLG1"
DEVICE_TO_HOST = 0
HOST_TO_DEVICE = 1
CAMERA_TO_HOST = 2
_RECORD = struct.Struct("<BqH4sH")
_RECORD_V1 = struct.Struct("<BqH")
_NO_SOURCE = (b"\x00" * 4, 0)


class FrameRecord(NamedTuple):
    direction: int
    t_ns: int
    data: bytes
    source: tuple[str, int] | None = None


class FrameLogWriter:
    """Append datagrams to a frame log (flushes every ``flush_every`` records and on close)."""

    def __init__(self, path: str | os.PathLike[str], flush_every: int = 500) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")
        self._file.write(LOG_MAGIC)
        self._flush_every = max(1, int(flush_every))
        self._pending = 0
        self.records = 0

    def write(self, direction: int, t_ns: int, data: bytes, source: tuple[str, int] | None = None) -> None:
        if direction not in (DEVICE_TO_HOST, HOST_TO_DEVICE, CAMERA_TO_HOST):
            raise BridgeError(f"direction: expected 0, 1 or 2, got {direction!r}")
        if len(data) > 0xFFFF:
            raise BridgeError(f"data: {len(data)} bytes do not fit a record (at most 65535)")
        if source is None:
            address, port = _NO_SOURCE
        else:
            try:
                address, port = ipaddress.IPv4Address(source[0]).packed, int(source[1])
            except (ValueError, TypeError, IndexError):
                raise BridgeError(f"source: expected (IPv4 address, port), got {source!r}") from None
            if not 0 <= port <= 0xFFFF:
                raise BridgeError(f"source: port {port} outside 0..65535")
        self._file.write(_RECORD.pack(direction, int(t_ns), len(data), address, port) + bytes(data))
        self.records += 1
        self._pending += 1
        if self._pending >= self._flush_every:
            self._file.flush()
            self._pending = 0

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


class LogSummary:
    """What :func:`read_frame_log` found besides the records."""

    def __init__(self) -> None:
        self.truncated = False


def read_frame_log(path: str | os.PathLike[str], summary: LogSummary | None = None) -> Iterator[FrameRecord]:
    """The records of a frame log, in order.

    Raises
    ------
    BridgeError
        If the file cannot be read or is not a frame log. A record cut short at the end is
        not an error (``summary.truncated``).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BridgeError(f"frame log {path}: {exc.strerror or exc}") from None
    if data.startswith(LOG_MAGIC):
        record = _RECORD
    elif data.startswith(LOG_MAGIC_V1):
        record = _RECORD_V1
    else:
        raise BridgeError(f"frame log {path}: not a frame log (no {LOG_MAGIC!r} or {LOG_MAGIC_V1!r} header)")
    pos = len(LOG_MAGIC)
    while pos < len(data):
        if pos + record.size > len(data):
            if summary is not None:
                summary.truncated = True
            return
        fields = record.unpack_from(data, pos)
        direction, t_ns, n = fields[:3]
        source = None
        if record is _RECORD and (fields[3], fields[4]) != _NO_SOURCE:
            source = (str(ipaddress.IPv4Address(fields[3])), int(fields[4]))
        pos += record.size
        if pos + n > len(data) or direction not in (DEVICE_TO_HOST, HOST_TO_DEVICE, CAMERA_TO_HOST):
            if summary is not None:
                summary.truncated = True
            return
        yield FrameRecord(direction, t_ns, data[pos:pos + n], source)
        pos += n


def replay_into_core(path: str | os.PathLike[str], calibration_file: str | None = None,
                     peers: Peers | None = None) -> dict[str, object]:
    """Feed a log's device and camera datagrams, with their logged senders, into a fresh
    BridgeCore pinned to ``peers``; its report."""
    calibration = load_calibration(calibration_file) if calibration_file else Calibration()
    core = BridgeCore(calibration, peers=peers or Peers())
    summary = LogSummary()
    samples = vision = commands_logged = 0
    for record in read_frame_log(path, summary):
        if record.direction == DEVICE_TO_HOST:
            samples += core.on_sensor_datagram(record.data, record.t_ns, record.source) is not None
        elif record.direction == CAMERA_TO_HOST:
            vision += core.on_vision_datagram(record.data, record.t_ns, record.source) is not None
        else:
            commands_logged += 1
    report = core.report()
    report.update({"samples": samples, "vision_samples": vision, "commands_logged": commands_logged,
                   "truncated": summary.truncated})
    return report


def send_frames(path: str | os.PathLike[str], device_port: int, camera_port: int | None = None,
                speed: float = 1.0, device_source_port: int = 47100, camera_source_port: int = 47104) -> int:
    """Send a log's device datagrams to ``127.0.0.1:device_port`` (camera ones to ``camera_port``;
    None: not sent) at their logged pace, ``speed`` times faster, from the device's and the
    camera's ports as they would; the number sent. Raises BridgeError when those ports cannot
    be bound (the device or the emulator is running)."""
    # Sent as the device and the camera would: from their pinned ports.
    try:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", device_source_port))
        camera = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        camera.bind(("127.0.0.1", camera_source_port))
    except OSError as exc:
        raise BridgeError(f"cannot send as the device from 127.0.0.1:{device_source_port} / camera "
                          f":{camera_source_port}: {exc.strerror or exc} (is the device or emulator running?)") from None
    sent = 0
    start_wall = time.monotonic_ns()
    first: int | None = None
    for record in read_frame_log(path):
        port = device_port if record.direction == DEVICE_TO_HOST else \
            camera_port if record.direction == CAMERA_TO_HOST else None
        if port is None:
            continue
        first = record.t_ns if first is None else first
        wait = (record.t_ns - first) / speed - (time.monotonic_ns() - start_wall)
        if wait > 0:
            time.sleep(wait / 1e9)
        try:
            (sock if record.direction == DEVICE_TO_HOST else camera).sendto(record.data, ("127.0.0.1", port))
            sent += 1
        except OSError:
            pass
    sock.close()
    camera.close()
    return sent
