"""Generated corruption for recover: every record kind of a real log flipped at several offsets, and the file
cut at every record boundary. The truth is the original, read with the official mcap reader; the report's
counts must match it exactly, and the exit is 1 whenever anything was lost or could have been altered.

The log: the demo fig10 run of 1 s with 0.25 s chunks (5 chunks, ~160 records, ~60 kB): every record kind
of a run log, small enough that each recover takes a few milliseconds.
"""

from __future__ import annotations

import collections
import io
import struct

import pytest
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from test_mcap_demo import write_demo

from diffbot_mj.cli import main
from diffbot_mj.mcaplog import recover

MAGIC = b"\x89MCAP0\r\n"
#: the kinds a run log holds, each with the offsets flipped inside it (relative; negative from its end)
OFFSETS = (0, 1, "mid", -1)


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("gen") / "run.mcap"
    write_demo(path, scenario="fig10", t_end=1.0, mjcf_xml=b"<mujoco model='diffbot'/>", chunk_span_s=0.25)
    data = path.read_bytes()
    records = []                                   # (start, end, opcode), in file order, by the format's framing
    pos = len(MAGIC)
    while pos < len(data) - len(MAGIC):
        op, length = struct.unpack_from("<BQ", data, pos)
        records.append((pos, pos + 9 + length, op))
        pos += 9 + length
    assert pos == len(data) - len(MAGIC)
    per_chunk = []
    for rec in StreamReader(io.BytesIO(data), emit_chunks=True).records:
        if isinstance(rec, Chunk):
            per_chunk.append(sum(isinstance(r, Message) for r in breakup_chunk(rec)))
    msgs = _messages(data)
    assert sum(per_chunk) == len(msgs)
    return data, records, per_chunk, msgs


def _messages(data: bytes) -> list:
    r = make_reader(io.BytesIO(data))
    return [(c.topic, m.log_time, m.data) for _, c, m in r.iter_messages(log_time_order=False)]


def _check(rep, out: bytes, msgs) -> list:
    """The recovered file is valid for the official reader, and its messages are the original's (none
    altered), as many as the report says; the report's lost count completes the original's."""
    got = _messages(out)
    assert not (collections.Counter(got) - collections.Counter(msgs)), "a message was altered"
    assert len(got) == rep.messages
    if rep.messages_lost is not None:
        assert rep.messages + rep.messages_lost == len(msgs)
    return got


def _kinds(records):
    by = collections.defaultdict(list)
    for r in records:
        by[r[2]].append(r)
    return by


def test_the_log_holds_every_record_kind(log):
    _, records, _, _ = log
    kinds = set(_kinds(records))
    assert {Opcode.HEADER, Opcode.METADATA, Opcode.ATTACHMENT, Opcode.CHUNK, Opcode.MESSAGE_INDEX,
            Opcode.DATA_END, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK_INDEX, Opcode.STATISTICS,
            Opcode.METADATA_INDEX, Opcode.ATTACHMENT_INDEX, Opcode.SUMMARY_OFFSET, Opcode.FOOTER} <= kinds


def _flip_cases(records):
    cases = []
    for op, recs in sorted(_kinds(records).items()):
        # the first and the last record of each kind (chunks: a middle one too)
        pick = {recs[0], recs[-1]} | ({recs[len(recs) // 2]} if op == Opcode.CHUNK else set())
        for start, end, _ in sorted(pick):
            for off in OFFSETS:
                at = start + (end - start) // 2 if off == "mid" else (end + off if off < 0 else start + off)
                if start <= at < end:
                    cases.append((op, start, end, at))
    return cases


def test_every_record_kind_flipped_at_several_offsets(log, tmp_path):
    data, records, per_chunk, msgs = log
    cases = _flip_cases(records)
    chunk_starts = [s for s, _, op in records if op == Opcode.CHUNK]
    outcomes = collections.Counter()
    for i, (op, start, end, at) in enumerate(cases):
        bad = bytearray(data)
        bad[at] ^= 0xFF
        src, dst = tmp_path / "bad.mcap", tmp_path / "fixed.mcap"
        src.write_bytes(bytes(bad))
        rep = recover(src, dst)
        what = (Opcode(op).name, at - start)
        assert not rep.intact, what                 # every byte of the file is covered by a check
        got = _check(rep, dst.read_bytes(), msgs)
        if op != Opcode.CHUNK:
            # a record outside the chunks: every message is still there
            assert len(got) == len(msgs), what
        else:
            k = chunk_starts.index(start)
            lost = len(msgs) - len(got)
            assert lost in (0, per_chunk[k]), what  # that chunk whole, or (a field no chunk CRC covers) kept
        outcomes["chunk lost" if len(got) < len(msgs) else "altered, reported"] += 1
        if i % 10 == 0:                             # the command's exit code, on a sample
            assert main(["recover", str(src), str(tmp_path / f"cli{i}.mcap")]) == 1, what
    print(f"{len(cases)} flips: {dict(outcomes)}")
    assert len(cases) >= 90


def test_a_cut_at_every_record_boundary(log, tmp_path):
    data, records, per_chunk, msgs = log
    chunk_ends = [e for _, e, op in records if op == Opcode.CHUNK]
    for start, _, op in records:
        src, dst = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
        src.write_bytes(data[:start])
        rep = recover(src, dst)
        n = sum(1 for e in chunk_ends if e <= start)
        want = sum(per_chunk[:n])
        assert (rep.chunks, rep.chunks_lost, rep.messages) == (n, 0, want), (Opcode(op).name, start)
        assert rep.messages_unknown_channel == 0
        assert not rep.intact, start                        # the end is lost
        # nothing vouches for what was kept (before DataEnd), or the summary is reported missing (after it)
        assert rep.unverified or rep.altered or start == len(MAGIC), start
        got = _check(rep, dst.read_bytes(), msgs)
        assert got == msgs[:want]
    assert main(["recover", str(src), str(tmp_path / "cli.mcap")]) == 1
    # and the whole file: intact, exit 0
    src.write_bytes(data)
    rep = recover(src, dst)
    assert rep.intact and rep.messages == len(msgs) and not rep.altered and not rep.unverified
    assert main(["recover", str(src), str(tmp_path / "whole.mcap")]) == 0


def test_magic_and_junk_is_not_complete(tmp_path, capsys):
    import random

    rnd = random.Random(7)
    (tmp_path / "junk.mcap").write_bytes(MAGIC + bytes(rnd.getrandbits(8) for _ in range(100_000)))
    assert main(["recover", str(tmp_path / "junk.mcap"), str(tmp_path / "out.mcap")]) == 1
    assert "check failed" in capsys.readouterr().err
