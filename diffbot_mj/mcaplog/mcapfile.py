"""A small chunked MCAP writer built for streaming a simulation.

Why not ``mcap.writer.Writer``: it costs ~6 us per message and keeps schema and
channel records inside chunks. This writer

* writes Header, Metadata, Attachments, Schemas and Channels *outside* chunks,
  straight to the file as soon as they are known (so a file cut anywhere still
  has them: see :mod:`.recover`);
* writes every record with an unbuffered ``os.write`` the moment it is complete,
  so a SIGKILL loses only the chunk being filled;
* takes fixed-size messages in vectorised blocks (:meth:`McapFile.add_block`:
  rows of bytes packed by numpy), ~0.1 us per message;
* cuts chunks by size *and* by log-time span, so chunk boundaries are
  deterministic (the same run gives the same file) and a slowly streamed run
  still reaches the disk every ``chunk_span_ns`` of log time.

The record encodings (Chunk, ChunkIndex, Statistics, ...) are the ``mcap``
package's own classes; only Message and MessageIndex records are packed here.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections import defaultdict
from typing import Mapping

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
MSG_HEAD_LEN = _MSG_HEAD.size  # 31


def _record_bytes(record) -> bytes:
    b = RecordBuilder()
    record.write(b)
    return b.end()


class McapFile:
    """Chunked, zstd-compressed MCAP file writer (append-only, unbuffered).

    Args:
        path: output file (truncated).
        chunk_size: uncompressed bytes after which a chunk is closed.
        chunk_span_ns: log-time span after which a chunk is closed (None: size only).
        zstd_level: zstandard level for chunks.
        profile, library: Header fields.
    """

    def __init__(self, path, *, chunk_size: int = 1 << 20, chunk_span_ns: int | None = 1_000_000_000,
                 zstd_level: int = 3, profile: str = "", library: str = "diffbot-mj") -> None:
        self.path = os.fspath(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0
        self._closed = False
        self.chunk_size = int(chunk_size)
        self.chunk_span_ns = None if chunk_span_ns is None else int(chunk_span_ns)
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._n_messages = 0
        self._t_min: int | None = None
        self._t_max = 0
        # the chunk being filled
        self._buf = bytearray()
        self._idx: dict[int, list[tuple[int, int]]] = defaultdict(list)  # single messages: (log time, offset)
        self._blocks: dict[tuple, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)  # layout -> rows
        self._chunk_t0: int | None = None
        self._chunk_t1 = 0
        self._chunk_n = 0
        self._write(MAGIC)
        self._write(_record_bytes(Header(profile=profile, library=library)))

    # ------------------------------------------------------------------ io
    def _write(self, data) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return self._n_messages + self._chunk_n

    # -------------------------------------------------- records outside chunks
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        rec = _record_bytes(Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()}))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec), name=name))
        self._write(rec)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0, create_time: int = 0) -> None:
        rec = _record_bytes(Attachment(create_time=int(create_time), log_time=int(log_time), name=name,
                                       media_type=media_type, data=bytes(data)))
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._pos, length=len(rec), log_time=int(log_time), create_time=int(create_time),
            data_size=len(data), name=name, media_type=media_type))
        self._write(rec)

    def add_schema(self, name: str, encoding: str, data: bytes, schema_id: int | None = None) -> int:
        sid = len(self._schemas) + 1 if schema_id is None else int(schema_id)
        if sid in self._schemas or sid == 0:
            raise ValueError(f"schema id {sid} is taken")
        s = Schema(id=sid, name=name, encoding=encoding, data=bytes(data))
        self._schemas[sid] = s
        self._write(_record_bytes(s))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str] | None = None, channel_id: int | None = None) -> int:
        cid = len(self._channels) + 1 if channel_id is None else int(channel_id)
        if cid in self._channels:
            raise ValueError(f"channel id {cid} is taken")
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f"channel {topic!r}: unknown schema id {schema_id}")
        c = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=int(schema_id),
                    metadata=dict(metadata or {}))
        self._channels[cid] = c
        self._write(_record_bytes(c))
        return cid

    # ------------------------------------------------------------ messages
    def _before(self, t_first: int, t_last: int) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the MCAP file is already finished")
        if self._chunk_n and self.chunk_span_ns is not None and t_last - self._chunk_t0 >= self.chunk_span_ns:
            self.flush_chunk()
        if self._chunk_t0 is None:
            self._chunk_t0 = t_first
        else:
            self._chunk_t0 = min(self._chunk_t0, t_first)
        self._chunk_t1 = max(self._chunk_t1, t_last)

    def _after(self) -> None:
        if len(self._buf) >= self.chunk_size:
            self.flush_chunk()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
                    sequence: int = 0) -> None:
        """One message (any size); publish time defaults to the log time."""
        log_time = int(log_time)
        self._before(log_time, log_time)
        off = len(self._buf)
        self._buf += _MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time,
                                    log_time if publish_time is None else int(publish_time))
        self._buf += data
        self._idx[channel_id].append((log_time, off))
        self._chunk_n += 1
        self._after()

    def add_block(self, log_times: np.ndarray, rows: np.ndarray, channel_ids, msg_offsets) -> None:
        """Fixed-size messages, already packed: ``rows[k]`` is the bytes of one or more whole
        Message records at ``log_times[k]``; message j of a row starts at ``msg_offsets[j]``
        and is on ``channel_ids[j]`` (see :class:`BlockPacker`)."""
        n = len(log_times)
        if n == 0:
            return
        t = np.asarray(log_times, dtype=np.uint64)
        self._before(int(t[0]), int(t[-1]))
        base = len(self._buf)
        width = rows.shape[1]
        self._buf += rows.tobytes()
        row_off = base + np.arange(n, dtype=np.uint64) * np.uint64(width)
        self._blocks[(tuple(channel_ids), tuple(msg_offsets))].append((t, row_off))
        self._chunk_n += n * len(channel_ids)
        self._after()

    def flush_chunk(self) -> None:
        """Close the chunk being filled (if it has messages) and write it and its message indexes."""
        if not self._chunk_n:
            return
        raw = bytes(self._buf)
        comp = self._zstd.compress(raw)
        chunk = Chunk(message_start_time=self._chunk_t0, message_end_time=self._chunk_t1,
                      uncompressed_size=len(raw), uncompressed_crc=zlib.crc32(raw), compression="zstd", data=comp)
        chunk_rec = _record_bytes(chunk)
        chunk_start = self._pos
        index_parts = []
        offsets = {}
        pos = chunk_start + len(chunk_rec)
        per_channel: dict[int, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
        for cid, pairs in self._idx.items():
            a = np.asarray(pairs, dtype=np.uint64).reshape(-1, 2)
            per_channel[cid].append((a[:, 0], a[:, 1]))
        for (cids, mos), parts in self._blocks.items():
            t_all = np.concatenate([p[0] for p in parts])
            r_all = np.concatenate([p[1] for p in parts])
            for cid, mo in zip(cids, mos):
                per_channel[cid].append((t_all, r_all + np.uint64(mo)))
        for cid in sorted(per_channel):
            parts = per_channel[cid]
            times = np.concatenate([p[0] for p in parts])
            offs = np.concatenate([p[1] for p in parts])
            order = np.lexsort((offs, times))
            pairs = np.empty((len(times), 2), dtype="<u8")
            pairs[:, 0] = times[order]
            pairs[:, 1] = offs[order]
            body = pairs.tobytes()
            rec = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body)) + body
            offsets[cid] = pos
            pos += len(rec)
            index_parts.append(rec)
            self._counts[cid] += len(times)
        index_bytes = b"".join(index_parts)
        self._write(chunk_rec + index_bytes)  # one write: the chunk and its indexes land together
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start, chunk_length=len(chunk_rec), message_index_offsets=offsets,
            message_index_length=len(index_bytes), compression="zstd", compressed_size=len(comp),
            uncompressed_size=len(raw)))
        self._n_messages += self._chunk_n
        self._t_min = self._chunk_t0 if self._t_min is None else min(self._t_min, self._chunk_t0)
        self._t_max = max(self._t_max, self._chunk_t1)
        self._buf = bytearray()
        self._idx = defaultdict(list)
        self._blocks = defaultdict(list)
        self._chunk_t0 = None
        self._chunk_t1 = 0
        self._chunk_n = 0

    # --------------------------------------------------------------- finish
    def finish(self) -> None:
        """Last chunk, DataEnd, summary (schemas, channels, statistics, indexes), footer, magic."""
        if self._closed:
            return
        self.flush_chunk()
        self._write(_record_bytes(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode, records):
            if not records:
                return
            start = b.count
            for r in records:
                r.write(b)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=b.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            message_count=self._n_messages, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes), message_start_time=self._t_min or 0,
            message_end_time=self._t_max, channel_message_counts=dict(self._counts))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        footer = _record_bytes(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                      summary_crc=crc))
        self._write(summary + footer + MAGIC)
        self._closed = True
        os.close(self._fd)

    def abandon(self) -> None:
        """Close the file descriptor without finishing (what a crash leaves; for tests)."""
        if not self._closed:
            self._closed = True
            os.close(self._fd)


class BlockPacker:
    """Packs rows of float64 values into fixed-size protobuf Message records.

    Every message is a protobuf message whose fields are all ``double`` (wire type 1,
    8 bytes), written in field-number order, every field present: its size is fixed,
    so a whole row of messages (one per channel, same log time) is a fixed byte
    pattern into which times and values are scattered by numpy, for one row
    (streaming) or for n rows at once (a finished trajectory).

    Args:
        channels: ``[(channel_id, n_fields), ...]`` in row order.
    """

    def __init__(self, channels: list[tuple[int, int]]) -> None:
        self.channel_ids = [c for c, _ in channels]
        template = bytearray()
        t_pos: list[int] = []
        v_pos: list[int] = []
        self.msg_offsets: list[int] = []
        for cid, nf in channels:
            payload = bytearray()
            value_at = []
            for f in range(1, nf + 1):
                payload += _varint((f << 3) | 1)
                value_at.append(len(payload))
                payload += b"\0" * 8
            start = len(template)
            self.msg_offsets.append(start)
            template += _MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(payload), cid, 0, 0, 0)
            t_pos += [start + 15 + i for i in range(16)]
            v_pos += [start + MSG_HEAD_LEN + a + i for a in value_at for i in range(8)]
            template += payload
        self.width = len(template)
        self.n_values = len(v_pos) // 8
        self._template = np.frombuffer(bytes(template), dtype=np.uint8)
        self._t_pos = np.asarray(t_pos, dtype=np.intp)
        self._v_pos = np.asarray(v_pos, dtype=np.intp)
        self._n_msgs = len(channels)

    def pack(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """``t_ns`` (n,) uint64, ``values`` (n, n_values) float64 -> (n, width) uint8."""
        t = np.ascontiguousarray(t_ns, dtype="<u8").reshape(-1)
        v = np.ascontiguousarray(values, dtype="<f8").reshape(len(t), self.n_values)
        rows = np.repeat(self._template[None, :], len(t), axis=0)
        tb = np.repeat(t.view(np.uint8).reshape(-1, 1, 8), 2 * self._n_msgs, axis=1).reshape(len(t), -1)
        rows[:, self._t_pos] = tb
        rows[:, self._v_pos] = v.view(np.uint8).reshape(len(t), -1)
        return rows


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)
