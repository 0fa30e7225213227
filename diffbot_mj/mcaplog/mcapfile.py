"""The run log's MCAP file: ``mcap.writer.Writer``, made crash-safe, with a batch path for numeric rows.

* The Writer writes to a :class:`DirectFile`: no user-space buffer, so every record the
  Writer hands its stream (Header, Metadata, Attachments, each closed chunk and its
  message indexes) is in the OS the moment ``write`` returns. A SIGKILL loses only the
  chunk the Writer is still building in memory (``diffbot recover`` keeps the rest).
* Chunks are cut here with ``Writer.flush()``, not by the Writer's own size check (it is
  given an unreachable ``chunk_size``): at ``chunk_size`` uncompressed message bytes or
  ``chunk_span_ns`` of log time, whichever comes first. The cut points depend only on
  the messages, not on how they arrive, so the same run gives the same file, and a run
  streamed slowly still reaches the disk every ``chunk_span_ns`` of simulated time.
* :meth:`RunWriter.add_rows` takes fixed-size numeric messages packed by numpy
  (:class:`RowPacker`) for many log times at once. ``Writer.add_message`` costs ~5 us a
  message (benchmarks/bench_mcap.py measures it), which for the ~680 000 messages of a
  fig10 log with one topic per group was more than half of the MuJoCo simulation time (now
  ~85 000: one message per robot per sample); the batch path appends the
  packed rows to the Writer's open chunk and updates its message indexes and statistics
  in bulk (~0.2 us a message). It uses two private attributes of ``mcap.writer.Writer``
  (pinned, ``mcap==1.6.0``); if they are missing, every row goes through
  ``Writer.add_message`` instead: the file is byte for byte the same
  (tests/test_mcap_writer.py), only slower.
* Sinks (:class:`Sink`, e.g. the live WebSocket stream of :mod:`diffbot_mj.live`) get every
  schema, channel and message after the file has them: the same channels and the same
  message bytes, and nothing they do changes the file.
"""

from __future__ import annotations

import os
import struct
from typing import Mapping, Protocol, Sequence

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer


__all__ = ["MESSAGE_HEAD", "DirectFile", "Sink", "RunWriter", "RowPacker"]


MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_NEVER = 1 << 62  # the Writer's own chunk size: chunks are cut by RunWriter


