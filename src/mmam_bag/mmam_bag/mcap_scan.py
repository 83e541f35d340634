"""A checking, recovering linear scanner of MCAP files (pure, no rclpy).

It walks the records of an MCAP file from its start, verifies what can be verified (magic,
record lengths, chunk CRCs and sizes, the data-section CRC of ``DataEnd``, the summary CRC
of the footer) and returns every complete message it met, with a list of problems. A file
cut by a crash (no summary, no footer, a half-written chunk at the end) yields the messages
of its complete chunks and one problem naming where the file ends.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from pathlib import Path
from typing import cast

__all__ = ["MAGIC", "McapScan", "ScannedChannel", "ScannedSchema", "scan_mcap"]

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_METADATA = 0x0C
OP_DATA_END = 0x0F
_MAX_KNOWN_OPCODE = 0x0F


@dataclasses.dataclass(frozen=True)
class ScannedSchema:
    """An MCAP schema record: id, name (the msgtype), encoding, data."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclasses.dataclass(frozen=True)
class ScannedChannel:
    """An MCAP channel record."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclasses.dataclass
class McapScan:
    """What :func:`scan_mcap` found.

    Attributes
    ----------
    path : Path
    profile : str
        The header's profile (``ros2`` for rosbag2 files).
    schemas, channels : dict
        By id.
    messages : list of (channel_id, log_time_ns, data)
        In file order; only messages of known channels from intact records.
    metadata : dict of str to dict
        Metadata records by name (rosbag2 writes ``rosbag2`` -> ``serialized_metadata``).
    problems : list of str
        Everything wrong, in file order; empty for a cleanly closed, intact file.
    has_footer : bool
        Whether the file ends with a valid footer and magic.
    """

    path: Path
    profile: str = ""
    schemas: dict[int, ScannedSchema] = dataclasses.field(default_factory=dict)
    channels: dict[int, ScannedChannel] = dataclasses.field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = dataclasses.field(default_factory=list)
    metadata: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    problems: list[str] = dataclasses.field(default_factory=list)
    has_footer: bool = False


class _Corrupt(Exception):
    pass


class _Cursor:
    def __init__(self, data: bytes | memoryview, start: int = 0, end: int | None = None) -> None:
        self.data = data
        self.pos = start
        self.end = len(data) if end is None else end

    def take(self, size: int) -> bytes:
        if size < 0 or self.pos + size > self.end:
            raise _Corrupt(f"field of {size} bytes runs past its record")
        value = bytes(self.data[self.pos : self.pos + size])
        self.pos += size
        return value

    def u16(self) -> int:
        return cast(int, struct.unpack("<H", self.take(2))[0])

    def u32(self) -> int:
        return cast(int, struct.unpack("<I", self.take(4))[0])

    def u64(self) -> int:
        return cast(int, struct.unpack("<Q", self.take(8))[0])

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise _Corrupt("string is not valid UTF-8") from None

    def prefixed_bytes(self) -> bytes:
        return self.take(self.u32())

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        inner = _Cursor(self.take(size))
        result = {}
        while inner.pos < inner.end:
            key = inner.string()
            result[key] = inner.string()
        return result


def _decompress(compression: str, payload: bytes, size: int) -> bytes:
    if compression == "":
        return payload
    try:
        if compression == "zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
        if compression == "lz4":
            import lz4.frame

            return cast(bytes, lz4.frame.decompress(payload))
    except Exception as exc:  # the decompressors raise their own error types
        raise _Corrupt(f"{compression} data does not decompress ({type(exc).__name__}: {exc})") from None
    raise _Corrupt(f"unsupported chunk compression {compression!r}")


class _Scanner:
    def __init__(self, path: Path, data: bytes) -> None:
        self.data = data
        self.result = McapScan(path=path)

    def problem(self, text: str) -> None:
        self.result.problems.append(text)

    def record(self, op: int, body: _Cursor, offset: int, in_chunk: bool) -> None:
        result = self.result
        if op == OP_SCHEMA:
            schema_id = body.u16()
            schema = ScannedSchema(schema_id, body.string(), body.string(), body.prefixed_bytes())
            if schema_id == 0:
                raise _Corrupt("schema id 0 is reserved")
            result.schemas[schema_id] = schema
        elif op == OP_CHANNEL:
            channel_id = body.u16()
            schema_id = body.u16()
            channel = ScannedChannel(channel_id, schema_id, body.string(), body.string(), body.string_map())
            if schema_id and schema_id not in result.schemas:
                raise _Corrupt(f"channel {channel_id} ({channel.topic}) refers to unknown schema {schema_id}")
            result.channels[channel_id] = channel
        elif op == OP_MESSAGE:
            channel_id = body.u16()
            body.u32()  # sequence
            log_time = body.u64()
            body.u64()  # publish time
            payload = body.take(body.end - body.pos)
            if channel_id not in result.channels:
                raise _Corrupt(f"message on unknown channel {channel_id}")
            result.messages.append((channel_id, log_time, payload))
        elif op == OP_CHUNK:
            if in_chunk:
                raise _Corrupt("chunk inside a chunk")
            self.chunk(body, offset)
        elif op == OP_METADATA:
            name = body.string()
            result.metadata[name] = body.string_map()
        elif op == OP_HEADER:
            raise _Corrupt("second header record")

    def chunk(self, body: _Cursor, offset: int) -> None:
        start_time = body.u64()
        end_time = body.u64()
        size = body.u64()
        crc = body.u32()
        compression = body.string()
        payload = body.take(body.u64())
        records = _decompress(compression, payload, size)
        if len(records) != size:
            raise _Corrupt(f"chunk holds {len(records)} bytes, its header says {size}")
        if crc and zlib.crc32(records) != crc:
            raise _Corrupt("chunk CRC mismatch")
        if end_time < start_time:
            raise _Corrupt("chunk end time before its start time")
        # All-or-nothing per chunk: a bad inner record discards the whole chunk.
        saved = (dict(self.result.schemas), dict(self.result.channels), len(self.result.messages))
        channels, messages = self.result.channels, self.result.messages
        pos = 0
        try:
            while pos < size:
                if pos + 9 > size:
                    raise _Corrupt(f"record header at chunk offset {pos} runs past the chunk")
                op = records[pos]
                (length,) = struct.unpack_from("<Q", records, pos + 1)
                body_start, end = pos + 9, pos + 9 + length
                if end > size:
                    raise _Corrupt(f"record at chunk offset {pos} runs past the chunk")
                if op == OP_MESSAGE and length >= 22:  # the hot path, inlined
                    channel_id, _sequence, log_time, _publish = struct.unpack_from("<HIQQ", records, body_start)
                    if channel_id not in channels:
                        raise _Corrupt(f"message on unknown channel {channel_id}")
                    messages.append((channel_id, log_time, records[body_start + 22 : end]))
                else:
                    self.record(op, _Cursor(records, body_start, end), offset, in_chunk=True)
                pos = end
        except _Corrupt:
            self.result.schemas, self.result.channels = saved[0], saved[1]
            del self.result.messages[saved[2] :]
            raise

    def run(self) -> McapScan:
        data, result = self.data, self.result
        if len(data) < len(MAGIC) or data[: len(MAGIC)] != MAGIC:
            self.problem("does not start with the MCAP magic (not an MCAP file, or empty)")
            return result
        pos = len(MAGIC)
        first = True
        in_summary = False
        while True:
            if pos == len(data):
                self.problem(
                    f"ends at byte {pos} without a footer (not closed cleanly: the writer was "
                    "killed or the file is truncated)"
                )
                return result
            if pos + 9 > len(data):
                self.problem(f"truncated record header at byte {pos} (file ends mid-record)")
                return result
            op = data[pos]
            (length,) = struct.unpack_from("<Q", data, pos + 1)
            body_start = pos + 9
            if body_start + length > len(data):
                self.problem(
                    f"record at byte {pos} (opcode 0x{op:02x}) needs {length} bytes but the file "
                    f"ends after {len(data) - body_start} (truncated)"
                )
                return result
            if op == 0 or (op > _MAX_KNOWN_OPCODE and op < 0x80):
                self.problem(f"invalid opcode 0x{op:02x} at byte {pos} (corrupt)")
                return result
            if first and op != OP_HEADER:
                self.problem("first record is not a header (corrupt)")
                return result
            body = _Cursor(data, body_start, body_start + length)
            try:
                if op == OP_HEADER and first:
                    result.profile = body.string()
                    body.string()
                elif op == OP_FOOTER:
                    self.footer(body, pos)
                    return result
                elif op == OP_DATA_END:
                    crc = body.u32()
                    if crc and zlib.crc32(data[:pos]) != crc:
                        self.problem(f"data section CRC mismatch (DataEnd at byte {pos}): the data is corrupt")
                    in_summary = True
                elif not in_summary:
                    self.record(op, body, pos, in_chunk=False)
            except _Corrupt as exc:
                self.problem(f"corrupt record at byte {pos} (opcode 0x{op:02x}): {exc}; skipped")
            first = False
            pos = body_start + length

    def footer(self, body: _Cursor, pos: int) -> None:
        data = self.data
        summary_start = body.u64()
        summary_offset_start = body.u64()
        summary_crc = body.u32()
        end = body.end
        if data[end:] != MAGIC:
            self.problem(f"footer at byte {pos} is not followed by the closing magic (corrupt or extra bytes)")
            return
        if summary_start and not summary_start <= pos:
            self.problem(f"footer summary offset {summary_start} is past the footer (corrupt)")
            return
        if summary_crc and summary_start:
            covered = data[summary_start:pos] + struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
            if zlib.crc32(covered) != summary_crc:
                self.problem("summary CRC mismatch (the summary section is corrupt)")
                return
        self.result.has_footer = True


def scan_mcap(path: str | Path) -> McapScan:
    """Scan an MCAP file; never raises for bad content (only for an unreadable file).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    McapScan

    Raises
    ------
    OSError
        If the file cannot be read.
    """
    file = Path(path)
    return _Scanner(file, file.read_bytes()).run()
