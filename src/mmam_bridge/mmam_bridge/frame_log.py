"""The bridge's raw frame log (both directions) and ``replay_frames``, which plays it back.

File format (docs/hardware_protocol.md "Frame log"): the 8 bytes ``b"MMAMFLG2"``, then one
record per datagram: ``direction`` u8 (0 device -> host, 1 host -> device, 2 camera -> host),
host time when received or sent [ns] i64, length u16, the sender's IPv4 address (4 bytes) and
port u16 (``0.0.0.0:0``: none, a serial line or a sent frame), the bytes as they were on the
wire (junk and foreign datagrams included: a replay meets the same drops). Little-endian. Logs
of the first format, ``b"MMAMFLG1"`` (no sender), are still read; their records have no source. A record cut short by a crash
ends the log; the reader counts it (``truncated``) and stops there, so the log is usable up
to the crash.

::

    replay_frames LOG [--calibration F] [--send PORT [--camera-port PORT] [--speed X]]

Without ``--send``: every device and camera datagram goes through a
:class:`~mmam_bridge.bridge_core.BridgeCore` (arrival times as logged) and the bridge's
counts are printed as JSON: the same counts the live bridge reported. With ``--send PORT``
the datagrams are sent to ``127.0.0.1:PORT`` (camera ones to ``--camera-port``) at their
logged pace (``--speed`` times faster), into a running bridge node.
"""

from __future__ import annotations

import ipaddress
import json
import os
import socket
import struct
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, NamedTuple

from mmam_bridge.bridge_core import BridgeCore, Peers
from mmam_bridge.calibration import Calibration, load_calibration
from mmam_bridge.errors import BridgeError
from mmam_common.cli import ArgumentParser, fail, int_in_range, positive_float, run_tool

__all__ = ["FrameLogWriter", "FrameRecord", "read_frame_log", "DEVICE_TO_HOST", "HOST_TO_DEVICE", "CAMERA_TO_HOST",
           "main"]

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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``replay_frames``."""

    parser = ArgumentParser(prog="replay_frames", description="Replay a bridge frame log.")
    parser.add_argument("log", help="the frame log")
    parser.add_argument("--calibration", default=None, metavar="F", help="calibration YAML (default: nominal)")
    parser.add_argument("--send", type=int_in_range(1024, 65535), default=None, metavar="PORT",
                        help="send the device datagrams to 127.0.0.1:PORT at their pace, from the device's port")
    parser.add_argument("--camera-port", type=int_in_range(1024, 65535), default=None, metavar="PORT")
    parser.add_argument("--device-port", type=int_in_range(1024, 65535), default=47100, metavar="PORT",
                        help="with --send: the device's port, which device datagrams are sent from (47100)")
    parser.add_argument("--camera-source-port", type=int_in_range(1024, 65535), default=47104, metavar="PORT",
                        help="with --send: the camera's port, which camera datagrams are sent from (47104)")
    parser.add_argument("--pin", action="store_true",
                        help="without --send: take device datagrams only from 127.0.0.1:--device-port and camera "
                             "datagrams only from 127.0.0.1:--camera-source-port, as the bridge does")
    parser.add_argument("--speed", type=positive_float, default=1.0, metavar="X", help="pace factor (1)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    def work() -> int:
        if args.send is None:
            peers = Peers(("127.0.0.1", args.device_port), ("127.0.0.1", args.camera_source_port)) if args.pin \
                else Peers()
            print(json.dumps(replay_into_core(args.log, args.calibration, peers), sort_keys=True))
            return 0
        # Sent as the device and the camera would: from their pinned ports.
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", args.device_port))
            camera = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            camera.bind(("127.0.0.1", args.camera_source_port))
        except OSError as exc:
            return fail(f"cannot send as the device from 127.0.0.1:{args.device_port} / camera "
                        f":{args.camera_source_port}: {exc.strerror or exc} (is the device or emulator running?)")
        sent = 0
        start_wall = time.monotonic_ns()
        first: int | None = None
        for record in read_frame_log(args.log):
            port = args.send if record.direction == DEVICE_TO_HOST else \
                args.camera_port if record.direction == CAMERA_TO_HOST else None
            if port is None:
                continue
            first = record.t_ns if first is None else first
            wait = (record.t_ns - first) / args.speed - (time.monotonic_ns() - start_wall)
            if wait > 0:
                time.sleep(wait / 1e9)
            try:
                (sock if record.direction == DEVICE_TO_HOST else camera).sendto(record.data, ("127.0.0.1", port))
                sent += 1
            except OSError:
                pass
        sock.close()
        camera.close()
        print(json.dumps({"sent": sent}))
        return 0
    return run_tool("replay_frames", work, config_errors=(BridgeError,))
