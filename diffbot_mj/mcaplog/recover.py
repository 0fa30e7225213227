"""Make a valid MCAP file of what a crashed writer left.

A run killed half-way (SIGKILL, power loss) leaves a file without summary or footer,
usually ending inside a chunk. :func:`recover` reads records in file order up to the
first one that is incomplete or corrupt (a chunk whose CRC or decompression fails),
and writes a new, finished file with: the Header, every Metadata and Attachment record,
every Schema and Channel (ids kept), every message of every complete chunk (and of
messages outside chunks), plus a ``diffbot-mj/recovered`` metadata record saying what
was kept and what was dropped. A finished file is copied record by record (nothing is
dropped). The source is never modified.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema

from .mcapfile import MAGIC, McapFile


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` kept."""

    complete: bool           # the source had its footer: nothing was lost
    chunks: int              # complete chunks copied
    messages: int
    metadata: int
    attachments: int
    bytes_read: int          # up to the end of the last good record
    bytes_dropped: int       # after it
    last_log_time_ns: int | None
    stopped_because: str


def _records(buf: memoryview):
    """(offset, opcode, body) of each complete record; stops at the first incomplete one."""
    pos = len(MAGIC)
    n = len(buf)
    while pos + 9 <= n:
        opcode, length = struct.unpack_from("<BQ", buf, pos)
        if pos + 9 + length > n:
            return pos, f"record at byte {pos} (opcode 0x{opcode:02x}) is cut short"
        yield pos, opcode, buf[pos + 9:pos + 9 + length]
        pos += 9 + length
    return pos, "end of file" if pos == n else f"{n - pos} trailing bytes, not a whole record header"


def _chunk_records(chunk: Chunk):
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "lz4":
        import lz4.frame
        data = lz4.frame.decompress(chunk.data)
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk uncompressed size {len(data)} != {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    out = []
    mv = memoryview(data)
    pos = 0
    while pos < len(mv):
        opcode, length = struct.unpack_from("<BQ", mv, pos)
        if pos + 9 + length > len(mv):
            raise ValueError("record inside the chunk is cut short")
        out.append((opcode, mv[pos + 9:pos + 9 + length]))
        pos += 9 + length
    return out


def _parse(opcode: int, body: memoryview):
    s = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(s, len(body))
    cls = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata,
           Opcode.ATTACHMENT: Attachment, Opcode.CHUNK: Chunk}.get(opcode)
    return cls.read(s) if cls else None


def recover(src, dst) -> RecoveryReport:
    """Write the complete part of ``src`` (an MCAP file, finished or cut short) to ``dst`` as a finished file."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("recover: dst must differ from src")
    data = src.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{src}: not an MCAP file (no magic)")
    buf = memoryview(data)
    header = Header(profile="", library="")
    out: McapFile | None = None
    pending = []  # records seen before the Header is known (none in a valid file)
    stats = {"chunks": 0, "messages": 0, "metadata": 0, "attachments": 0}
    last_t = None
    complete = False
    stopped = "end of file"
    good_end = len(MAGIC)
    schemas_done: set[int] = set()
    channels_done: set[int] = set()
    it = _records(buf)

    def emit(r):
        nonlocal last_t
        if isinstance(r, Schema):
            if r.id not in schemas_done:
                out.add_schema(r.name, r.encoding, r.data, schema_id=r.id)
                schemas_done.add(r.id)
        elif isinstance(r, Channel):
            if r.id not in channels_done:
                out.add_channel(r.topic, r.message_encoding, r.schema_id, r.metadata, channel_id=r.id)
                channels_done.add(r.id)
        elif isinstance(r, Metadata):
            out.add_metadata(r.name, r.metadata)
            stats["metadata"] += 1
        elif isinstance(r, Attachment):
            out.add_attachment(r.name, r.media_type, r.data, r.log_time, r.create_time)
            stats["attachments"] += 1
        elif isinstance(r, Message):
            if r.channel_id not in channels_done:
                return  # a message on a channel whose record was lost cannot be decoded
            out.add_message(r.channel_id, r.log_time, r.data, r.publish_time, r.sequence)
            stats["messages"] += 1
            last_t = r.log_time if last_t is None else max(last_t, r.log_time)

    tmp = dst.with_name(dst.name + ".partial")
    try:
        while True:
            try:
                pos, opcode, body = next(it)
            except StopIteration as stop:
                if stop.value:
                    _, stopped = stop.value
                break
            if opcode == Opcode.FOOTER:
                complete = True
                stopped = "footer"
                good_end = pos + 9 + len(body)
                break
            if opcode == Opcode.DATA_END:
                good_end = pos + 9 + len(body)
                complete = True  # the data section is whole; the summary is rebuilt anyway
                stopped = "data end"
                break
            try:
                rec = _parse(opcode, body)
                inner = None
                if isinstance(rec, Chunk):
                    inner = [_parse(op, b) for op, b in _chunk_records(rec)]
            except Exception as e:  # noqa: BLE001 - a corrupt record ends the recovery
                stopped = f"record at byte {pos} (opcode 0x{opcode:02x}) is corrupt: {e}"
                break
            good_end = pos + 9 + len(body)
            if isinstance(rec, Header):
                header = rec
                out = McapFile(tmp, chunk_span_ns=None, profile=header.profile, library=header.library)
                for r in pending:
                    emit(r)
                continue
            if out is None:
                out = McapFile(tmp, chunk_span_ns=None, profile="", library="")
            if inner is not None:
                for r in inner:
                    if r is not None:
                        emit(r)
                stats["chunks"] += 1
            elif rec is not None:
                emit(rec)
        if out is None:
            out = McapFile(tmp, chunk_span_ns=None)
        report = RecoveryReport(complete=complete, chunks=stats["chunks"], messages=stats["messages"],
                                metadata=stats["metadata"], attachments=stats["attachments"], bytes_read=good_end,
                                bytes_dropped=len(data) - good_end if not complete else 0,
                                last_log_time_ns=last_t, stopped_because=stopped)
        out.add_metadata("diffbot-mj/recovered", {
            "source": str(src), "source_bytes": str(len(data)), "complete": str(complete),
            "chunks": str(report.chunks), "messages": str(report.messages),
            "bytes_dropped": str(report.bytes_dropped),
            "last_log_time_ns": "" if last_t is None else str(last_t), "stopped_because": stopped})
        out.finish()
        os.replace(tmp, dst)
    except BaseException:
        if out is not None:
            out.abandon()
        tmp.unlink(missing_ok=True)
        raise
    return report