class DirectFile:
    """A write-only file without a user-space buffer (what ``mcap.writer.Writer`` writes to).

    Args:
        path: truncated or created.
    """

    def __init__(self, path) -> None:
        self.path = os.fspath(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        n_total = len(view)
        while view:
            try:
                n = os.write(self._fd, view)
            except OSError as e:             # name the file (a full disk's ENOSPC carries no path)
                raise OSError(e.errno, e.strerror, self.path) from None
            view = view[n:]
        self._pos += n_total
        return n_total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here (fsync is not asked for: a killed process, not a lost disk)."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    @property
    def closed(self) -> bool:
        return self._fd < 0


class _RowBlocks:
    """The (log time, row offset) blocks of one packer in the open chunk, shared by its channels' indexes."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, np.ndarray]] = []
        self.rows = 0
        self._joined: tuple[np.ndarray, np.ndarray] | None = None

    def add(self, log_times: np.ndarray, row_offsets: np.ndarray) -> None:
        self.parts.append((log_times, row_offsets))
        self.rows += len(log_times)
        self._joined = None

    def joined(self) -> tuple[np.ndarray, np.ndarray]:
        if self._joined is None:
            self._joined = (np.concatenate([t for t, _ in self.parts]), np.concatenate([o for _, o in self.parts]))
        return self._joined


class _RowIndex(MessageIndex):
    """The message index of a channel fed by :meth:`RunWriter.add_rows`.

    Written with the same bytes as ``MessageIndex.write`` (one (time, offset) entry per
    message, in the order added), from the packer's shared blocks plus this channel's
    offset in a row, in one ``tobytes`` instead of two ``struct.pack`` calls per entry.
    """

    def __init__(self, channel_id: int, blocks: _RowBlocks, msg_offset: int) -> None:
        super().__init__(channel_id=channel_id, records=[])
        self.blocks = blocks
        self.msg_offset = np.uint64(msg_offset)

    def write(self, stream) -> None:
        if self.records:
            raise RuntimeError(f"channel {self.channel_id}: single messages and rows on one channel")
        t, off = self.blocks.joined()
        pairs = np.empty((len(t), 2), dtype="<u8")
        pairs[:, 0] = t
        pairs[:, 1] = off + self.msg_offset
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(pairs.nbytes)
        stream.write(pairs.tobytes())
        stream.finish_record()


class Sink(Protocol):
    """What else receives a run log's records besides the MCAP file (in file order)."""

    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None: ...

    def add_channel(self, channel_id: int, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> None: ...

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None: ...

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: "RowPacker") -> None:
        """``rows[k]``: Message records (:class:`RowPacker`); payload j is ``rows[k, a + MESSAGE_HEAD.size:b]``
        with ``a, b = packer.msg_offsets[j], packer.msg_ends[j]``."""

    def finish(self) -> None: ...


class RunWriter:
    """An MCAP file written by ``mcap.writer.Writer`` (zstd chunks, CRCs, summary, statistics, indexes).

    Args:
        path: output file (truncated).
        chunk_size: uncompressed message bytes after which a chunk is closed.
        chunk_span_ns: log-time span after which a chunk is closed (None: size only).
        profile, library: Header fields.
        batch: use the batch path of :meth:`add_rows` if this mcap version allows it
            (False: every message through ``Writer.add_message``; for tests and the benchmark).
        sinks: more receivers of every schema, channel and message (:class:`Sink`).
    """

    def __init__(self, path, *, chunk_size: int = 1 << 20, chunk_span_ns: int | None = 1_000_000_000,
                 profile: str = "", library: str = "diffbot-mj", batch: bool = True,
                 sinks: Sequence[Sink] = ()) -> None:
        if not chunk_size > 0:
            raise ValueError(f"chunk_size = {chunk_size!r} bytes: must be > 0")
        if chunk_span_ns is not None and not chunk_span_ns > 0:
            raise ValueError(f"chunk_span_ns = {chunk_span_ns!r}: must be > 0 (or None)")
        self.path = os.fspath(path)
        self.chunk_size = int(chunk_size)
        self.chunk_span_ns = None if chunk_span_ns is None else int(chunk_span_ns)
        self._file = DirectFile(self.path)
        # enable_data_crcs: DataEnd carries the CRC of the whole data section, the one check that covers
        # records without a CRC of their own (Header, Metadata, Attachments: this library writes their CRC as 0)
        self._w = Writer(self._file, chunk_size=_NEVER, compression=CompressionType.ZSTD, enable_crcs=True,
                         enable_data_crcs=True)
        self._w.start(profile=profile, library=library)
        # the batch path's view of the Writer's open chunk and statistics (see the module doc)
        cb = getattr(self._w, "_Writer__chunk_builder", None)
        st = getattr(self._w, "_Writer__statistics", None)
        self.batch = bool(batch) and all(hasattr(cb, a) for a in (
            "record_writer", "message_indices", "num_messages", "message_start_time", "message_end_time")) and all(
            hasattr(st, a) for a in ("message_count", "channel_message_counts", "message_start_time",
                                     "message_end_time"))
        self._cb, self._st = cb, st
        self._schemas: dict[int, str] = {}
        self._channels: dict[int, str] = {}
        self._row_channels: set[int] = set()
        self._single_channels: set[int] = set()
        self._open_bytes = 0
        self._open_t0: int | None = None
        self._open_blocks: list[tuple[list[int], _RowBlocks]] = []
        self._n_messages = 0
        self._n_chunks = 0
        self._finished = False
        self._sinks = tuple(sinks)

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

    # -------------------------------------------------- records outside chunks
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._check_open()
        self._w.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0,
                       create_time: int = 0) -> None:
        self._check_open()
        self._w.add_attachment(create_time=int(create_time), log_time=int(log_time), name=name,
                               media_type=media_type, data=bytes(data))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._check_open()
        sid = self._w.register_schema(name, encoding, bytes(data))
        self._schemas[sid] = name
        for k in self._sinks:
            k.add_schema(sid, name, encoding, bytes(data))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str] | None = None) -> int:
        self._check_open()
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f"channel {topic!r}: unknown schema id {schema_id}")
        cid = self._w.register_channel(topic, message_encoding, int(schema_id), dict(metadata or {}))
        self._channels[cid] = topic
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

    def _after(self, nbytes: int, n: int) -> None:
        self._open_bytes += nbytes
        self._n_messages += n
        if self._open_bytes >= self.chunk_size:
            self.flush_chunk()

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """One message (any size); publish time = log time."""
        if channel_id in self._row_channels:
            raise ValueError(f"channel {channel_id} takes rows (add_rows), not single messages")
        log_time = int(log_time)
        self._before(log_time, log_time)
        self._single_channels.add(channel_id)
        self._w.add_message(channel_id, log_time, data, log_time)
        self._after(MESSAGE_HEAD.size + len(data), 1)
        for k in self._sinks:
            k.add_message(channel_id, log_time, data)

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: "RowPacker") -> None:
        """``rows[k]`` (from :meth:`RowPacker.pack`): one message of every channel of ``packer`` at ``log_times[k]``."""
        n = len(log_times)
        if n == 0:
            return
        t = np.ascontiguousarray(log_times, dtype=np.uint64)
        self._before(int(t[0]), int(t[-1]))
        cids = packer.channel_ids
        if not self._row_channels.issuperset(cids):
            if self._single_channels.intersection(cids):
                raise ValueError("a channel takes either rows or single messages")
            self._row_channels.update(cids)
        if self.batch:
            self._append_rows(t, rows, packer)
        else:
            for k in range(n):
                tk = int(t[k])
                row = rows[k]
                for cid, a, b in zip(cids, packer.msg_offsets, packer.msg_ends):
                    self._w.add_message(cid, tk, row[a + MESSAGE_HEAD.size:b].tobytes(), tk)
        self._after(rows.nbytes, n * len(cids))
        for k in self._sinks:
            k.add_rows(t, rows, packer)

    def _append_rows(self, t: np.ndarray, rows: np.ndarray, packer: "RowPacker") -> None:
        """What ``Writer.add_message`` does for each message of each row, in bulk (same bytes).

        Per call, whatever the number of channels: one write of the rows, one block of
        (time, row offset) shared by the packer's channels; their per-channel message
        counts go into the Writer's statistics when the chunk closes (:meth:`flush_chunk`).
        """
        cb, st = self._cb, self._st
        n, width = rows.shape
        t0, t1 = int(t[0]), int(t[-1])
        base = cb.record_writer.count
        cb.record_writer.write(np.ascontiguousarray(rows).data)
        row_off = np.uint64(base) + np.arange(n, dtype=np.uint64) * np.uint64(width)
        first = cb.message_indices.get(packer.channel_ids[0])
        if isinstance(first, _RowIndex):
            blocks = first.blocks
        else:  # the packer's first rows in this chunk: its channels' indexes, in row order (as add_message would)
            blocks = _RowBlocks()
            for cid, mo in zip(packer.channel_ids, packer.msg_offsets):
                cb.message_indices[cid] = _RowIndex(cid, blocks, mo)
                st.channel_message_counts[cid] += 0  # its place in the Statistics record: first seen, first
            self._open_blocks.append((packer.channel_ids, blocks))
        blocks.add(t, row_off)
        m = n * len(packer.channel_ids)
        cb.message_start_time = t0 if cb.num_messages == 0 else min(cb.message_start_time, t0)
        cb.message_end_time = max(cb.message_end_time, t1)
        cb.num_messages += m
        st.message_start_time = t0 if st.message_count == 0 else min(st.message_start_time, t0)
        st.message_end_time = max(st.message_end_time, t1)
        st.message_count += m

    def flush_chunk(self) -> None:
        """Close the open chunk (if it has messages): it and its message indexes go to the file now."""
        if self._open_t0 is None:
            return
        for cids, blocks in self._open_blocks:
            for cid in cids:
                self._st.channel_message_counts[cid] += blocks.rows
        self._open_blocks = []
        self._w.flush()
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
            self._w.finish()
        finally:
            self._file.close()
            for k in self._sinks:
                k.finish()

    def abandon(self) -> None:
        """Close the file without finishing it (what a crash leaves; for tests of recover)."""
        self._finished = True
        self._file.close()


