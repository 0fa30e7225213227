"""Make a valid MCAP file of what a crashed writer, or a damaged disk, left.

A run killed half-way (SIGKILL, power loss) leaves a file without summary or footer,
possibly ending inside a record; a damaged file can have a corrupt chunk anywhere.
:func:`recover` reads the source with mcap's ``StreamReader`` (``validate_crcs=True``;
every chunk is opened with ``breakup_chunk(validate_crc=True)``) and writes a new,
finished file with: the Header, every Metadata and Attachment record, every Schema and
Channel, and every message of every intact chunk, in file order. A chunk whose CRC,
decompression or records fail is skipped, and reading goes on after it:

* at the record its own length points to, if that is a record header that fits in the
  file (the chunk's data was damaged, its framing was not);
* else at the next chunk whose CRC is right, found by a byte scan. The ``mcap`` reader
  cannot resume after a framing error (it trusts every length field), so that scan is
  written here: :func:`_next_chunk`.

The output ends with a ``diffbot.run_end`` metadata record: status ``recovered``,
``chunks_kept``, ``chunks_lost`` and what the source's own ``diffbot.run_end`` said
(``original_status``, ``original_reason``, ``original_t_end_s``; empty if it had none).
It is written atomically (a temporary file beside ``dst``, then a rename); the source is
never modified.
"""

from __future__ import annotations

import io
import os
import stat
import struct
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from ..errors import UsageError, regular_input
from ._mcapfile import MAGIC, RunWriter
from ._records import RUN_END, format_time_s


__all__ = ["RecoveryReport", "recover"]


