"""The run log's MCAP file, written from ``mcap.records`` (the mcap library's own record definitions), crash-safe,
with a batch path for numeric rows.

* :class:`RunWriter` lays out the file as ``mcap.writer.Writer`` does (zstd chunks with CRCs, message
  indexes, a data-section CRC, the summary with its statistics, indexes and offsets) and writes every
  record with the record classes' own ``write``: the bytes are the Writer's, call for call
  (tests/test_mcap_writer.py writes the same calls through ``mcap.writer.Writer`` and compares).
  It is written here rather than through the Writer because the Writer has one public way in for
  a message, ``add_message``, at 5-6 us a message (benchmarks/bench_mcap.py prints it), which for the
  ~85 000 messages of a fig10 log is about a fifth of the MuJoCo simulation time on its own.
* The file is a :class:`DirectFile` (:mod:`.directfile`): no user-space buffer, so every record written
  outside a chunk (Header, Metadata, Attachments, each closed chunk and its message indexes) is in the OS
  the moment it is written. A SIGKILL loses only the open chunk (``diffbot recover`` keeps the rest).
* Chunks are cut at ``chunk_size`` uncompressed message bytes or ``chunk_span_ns`` of log time,
  whichever comes first. The cut points depend only on the messages, not on how they arrive, so the
  same run gives the same file, and a run streamed slowly still reaches the disk every
  ``chunk_span_ns`` of simulated time.
* :meth:`RunWriter.add_rows` takes fixed-size numeric Message records packed by numpy
  (:class:`RowPacker`, :mod:`.rowpacker`) for many log times at once: one write of the rows into the open
  chunk and one block of (time, offset) entries shared by the packer's channels, written as each channel's
  ``MessageIndex`` when the chunk closes.
* Sinks (:class:`Sink`, e.g. the live WebSocket stream of :mod:`diffbot_mj.live`) get every
  schema, channel and message after the file has them: the same channels and the same
  message bytes, and nothing they do changes the file.
"""

from __future__ import annotations

import os
import zlib
from typing import Mapping, Protocol, Sequence

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

from ._directfile import DirectFile
from ._rowpacker import RowPacker


__all__ = ["MAGIC", "DirectFile", "Sink", "RunWriter", "RowPacker"]


MAGIC = b"\x89MCAP0\r\n"  # the MCAP specification's magic, at both ends of the file


class Sink(Protocol):
    """What else receives a run log's records besides the MCAP file (in file order)."""

    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None: ...

    def add_channel(self, channel_id: int, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> None: ...

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None: ...

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: "RowPacker") -> None:
        """``rows[k]``: Message records (:class:`RowPacker`); channel j's payload is ``rows[k, a:b]`` with
        ``a, b = packer.payload_spans[j]``."""

    def finish(self) -> None: ...


class _OpenIndex:
    """One channel's message index in the open chunk: single (time, offset) entries or blocks of rows."""

    def __init__(self, channel_id: int) -> None:
        self.channel_id = channel_id
        self.single: list[tuple[int, int]] = []
        self.blocks: list[tuple[np.ndarray, np.ndarray]] | None = None  # shared by a packer's channels
        self.msg_offset = 0

    def record(self) -> MessageIndex:
        if self.blocks is None:
            return MessageIndex(channel_id=self.channel_id, records=self.single)
        t = np.concatenate([b[0] for b in self.blocks]).tolist()
        off = (np.concatenate([b[1] for b in self.blocks]) + np.uint64(self.msg_offset)).tolist()
        return MessageIndex(channel_id=self.channel_id, records=list(zip(t, off)))