class RowPacker:
    """Packs rows of float64 values into fixed-size MCAP Message records of protobuf messages.

    A message is either flat (every field ``double``, wire type 1, 8 bytes) or grouped (every
    field a submessage of ``double`` fields, wire type 2 with a fixed length), written in
    field-number order, every field present: its size is fixed, so a whole row of messages
    (one per channel, same log time) is a fixed byte pattern into which times and values are
    scattered by numpy, for one row or for n rows at once. Decoders read it as protobuf's own
    encoding (tests/test_mcap_writer.py compares the payloads with ``SerializeToString`` of
    the message class built from the schema).

    Args:
        channels: ``[(channel_id, layout), ...]`` in row order; ``layout`` is the number of
            ``double`` fields of a flat message, or a sequence of them, one per submessage of
            a grouped message (:func:`diffbot_mj.mcaplog.records.grouped_schema`). A row's
            values are the channels' values in that order.
    """

    def __init__(self, channels: list[tuple]) -> None:
        self.channel_ids = [c[0] for c in channels]
        template = bytearray()
        t_pos: list[int] = []
        v8: list[int] = []   # byte offset of each float64 value in a row
        v4: list[int] = []   # and of each float32 value
        kinds: list[bool] = []  # per value: float32?
        self.msg_offsets: list[int] = []
        self.msg_ends: list[int] = []
        for ch in channels:
            cid, layout = ch[0], ch[1]
            single = len(ch) > 2 and ch[2] == "float"
            payload = bytearray()
            value_at: list[int] = []
            if isinstance(layout, (int, np.integer)):
                payload += _values(int(layout), single, value_at)
            else:
                for g, nf in enumerate(layout, start=1):
                    sub_at: list[int] = []
                    sub = _values(int(nf), single, sub_at)
                    payload += _varint((g << 3) | 2) + _varint(len(sub))  # field g, wire type 2 (length-delimited)
                    value_at += [len(payload) + a for a in sub_at]
                    payload += sub
            start = len(template)
            self.msg_offsets.append(start)
            template += MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(payload), cid, 0, 0, 0)
            t_pos += [start + 15 + i for i in range(16)]  # log time, then publish time
            width = 4 if single else 8
            (v4 if single else v8).extend(start + MESSAGE_HEAD.size + a + i for a in value_at for i in range(width))
            kinds += [single] * len(value_at)
            template += payload
            self.msg_ends.append(len(template))
        self.width = len(template)
        self.n_values = len(kinds)
        k = np.asarray(kinds, dtype=bool)
        self._i8 = np.flatnonzero(~k)     # value columns packed as float64, as float32
        self._i4 = np.flatnonzero(k) if k.any() else None
        self._template = np.frombuffer(bytes(template), dtype=np.uint8)
        self._t_pos = np.asarray(t_pos, dtype=np.intp)
        self._v8 = np.asarray(v8, dtype=np.intp)
        self._v4 = np.asarray(v4, dtype=np.intp)
        self._n_msgs = len(channels)

    def pack(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """``t_ns`` (n,) uint64 [ns], ``values`` (n, n_values) float64 -> (n, width) uint8 records."""
        t = np.ascontiguousarray(t_ns, dtype="<u8").reshape(-1)
        v = np.ascontiguousarray(values, dtype="<f8").reshape(len(t), self.n_values)
        rows = np.repeat(self._template[None, :], len(t), axis=0)
        tb = np.repeat(t.view(np.uint8).reshape(-1, 1, 8), 2 * self._n_msgs, axis=1).reshape(len(t), -1)
        rows[:, self._t_pos] = tb
        if self._i4 is None:
            rows[:, self._v8] = v.view(np.uint8).reshape(len(t), -1)
        else:
            rows[:, self._v8] = np.ascontiguousarray(v[:, self._i8]).view(np.uint8).reshape(len(t), -1)
            rows[:, self._v4] = np.ascontiguousarray(v[:, self._i4], dtype="<f4").view(np.uint8).reshape(len(t), -1)
        return rows


def _values(n: int, single: bool, value_at: list[int]) -> bytearray:
    """Fields 1..n, zero-valued: ``double`` (wire type 1, 8 bytes) or, if ``single``, ``float`` (wire type 5,
    4 bytes); appends each value's offset to ``value_at``."""
    out = bytearray()
    for f in range(1, n + 1):
        out += _varint((f << 3) | (5 if single else 1))
        value_at.append(len(out))
        out += b"\0" * (4 if single else 8)
    return out


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if not n:
            out.append(b)
            return bytes(out)
        out.append(b | 0x80)