_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_FIXED = struct.Struct("<QQQI")  # message start, message end, uncompressed size, uncompressed CRC
_KNOWN_OPCODES = frozenset(int(o) for o in Opcode)


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` kept and lost.

    Attributes:
        complete: the source had its footer and no chunk was lost.
        chunks: intact chunks copied (= ``chunks_kept``).
        chunks_lost: damaged chunks: with a CRC, decompression or record error, cut short
            at the end of the file, or (for a finished source whose chunk index is
            readable) every indexed chunk not kept. A damaged stretch whose framing is lost
            is counted as one chunk unless the source's chunk index says more.
        messages, metadata, attachments: records written (the new ``diffbot.run_end``
            not counted).
        messages_unknown_channel: messages dropped because their channel record was in
            a lost chunk.
        bytes_read: bytes of the source that were read as intact records.
        bytes_dropped: the rest.
        skipped: ``(start, end)`` byte ranges of the source that were skipped.
        last_log_time_ns: the last log time kept [ns] (None: no message).
        stopped_because: why reading ended (``footer``, ``data end``, ``cut short ...``).
        original_run_end: the source's own ``diffbot.run_end`` ({} if none survived).
        altered: records a CRC says were changed, or possibly changed (a failed data-section or summary CRC
            covers every record without a CRC of its own).
        unverified: records kept that no CRC covers (a cut file has no DataEnd; a CRC of 0 means none).
        messages_lost: messages of the source not kept, where its summary's statistics tell (else None).
        metadata_lost, attachments_lost: names of the records the source's indexes list but that were not
            kept intact.
    """

    complete: bool
    chunks: int
    chunks_lost: int
    messages: int
    metadata: int
    attachments: int
    messages_unknown_channel: int
    bytes_read: int
    bytes_dropped: int
    skipped: tuple[tuple[int, int], ...]
    last_log_time_ns: int | None
    stopped_because: str
    original_run_end: dict = field(default_factory=dict)
    altered: tuple[str, ...] = ()
    unverified: tuple[str, ...] = ()
    messages_lost: int | None = None
    metadata_lost: tuple[str, ...] = ()
    attachments_lost: tuple[str, ...] = ()

    @property
    def chunks_kept(self) -> int:
        return self.chunks

    @property
    def intact(self) -> bool:
        """Nothing was lost or altered: every record of the source was kept, and every CRC it has is right."""
        return (self.complete and not self.chunks_lost and not self.skipped and not self.messages_unknown_channel
                and not self.altered and not self.metadata_lost and not self.attachments_lost
                and not self.messages_lost)


def _record_at(data: bytes, pos: int) -> tuple[int, int] | None:
    """(opcode, length) of a record header at ``pos`` that is whole inside ``data``, else None."""
    if pos + _RECORD_HEAD.size > len(data):
        return None
    opcode, length = _RECORD_HEAD.unpack_from(data, pos)
    if opcode not in _KNOWN_OPCODES or pos + _RECORD_HEAD.size + length > len(data):
        return None
    return opcode, length


def _chunk_ok_at(data: bytes, pos: int) -> bool:
    """Is there a chunk at ``pos`` whose framing fits and whose uncompressed CRC is right?"""
    head = _record_at(data, pos)
    if head is None or head[0] != Opcode.CHUNK or head[1] < _CHUNK_FIXED.size + 12:
        return False
    t0, t1, size, crc = _CHUNK_FIXED.unpack_from(data, pos + 9)
    if t0 > t1 or crc == 0 or size > 1 << 32:
        return False  # a chunk without a CRC cannot be told from noise, so it is no place to resync
    try:
        rec = next(iter(StreamReader(io.BytesIO(data[pos:pos + 9 + head[1]]), skip_magic=True,
                                     emit_chunks=True).records))
        breakup_chunk(rec, validate_crc=True)
    except Exception:  # noqa: BLE001 - any failure means: not an intact chunk
        return False
    return isinstance(rec, Chunk)


def _next_chunk(data: bytes, start: int) -> int | None:
    """Offset of the first intact chunk at or after ``start`` (a byte scan for the chunk opcode)."""
    pos = start
    marker = bytes([Opcode.CHUNK])
    while True:
        pos = data.find(marker, pos)
        if pos < 0:
            return None
        if _chunk_ok_at(data, pos):
            return pos
        pos += 1


def _kind(mode: int) -> str:
    return ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
            else "not a regular file")


def _check_paths(src: Path, dst: Path) -> bytes:
    regular_input(src, "SRC", "an MCAP file on disk")
    if not dst.is_symlink() and dst.exists() and src.resolve() == dst.resolve():
        raise UsageError(f"DST {str(dst)!r} is SRC: DST must differ from SRC (the source is never modified)")
    try:
        data = src.read_bytes()
    except OSError as e:
        raise UsageError(f"SRC {str(src)!r} is not readable: {e.strerror}") from e
    if not data.startswith(MAGIC):
        raise UsageError(f"SRC {str(src)!r} is not an MCAP file (its first 8 bytes are not the MCAP "
                         f"magic {MAGIC!r})")
    if dst.is_symlink():
        raise UsageError(f"DST {str(dst)!r} is a symbolic link (to {os.path.realpath(dst)}); recover replaces "
                         "DST as a whole and never writes through a link: name a new file")
    if dst.exists():
        dmode = os.stat(dst).st_mode
        if stat.S_ISDIR(dmode):
            raise UsageError(f"DST {str(dst)!r} is a directory (want a file path)")
        if not stat.S_ISREG(dmode):
            raise UsageError(f"DST {str(dst)!r} is {_kind(dmode)}; recover replaces DST by a regular file, "
                             "so it must be a regular file or not exist: name a new file")
    if not dst.parent.is_dir():
        raise UsageError(f"DST {str(dst)!r}: its directory {str(dst.parent)!r} does not exist")
    return data


_FOOTER = struct.Struct("<BQQQI")     # opcode, length (20), summary start, summary offset start, summary CRC


@dataclass
class _Summary:
    """What the source's summary section says (empty where it has none, or it does not parse)."""

    crc: str = "absent"                   # ok | mismatch | none (a CRC of 0) | absent (no footer or summary)
    start: int | None = None              # the summary's first byte, as the footer says
    schemas: list = field(default_factory=list)
    channels: list = field(default_factory=list)
    chunks: int | None = None
    messages: int | None = None
    metadata: list = field(default_factory=list)       # (offset, name)
    attachments: list = field(default_factory=list)    # (offset, name)


def _record_bytes(record) -> bytes:
    """A record as mcap's own record class writes it."""
    rb = RecordBuilder()
    record.write(rb)
    return rb.end()


def _read_summary(data: bytes) -> _Summary:
    """The summary section through mcap's own records, its CRC checked against the footer's."""
    from mcap.records import AttachmentIndex, ChunkIndex, MetadataIndex, Statistics

    out = _Summary()
    n = len(data)
    pos = n - len(MAGIC) - _FOOTER.size
    if pos < len(MAGIC) or data[-len(MAGIC):] != MAGIC:
        return out
    op, length, start, offset_start, crc = _FOOTER.unpack_from(data, pos)
    if op != Opcode.FOOTER or length != 20 or start == 0 or not len(MAGIC) <= start <= pos:
        return out
    out.start = start
    if crc == 0:
        out.crc = "none"
    else:
        out.crc = "ok" if zlib.crc32(data[start:pos + 25]) == crc else "mismatch"
    try:
        for r in StreamReader(io.BytesIO(data[start:]), skip_magic=True).records:
            if isinstance(r, Footer):
                break
            if isinstance(r, Schema):
                out.schemas.append(r)
            elif isinstance(r, Channel):
                out.channels.append(r)
            elif isinstance(r, ChunkIndex):
                out.chunks = (out.chunks or 0) + 1
            elif isinstance(r, Statistics):
                out.messages = r.message_count
            elif isinstance(r, MetadataIndex):
                out.metadata.append((r.offset, r.name))
            elif isinstance(r, AttachmentIndex):
                out.attachments.append((r.offset, r.name))
    except Exception:  # noqa: BLE001 - a damaged summary: what parsed before the damage
        if out.crc == "ok":
            out.crc = "mismatch"
    return out


def recover(src, dst) -> RecoveryReport:
    """Write every intact part of ``src`` (an MCAP file, finished, cut short or damaged) to ``dst``, finished.

    Args:
        src: the MCAP file to read.
        dst: the file to write (through a temporary file beside it).

    Returns:
        What was kept and lost (:class:`RecoveryReport`).

    Raises:
        UsageError: (exit 2) ``src`` missing, unreadable or not MCAP; ``dst`` a directory, ``src``
            itself, or not writable.
    """
    src, dst = Path(src), Path(dst)
    data = _check_paths(src, dst)
    n = len(data)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{dst.name}.", suffix=".partial", dir=dst.parent)
    except OSError as e:
        raise UsageError(f"DST {str(dst)!r} is not writable: {e.strerror}") from e
    os.close(fd)
    tmp = Path(tmp_name)
    out: RunWriter | None = None
    try:
        header = Header(profile="", library="")
        head = _record_at(data, len(MAGIC))
        if head is not None and head[0] == Opcode.HEADER:
            try:
                header = next(iter(StreamReader(io.BytesIO(data[len(MAGIC):]), skip_magic=True).records))
            except Exception:  # noqa: BLE001 - a damaged header: an empty one
                pass
        out = RunWriter(tmp, chunk_span_ns=None, profile=header.profile, library=header.library)
        channel_map: dict[int, int] = {}   # source channel id -> output channel id
        schema_map: dict[int, int] = {0: 0}
        pending_channels: dict[int, Channel] = {}
        pending_messages: dict[int, list] = {}     # source channel id -> messages waiting for its channel
        kept_at: dict[int, tuple[str, str]] = {}   # source offset -> (kind, name) of a kept metadata/attachment
        altered: list[str] = []
        outside = {"header": 0, "metadata": 0, "attachments": 0, "definitions": 0}   # top-level, no CRC of their own
        unverified_chunks = 0
        data_crc = "absent"
        data_end_at: int | None = None
        summ = _read_summary(data)
        counts = {"chunks": 0, "lost": 0, "messages": 0, "metadata": 0, "attachments": 0, "unknown": 0}
        original: dict[str, str] = {}
        last_t: int | None = None
        skipped: list[tuple[int, int]] = []
        complete = False
        stopped = "end of file"
        bytes_read = len(MAGIC)

        def emit(r) -> None:
            nonlocal last_t
            if isinstance(r, Schema):
                if r.id not in schema_map:
                    schema_map[r.id] = out.add_schema(r.name, r.encoding, r.data)
                    for cid, ch in list(pending_channels.items()):
                        if ch.schema_id == r.id:
                            emit(pending_channels.pop(cid))
            elif isinstance(r, Channel):
                if r.id in channel_map:
                    return
                if r.schema_id not in schema_map:
                    pending_channels[r.id] = r  # its schema may come later (it never does in our files)
                    return
                channel_map[r.id] = out.add_channel(r.topic, r.message_encoding, schema_map[r.schema_id],
                                                    dict(r.metadata))
                for m in pending_messages.pop(r.id, []):
                    emit(m)
            elif isinstance(r, Metadata):
                if r.name == RUN_END:
                    original.update(r.metadata)  # replaced by the recovered one
                    return
                out.add_metadata(r.name, dict(r.metadata))
                counts["metadata"] += 1
            elif isinstance(r, Attachment):
                out.add_attachment(r.name, r.media_type, r.data, r.log_time, r.create_time)
                counts["attachments"] += 1
            elif isinstance(r, Message):
                cid = channel_map.get(r.channel_id)
                if cid is None:
                    pending_messages.setdefault(r.channel_id, []).append(r)   # its channel may come later
                    return
                out.add_message(cid, r.log_time, r.data)
                counts["messages"] += 1
                last_t = r.log_time if last_t is None else max(last_t, r.log_time)

        def resume_after_bad(start: int, declared_end: int | None) -> int | None:
            """Where to read on after a damaged record at ``start``; records the skipped range."""
            if declared_end is not None and _record_at(data, declared_end) is not None:
                nxt = declared_end
            else:
                nxt = _next_chunk(data, start + 1)
            skipped.append((start, n if nxt is None else nxt))
            return nxt

        # schemas and channels of the summary first: a message whose channel record was in a lost chunk is
        # still decodable (a later intact copy in the data section, if any, is used the same way)
        for r in summ.schemas:
            emit(r)
        for r in summ.channels:
            emit(r)
        if head is not None and head[0] == Opcode.HEADER:
            outside["header"] = 1
        pos: int | None = len(MAGIC)
        while pos is not None and not complete:
            bio = io.BytesIO(data)
            bio.seek(pos)
            records = iter(StreamReader(bio, skip_magic=True, emit_chunks=True, validate_crcs=True).records)
            start = pos
            pos = None
            while True:
                head = _record_at(data, start)
                if head is None:  # not a whole, known record here: damaged framing, or the file is cut short
                    nxt = _next_chunk(data, start + 1)
                    if n > start and data[start] == Opcode.CHUNK:
                        counts["lost"] += 1
                    if nxt is not None:
                        skipped.append((start, nxt))
                        stopped = f"damaged record framing at byte {start}"
                        pos = nxt
                    elif n > start:
                        skipped.append((start, n))
                        stopped = (f"cut short: the record at byte {start} (opcode 0x{data[start]:02x}) is incomplete "
                                   "or damaged, and no intact chunk follows")
                    else:
                        stopped = "cut short: no summary and no footer (the file ends between records)"
                    break
                opcode, length = head
                end = start + 9 + length
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except Exception as e:  # noqa: BLE001 - a record that does not parse is damage, not a bug
                    counts["lost"] += opcode == Opcode.CHUNK
                    pos = resume_after_bad(start, end)
                    stopped = f"record at byte {start} (opcode 0x{opcode:02x}) does not parse: {e}"
                    break
                if bio.tell() != end:  # the reader and the framing disagree: damaged
                    counts["lost"] += opcode == Opcode.CHUNK
                    pos = resume_after_bad(start, end)
                    break
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception:  # noqa: BLE001 - CRC, decompression or a record inside
                        counts["lost"] += 1
                        pos = resume_after_bad(start, end)
                        break
                    for r in inner:
                        emit(r)
                    counts["chunks"] += 1
                    unverified_chunks += rec.uncompressed_crc == 0
                elif isinstance(rec, (DataEnd, Footer)):
                    complete = True
                    stopped = "data end" if isinstance(rec, DataEnd) else "footer"
                    if isinstance(rec, DataEnd):
                        data_end_at = end
                        if rec.data_section_crc == 0:
                            data_crc = "none"
                        else:
                            data_crc = "ok" if zlib.crc32(data[:start]) == rec.data_section_crc else "mismatch"
                    bytes_read += end - start
                    break
                elif isinstance(rec, Attachment):
                    stored = struct.unpack_from("<I", data, end - 4)[0]
                    if stored and zlib.crc32(data[start + 9:end - 4]) != stored:
                        altered.append(f"attachment {rec.name!r} at byte {start}: its CRC does not match (not kept)")
                    else:
                        emit(rec)
                        kept_at[start] = ("attachment", rec.name)
                        outside["attachments"] += stored == 0
                elif isinstance(rec, Metadata):
                    emit(rec)
                    kept_at[start] = ("metadata", rec.name)
                    outside["metadata"] += 1
                else:
                    outside["definitions"] += isinstance(rec, (Schema, Channel))
                    emit(rec)
                bytes_read += end - start
                start = end
        counts["unknown"] = sum(len(v) for v in pending_messages.values())
        indexed = summ.chunks
        lost = counts["lost"] if indexed is None else max(counts["lost"], indexed - counts["chunks"])
        # what the checks say about records without a CRC of their own (header, metadata, attachments, top-level
        # schemas and channels)
        parts = [f"{v} {k}" for k, v in (("header", outside["header"]), ("metadata record(s)", outside["metadata"]),
                                          ("attachment(s) without a CRC", outside["attachments"]),
                                          ("schema/channel record(s) outside chunks", outside["definitions"])) if v]
        covered = ", ".join(parts) or "no record"
        unverified: list[str] = []
        if data_crc == "mismatch":
            altered.append(f"the data section's CRC (DataEnd) does not match: {covered} possibly altered")
        elif data_crc in ("none", "absent"):
            why = ("the source has no DataEnd record (it was cut)" if data_crc == "absent" and not complete
                   else "the source's DataEnd carries no CRC" if data_crc == "none" else "the source has no DataEnd")
            if parts:
                unverified.append(f"{covered}: {why}, so no CRC covers them")
        if unverified_chunks:
            unverified.append(f"{unverified_chunks} chunk(s) written without a CRC")
        if summ.crc == "mismatch":
            altered.append("the summary's CRC (footer) does not match: its schemas, channels and indexes possibly "
                           "altered" + (" (channels were rebuilt from it)" if summ.channels else ""))
        if data_end_at is not None and summ.start is not None and summ.start != data_end_at:
            altered.append(f"DataEnd ends at byte {data_end_at} but the footer puts the summary at byte {summ.start}: "
                           "a record length between them is damaged")
        if data_end_at is not None and summ.crc == "absent":
            bare = _record_bytes(Footer(summary_start=0, summary_offset_start=0, summary_crc=0)) + MAGIC  # no summary
            if data[data_end_at:] != bare:
                altered.append(f"the summary and footer after DataEnd (bytes {data_end_at}..{n}) do not parse: "
                               "the file's end is damaged")
        trusted_index = summ.crc in ("ok", "none")
        metadata_lost = tuple(nm for off, nm in summ.metadata if kept_at.get(off) != ("metadata", nm)) \
            if trusted_index else ()
        attachments_lost = tuple(nm for off, nm in summ.attachments if kept_at.get(off) != ("attachment", nm)) \
            if trusted_index else ()
        messages_lost = (max(0, summ.messages - counts["messages"]) if summ.messages is not None and trusted_index
                         else None)
        intact_so_far = not (lost or skipped or counts["unknown"] or altered or metadata_lost or attachments_lost
                             or messages_lost)
        report = RecoveryReport(
            complete=complete and intact_so_far, chunks=counts["chunks"], chunks_lost=lost,
            messages=counts["messages"],
            metadata=counts["metadata"], attachments=counts["attachments"],
            messages_unknown_channel=counts["unknown"], bytes_read=bytes_read,
            bytes_dropped=sum(b - a for a, b in skipped), skipped=tuple(skipped), last_log_time_ns=last_t,
            stopped_because=stopped, original_run_end=dict(original), altered=tuple(altered),
            unverified=tuple(unverified), messages_lost=messages_lost, metadata_lost=metadata_lost,
            attachments_lost=attachments_lost)
        out.finish(last_metadata=(RUN_END, {
            "status": "recovered",
            "reason": ("" if report.intact else
                       f"{lost} chunk(s) lost; {stopped}" + (f"; skipped bytes {skipped}" if skipped else "")
                       + "".join(f"; {a}" for a in altered)),
            "unverified": "; ".join(unverified),
            "t_end_s": "" if last_t is None else format_time_s(last_t),
            "chunks_kept": str(report.chunks), "chunks_lost": str(lost),
            "messages": str(report.messages), "messages_unknown_channel": str(report.messages_unknown_channel),
            "bytes_dropped": str(report.bytes_dropped), "source": str(src), "source_bytes": str(n),
            "source_crc32": f"{zlib.crc32(data):08x}",
            "original_status": original.get("status", ""), "original_reason": original.get("reason", ""),
            "original_t_end_s": original.get("t_end_s", "")}))
        os.chmod(tmp, 0o644)
        os.replace(tmp, dst)
    except OSError as e:
        if out is not None:
            out.abandon()
        tmp.unlink(missing_ok=True)
        raise UsageError(f"cannot write DST {str(dst)!r}: {e.strerror or e}") from e
    except BaseException:
        if out is not None:
            out.abandon()
        tmp.unlink(missing_ok=True)
        raise
    return report