class RunWriter:
    """An MCAP file as ``mcap.writer.Writer`` writes it (zstd chunks, CRCs, summary, statistics, indexes).

    Args:
        path: output file (truncated).
        chunk_size: uncompressed message bytes after which a chunk is closed.
        chunk_span_ns: log-time span after which a chunk is closed (None: size only).
        profile, library: Header fields.
        sinks: more receivers of every schema, channel and message (:class:`Sink`).
    """

    def __init__(self, path, *, chunk_size: int = 1 << 20, chunk_span_ns: int | None = 1_000_000_000,
                 profile: str = "", library: str = "diffbot-mj", sinks: Sequence[Sink] = ()) -> None:
        if not chunk_size > 0:
            raise ValueError(f"chunk_size = {chunk_size!r} bytes: must be > 0")
        if chunk_span_ns is not None and not chunk_span_ns > 0:
            raise ValueError(f"chunk_span_ns = {chunk_span_ns!r}: must be > 0 (or None)")
        self.path = os.fspath(path)
        self.chunk_size = int(chunk_size)
        self.chunk_span_ns = None if chunk_span_ns is None else int(chunk_span_ns)
        self._file = DirectFile(self.path)
        # DataEnd carries the CRC of the whole data section, the one check that covers records without a
        # CRC of their own (Header, Metadata)
        self._data_crc = 0
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._row_channels: set[int] = set()
        self._single_channels: set[int] = set()
        self._chunk = RecordBuilder()          # the open chunk's records, uncompressed
        self._index: dict[int, _OpenIndex] = {}  # its message indexes, in the order of each channel's first message
        self._chunk_msgs = 0
        self._chunk_t = (0, 0)
        self._open_bytes = 0
        self._open_t0: int | None = None
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._counts: dict[int, int] = {}      # messages per channel, in the order of each channel's first message
        self._n_messages = 0
        self._t_range = (0, 0)
        self._n_chunks = 0
        self._finished = False
        self._sinks = tuple(sinks)
        self._write(MAGIC)
        self._records(Header(profile=profile, library=library))

    # ------------------------------------------------------------------ state
    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def message_count(self) -> int:
        return self._n_messages

    @property
    def chunk_count(self) -> int:
        """Chunks closed so far (on disk)."""
        return self._n_chunks

    def _check_open(self) -> None:
        if self._finished:
            raise ValueError(f"{self.path}: the MCAP file is already finished")

    def _write(self, data: bytes) -> None:
        """Into the data section (and its CRC)."""
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._file.write(data)

    def _records(self, *recs) -> int:
        """Write records to the file now; returns the length written [bytes]."""
        rb = RecordBuilder()
        for r in recs:
            r.write(rb)
        data = rb.end()
        self._write(data)
        return len(data)

    # -------------------------------------------------- records outside chunks
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._check_open()
        offset = self._file.tell()
        n = self._records(Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()}))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=n, name=name))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0,
                       create_time: int = 0) -> None:
        self._check_open()
        offset = self._file.tell()
        rec = Attachment(create_time=int(create_time), log_time=int(log_time), name=name, media_type=media_type,
                         data=bytes(data))
        n = self._records(rec)
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=n, create_time=rec.create_time, log_time=rec.log_time, data_size=len(rec.data),
            name=name, media_type=media_type))

    # ---------------------------------------------- schemas and channels (in the open chunk)
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check_open()
        sid = len(self._schemas) + 1
        rec = Schema(id=sid, name=name, encoding=encoding, data=bytes(data))
        self._schemas[sid] = rec
        rec.write(self._chunk)
        for k in self._sinks:
            k.add_schema(sid, name, encoding, bytes(data))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str] | None = None) -> int:
        self._check_open()
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f"channel {topic!r}: unknown schema id {schema_id}")
        cid = len(self._channels) + 1
        rec = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=int(schema_id),
                      metadata=dict(metadata or {}))
        self._channels[cid] = rec
        rec.write(self._chunk)
        for k in self._sinks:
            k.add_channel(cid, topic, message_encoding, int(schema_id), dict(metadata or {}))
        return cid

    # ------------------------------------------------------------ messages
    def _before(self, t_first: int, t_last: int) -> None:
        self._check_open()
        if (self._open_t0 is not None and self.chunk_span_ns is not None
                and t_last - self._open_t0 >= self.chunk_span_ns):
            self.flush_chunk()
        self._open_t0 = t_first if self._open_t0 is None else min(self._open_t0, t_first)

    def _after(self, nbytes: int, n: int, t0: int, t1: int) -> None:
        self._chunk_t = (t0, t1) if self._chunk_msgs == 0 else (min(self._chunk_t[0], t0), max(self._chunk_t[1], t1))
        self._t_range = (t0, t1) if self._n_messages == 0 else (min(self._t_range[0], t0), max(self._t_range[1], t1))
        self._chunk_msgs += n
        self._n_messages += n
        self._open_bytes += nbytes
        if self._open_bytes >= self.chunk_size:
            self.flush_chunk()

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """One message (any size); publish time = log time, sequence 0."""
        if channel_id in self._row_channels:
            raise ValueError(f"channel {channel_id} takes rows (add_rows), not single messages")
        if channel_id not in self._channels:
            raise ValueError(f"unknown channel id {channel_id}")
        log_time = int(log_time)
        self._before(log_time, log_time)
        self._single_channels.add(channel_id)
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = _OpenIndex(channel_id)
            self._counts.setdefault(channel_id, 0)
        start = self._chunk.count
        idx.single.append((log_time, start))
        Message(channel_id=channel_id, log_time=log_time, data=data, publish_time=log_time, sequence=0).write(
            self._chunk)
        self._counts[channel_id] += 1
        self._after(self._chunk.count - start, 1, log_time, log_time)
        for k in self._sinks:
            k.add_message(channel_id, log_time, data)

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: "RowPacker") -> None:
        """``rows[k]`` (from :meth:`RowPacker.pack`): one message of every channel of ``packer`` at ``log_times[k]``."""
        n = len(log_times)
        if n == 0:
            return
        t = np.ascontiguousarray(log_times, dtype=np.uint64)
        t0, t1 = int(t[0]), int(t[-1])
        self._before(t0, t1)
        cids = packer.channel_ids
        if not self._row_channels.issuperset(cids):
            if self._single_channels.intersection(cids):
                raise ValueError("a channel takes either rows or single messages")
            unknown = [c for c in cids if c not in self._channels]
            if unknown:
                raise ValueError(f"unknown channel ids {unknown}")
            self._row_channels.update(cids)
        width = rows.shape[1]
        base = self._chunk.count
        self._chunk.write(np.ascontiguousarray(rows).data)
        row_off = np.uint64(base) + np.arange(n, dtype=np.uint64) * np.uint64(width)
        first = self._index.get(cids[0])
        if first is None:  # the packer's first rows in this chunk: its channels' indexes, in row order
            blocks: list = []
            for cid, mo in zip(cids, packer.msg_offsets):
                idx = self._index[cid] = _OpenIndex(cid)
                idx.blocks, idx.msg_offset = blocks, mo
                self._counts.setdefault(cid, 0)
        else:
            blocks = first.blocks
        blocks.append((t, row_off))
        for cid in cids:
            self._counts[cid] += n
        self._after(rows.nbytes, n * len(cids), t0, t1)
        for k in self._sinks:
            k.add_rows(t, rows, packer)

    def flush_chunk(self) -> None:
        """Close the open chunk (if it has messages): it and its message indexes go to the file now."""
        if self._open_t0 is None:
            return
        data = self._chunk.end()
        compressed = zstandard.compress(data)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=self._chunk_t[0],
                      message_end_time=self._chunk_t[1], uncompressed_crc=zlib.crc32(data),
                      uncompressed_size=len(data))
        start = self._file.tell()
        rb = RecordBuilder()
        chunk.write(rb)
        chunk_len = rb.count
        offsets = {}
        for cid, idx in self._index.items():
            offsets[cid] = start + rb.count
            idx.record().write(rb)
        self._write(rb.end())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=start, chunk_length=chunk_len, message_index_offsets=offsets,
            message_index_length=self._file.tell() - start - chunk_len, compression=chunk.compression,
            compressed_size=len(compressed), uncompressed_size=chunk.uncompressed_size))
        self._index = {}
        self._chunk_msgs = 0
        self._n_chunks += 1
        self._open_bytes = 0
        self._open_t0 = None

    # --------------------------------------------------------------- finish
    def finish(self, last_metadata: tuple[str, Mapping[str, str]] | None = None) -> None:
        """Close the last chunk, then ``last_metadata`` (name, data) if given, then DataEnd, summary, footer."""
        if self._finished:
            return
        self.flush_chunk()
        if last_metadata is not None:
            self.add_metadata(*last_metadata)
        self._finished = True
        try:
            self._records(DataEnd(data_section_crc=self._data_crc))
            self._summary()
        finally:
            self._file.close()
            for k in self._sinks:
                k.finish()

    def _summary(self) -> None:
        """The summary section (schemas, channels, statistics, chunk/attachment/metadata indexes, their offsets)
        and the footer, as ``mcap.writer.Writer.finish`` lays them out."""
        start = self._file.tell()
        rb = RecordBuilder()
        groups = []

        def group(opcode, recs) -> None:
            g0 = rb.count
            for r in recs:
                r.write(rb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=start + g0, group_length=rb.count - g0))

        stats = Statistics(message_count=self._n_messages, schema_count=len(self._schemas),
                           channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
                           metadata_count=len(self._metadata_indexes), chunk_count=self._n_chunks,
                           message_start_time=self._t_range[0], message_end_time=self._t_range[1],
                           channel_message_counts=dict(self._counts))
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = start + rb.count
        for g in groups:
            g.write(rb)
        summary = rb.end()
        # the footer's CRC covers the summary and the footer's own fields before the CRC
        probe = RecordBuilder()
        Footer(summary_start=start, summary_offset_start=offsets_start, summary_crc=0).write(probe)
        crc = zlib.crc32(probe.end()[:-4], zlib.crc32(summary))
        rb = RecordBuilder()
        Footer(summary_start=start, summary_offset_start=offsets_start, summary_crc=crc).write(rb)
        self._file.write(summary + rb.end() + MAGIC)

    def abandon(self) -> None:
        """Close the file without finishing it (what a crash leaves; for tests of recover)."""
        self._finished = True
        self._file.close()
