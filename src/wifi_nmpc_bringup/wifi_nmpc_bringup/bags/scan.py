"""Salvaging the records of a damaged MCAP file, chunk by chunk (pure, no rclpy).

A killed recorder leaves a file cut in the middle of a record; a damaged disk
or copy leaves garbage in the middle. :func:`scan_mcap` reads the records in
order; where a record is incomplete or fails its checks (unknown opcode,
impossible length, chunk CRC or decompression failure), it searches forward
for the next chunk that parses and whose CRC matches, so every intact chunk
after a damaged stretch is kept. It says what it skipped.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass, field

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk

from wifi_nmpc_common.errors import BagError

MAGIC = b"\x89MCAP0\r\n"
_KNOWN = {int(op) for op in Opcode}
_HEAD = 9  # opcode (1 byte) + length (8 bytes)
_ERRORS = (McapError, EOFError, ValueError, IndexError, KeyError, struct.error, MemoryError)


@dataclass
class ScanResult:
    """The intact records of one MCAP file and what was lost."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    chunks: int = 0  # intact chunks read
    damaged_regions: int = 0  # stretches of bytes skipped (damaged records)
    skipped_bytes: int = 0  # bytes of those stretches
    tail_bytes: int = 0  # bytes after the last intact record that hold no intact chunk
    truncated: bool = False  # the file ends without a footer (cut in a record, or killed)


def _record(data: bytes, pos: int) -> tuple[int, int] | None:
    """(opcode, end) of a well-formed record head at ``pos``, or None."""
    if pos + _HEAD > len(data):
        return None
    opcode = data[pos]
    (length,) = struct.unpack_from("<Q", data, pos + 1)
    end = pos + _HEAD + length
    if opcode not in _KNOWN or end > len(data):
        return None
    return opcode, end


def _chunk_records(data: bytes, pos: int, end: int) -> list[object] | None:
    """The records of the chunk at ``pos`` when it parses and its CRC matches, else None."""
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[pos + _HEAD : end])))
        if chunk.uncompressed_crc == 0 and chunk.compression not in ("", "zstd", "lz4"):
            return None
        return list(breakup_chunk(chunk, validate_crc=True))
    except _ERRORS:
        return None


def _resync(data: bytes, pos: int) -> tuple[int, list[object]] | None:
    """The next intact chunk after ``pos``: (its end, its records), or None."""
    start = pos + 1
    while True:
        start = data.find(bytes([Opcode.CHUNK]), start)
        if start < 0:
            return None
        head = _record(data, start)
        if head is not None and head[0] == Opcode.CHUNK:
            records = _chunk_records(data, start, head[1])
            if records is not None:
                return start, records
        start += 1


def _keep(result: ScanResult, records: list[object]) -> None:
    for record in records:
        if isinstance(record, Schema):
            result.schemas[record.id] = record
        elif isinstance(record, Channel):
            result.channels[record.id] = record
        elif isinstance(record, Message):
            result.messages.append(record)


def _single(data: bytes, pos: int, end: int) -> list[object] | None:
    opcode = data[pos]
    stream = ReadDataStream(io.BytesIO(data[pos + _HEAD : end]))
    try:
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, end - pos - _HEAD)]
    except _ERRORS:
        return None
    return []


def scan_mcap(data: bytes, source: str) -> ScanResult:
    """Every intact record of MCAP bytes ``data`` (see the module docstring).

    Raises:
        BagError: ``data`` is not an MCAP file (no MCAP magic at its start).
    """
    if not data.startswith(MAGIC):
        raise BagError(f"{source} is not an MCAP file (no MCAP magic at its start)")
    result = ScanResult(truncated=True)
    pos = len(MAGIC)
    while pos < len(data):
        head = _record(data, pos)
        records: list[object] | None = None
        if head is not None:
            opcode, end = head
            if opcode == Opcode.FOOTER:
                result.truncated = False
                break
            if opcode == Opcode.CHUNK:
                records = _chunk_records(data, pos, end)
                result.chunks += records is not None
            else:
                records = _single(data, pos, end)
        if records is None:
            found = _resync(data, pos)
            if found is None:
                # the rest holds no intact chunk: a cut tail (killed writer) or garbage
                result.tail_bytes = len(data) - pos
                break
            next_pos, records = found
            result.damaged_regions += 1
            result.skipped_bytes += next_pos - pos
            head = _record(data, next_pos)
            assert head is not None
            end = head[1]
            result.chunks += 1
        _keep(result, records)
        pos = end
    return result
