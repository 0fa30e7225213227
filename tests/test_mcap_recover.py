"""recover(): a file cut short anywhere, or with a damaged chunk anywhere, gives a valid file with every intact chunk.

The truth each test counts against is the original file, read by the official reader
(its chunk index and the messages of each chunk), not recover()'s own report.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from diffbot_run import run_in_process
from test_mcap_demo import demo_trajectories, write_demo

from diffbot_mj.errors import UsageError
from diffbot_mj.mcaplog._records import RUN_END
from diffbot_mj.mcaplog import RunLogger, read_run
from diffbot_mj.mcaplog._reader import check_file
from diffbot_mj.mcaplog import recover

MJCF = b"<mujoco model='diffbot'/>"
DIFFBOT = str(Path(sys.executable).with_name("diffbot"))


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    write_demo(path, scenario="fig10", t_end=5.0, mjcf_xml=MJCF, chunk_span_s=0.25)
    with open(path, "rb") as fh:
        r = make_reader(fh)
        chunks = sorted(r.get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in r.iter_messages(log_time_order=False)]
    return path, path.read_bytes(), chunks, msgs


def _messages(path):
    """Every message, by the official indexed reader, and the same again by the official stream reader (CRCs checked)."""
    with open(path, "rb") as fh:
        got = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)]
    with open(path, "rb") as fh:
        topics = {}
        streamed = []
        for rec in StreamReader(fh, validate_crcs=True).records:
            if hasattr(rec, "topic"):
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                streamed.append((topics[rec.channel_id], rec.log_time, rec.data))
    assert streamed == got
    return got


def _chunk_message_counts(data: bytes):
    """Messages in each chunk, in file order."""
    counts = []
    for rec in StreamReader(io.BytesIO(data), emit_chunks=True).records:
        if isinstance(rec, Chunk):
            counts.append(sum(isinstance(r, Message) for r in breakup_chunk(rec)))
    return counts


def _cut_points(chunks, size):
    pts = []
    first = chunks[0].chunk_start_offset
    pts.append(first)  # before any chunk: metadata only (schemas and channels travel in the first chunk)
    pts.append(first + 40)  # inside the first chunk
    for c in chunks[:6]:
        end = c.chunk_start_offset + c.chunk_length
        pts += [end - 1, end, end + 5, end + c.message_index_length, c.chunk_start_offset + c.chunk_length // 2]
    pts.append(chunks[-1].chunk_start_offset + chunks[-1].chunk_length + chunks[-1].message_index_length + 3)
    pts.append(size - 30)  # inside the summary / footer
    return sorted(set(pts))


def test_every_cut_recovers_to_a_valid_file_with_every_complete_chunk(original, tmp_path):
    path, data, chunks, msgs = original
    assert len(chunks) >= 20
    per_chunk = _chunk_message_counts(data)
    assert sum(per_chunk) == len(msgs)
    for cut in _cut_points(chunks, len(data)):
        src = tmp_path / f"cut{cut}.mcap"
        src.write_bytes(data[:cut])
        dst = tmp_path / f"fixed{cut}.mcap"
        rep = recover(src, dst)
        n_complete = sum(1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
        n_cut = sum(1 for c in chunks if c.chunk_start_offset < cut < c.chunk_start_offset + c.chunk_length)
        want = sum(per_chunk[:n_complete])
        assert (rep.chunks, rep.chunks_lost) == (n_complete, n_cut), cut
        assert rep.messages == want and rep.messages_unknown_channel == 0, cut
        got = _messages(dst)
        assert got == msgs[:want], cut
        summary = check_file(dst)
        assert summary["attachments"] == ["model.xml"]
        run = read_run(dst, topics=["/none"])
        assert {"diffbot.run", "diffbot.params", "diffbot.versions", "diffbot.robot.mujoco",
                RUN_END} <= run.metadata.keys()
        end = run.run_end
        assert end["status"] == "recovered"
        assert (end["chunks_kept"], end["chunks_lost"]) == (str(n_complete), str(n_cut)), cut
        assert end["messages"] == str(want)
        # the source's own run_end is its last record before DataEnd: only a cut in the summary keeps it
        assert end["original_status"] == ("complete" if cut > chunks[-1].chunk_start_offset + chunks[-1].chunk_length
                                          + chunks[-1].message_index_length + 3 else ""), cut
        assert run.attachments["model.xml"] == MJCF


def test_a_cut_file_is_not_readable_as_is_and_recover_says_what_it_dropped(original, tmp_path):
    path, data, chunks, msgs = original
    cut = chunks[4].chunk_start_offset + 100
    src = tmp_path / "cut.mcap"
    src.write_bytes(data[:cut])
    with pytest.raises((McapError, AssertionError)):
        check_file(src)
    rep = recover(src, tmp_path / "fixed.mcap")
    assert not rep.complete and rep.bytes_dropped == 100 and "cut short" in rep.stopped_because
    assert rep.chunks_lost == 1 and rep.skipped == ((chunks[4].chunk_start_offset, cut),)
    assert rep.last_log_time_ns < chunks[4].message_start_time + 1


def test_a_finished_file_recovers_to_the_same_messages(original, tmp_path):
    path, data, chunks, msgs = original
    rep = recover(path, tmp_path / "copy.mcap")
    assert rep.complete and rep.bytes_dropped == 0 and rep.messages == len(msgs)
    assert (rep.chunks, rep.chunks_lost) == (len(chunks), 0)
    assert _messages(tmp_path / "copy.mcap") == msgs
    check_file(tmp_path / "copy.mcap")
    end = read_run(tmp_path / "copy.mcap", topics=["/none"]).run_end
    assert (end["status"], end["original_status"], end["original_t_end_s"]) == ("recovered", "complete", "5.0")
    assert end["reason"] == "" and end["t_end_s"] == "5.0"


def _without_chunk(msgs, per_chunk, k):
    a = sum(per_chunk[:k])
    return msgs[:a] + msgs[a + per_chunk[k]:]


@pytest.mark.parametrize("k", [0, 3, 10, -1])
def test_a_chunk_with_damaged_data_is_skipped_and_every_later_chunk_kept(original, tmp_path, k):
    path, data, chunks, msgs = original
    k = k % len(chunks)
    per_chunk = _chunk_message_counts(data)
    bad = bytearray(data)
    c = chunks[k]
    mid = c.chunk_start_offset + c.chunk_length // 2
    bad[mid:mid + 16] = bytes(b ^ 0xFF for b in bad[mid:mid + 16])  # inside the compressed data
    src = tmp_path / "corrupt.mcap"
    src.write_bytes(bytes(bad))
    rep = recover(src, tmp_path / "fixed.mcap")
    assert (rep.chunks, rep.chunks_lost) == (len(chunks) - 1, 1)
    # k = 0: the first chunk carries every schema and channel record (mcap's Writer puts them in the chunk
    # that is open); the summary's copies rebuild them, so the other chunks' messages are all kept
    assert rep.messages_unknown_channel == 0 and rep.messages_lost == per_chunk[k]
    assert _messages(tmp_path / "fixed.mcap") == _without_chunk(msgs, per_chunk, k)
    check_file(tmp_path / "fixed.mcap")
    end = read_run(tmp_path / "fixed.mcap", topics=["/none"]).run_end
    assert (end["chunks_kept"], end["chunks_lost"], end["original_status"]) == (str(len(chunks) - 1), "1",
                                                                               "complete")
    assert "1 chunk(s) lost" in end["reason"]


def test_a_chunk_with_damaged_framing_is_skipped_by_resyncing_at_the_next_chunk(original, tmp_path):
    """The length field of a chunk is garbage: the mcap reader cannot go on; the scan finds the next chunk."""
    path, data, chunks, msgs = original
    per_chunk = _chunk_message_counts(data)
    k = 7
    c = chunks[k]
    for garbage in (b"\xff" * 8, (c.chunk_length // 3).to_bytes(8, "little")):
        bad = bytearray(data)
        bad[c.chunk_start_offset + 1:c.chunk_start_offset + 9] = garbage
        src = tmp_path / "framing.mcap"
        src.write_bytes(bytes(bad))
        rep = recover(src, tmp_path / "fixed.mcap")
        assert (rep.chunks, rep.chunks_lost) == (len(chunks) - 1, 1), garbage
        assert rep.skipped[0][0] == c.chunk_start_offset
        assert _messages(tmp_path / "fixed.mcap") == _without_chunk(msgs, per_chunk, k)
        check_file(tmp_path / "fixed.mcap")


def test_16_flipped_bytes_in_the_middle_of_the_file_lose_one_chunk(original, tmp_path):
    path, data, chunks, msgs = original
    mid = len(data) // 2
    hit = [i for i, c in enumerate(chunks) if c.chunk_start_offset <= mid < mid + 16 <= c.chunk_start_offset
           + c.chunk_length]
    assert len(hit) == 1  # the middle of this file is inside one chunk
    bad = bytearray(data)
    bad[mid:mid + 16] = bytes(b ^ 0xA5 for b in bad[mid:mid + 16])
    src = tmp_path / "flipped.mcap"
    src.write_bytes(bytes(bad))
    rep = recover(src, tmp_path / "fixed.mcap")
    assert (rep.chunks, rep.chunks_lost) == (len(chunks) - 1, 1)
    assert _messages(tmp_path / "fixed.mcap") == _without_chunk(msgs, _chunk_message_counts(data), hit[0])


def test_an_abandoned_logger_recovers(tmp_path):
    trajs, p = demo_trajectories("fig10", t_end=2.0)
    path = tmp_path / "abandoned.mcap"
    log = RunLogger(path, params=p, versions={}, chunk_span_s=0.2, handle_signals=False)
    log.add_robot("mujoco", solid=True)
    log.add_robot("paper")
    log.add_robot("rigid")
    log.log_trajectories(trajs)  # every chunk but the last is on disk
    log.abandon()
    rep = recover(path, tmp_path / "fixed.mcap")
    assert rep.chunks >= 9 and not rep.complete and rep.chunks_lost == 0
    assert 1.7e9 <= rep.last_log_time_ns < 2.0e9
    check_file(tmp_path / "fixed.mcap")
    assert read_run(tmp_path / "fixed.mcap", topics=["/none"]).run_end["original_status"] == ""


def test_recover_refuses_bad_paths_naming_them(tmp_path, original):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    with pytest.raises(UsageError, match="SRC .*junk.mcap.* is not an MCAP file"):
        recover(junk, tmp_path / "out.mcap")
    with pytest.raises(UsageError, match="must differ"):
        recover(junk, junk)
    with pytest.raises(UsageError, match="SRC .*missing.mcap.*: no such file"):
        recover(tmp_path / "missing.mcap", tmp_path / "out.mcap")
    with pytest.raises(UsageError, match="DST .* is a directory"):
        recover(original[0], tmp_path)
    with pytest.raises(UsageError, match="its directory .* does not exist"):
        recover(original[0], tmp_path / "nowhere" / "out.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.mcap"]  # nothing half-written


def _cli(*args, cwd):
    return subprocess.run([DIFFBOT, "recover", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def test_cli_exit_codes_and_no_stray_files(original, tmp_path):
    path, data, chunks, _ = original
    work = tmp_path / "work"
    work.mkdir()
    res = _cli(path, work / "copy.mcap", cwd=work)
    assert res.returncode == 0 and "was complete" in res.stdout, res.stderr
    bad = bytearray(data)
    mid = chunks[5].chunk_start_offset + chunks[5].chunk_length // 2
    bad[mid:mid + 16] = bytes(16)
    (tmp_path / "bad.mcap").write_bytes(bytes(bad))
    res = _cli(tmp_path / "bad.mcap", work / "fixed.mcap", cwd=work)
    assert res.returncode == 1 and "1 chunk(s) lost" in res.stdout and "check failed" in res.stderr
    check_file(work / "fixed.mcap")  # written all the same
    # one input error as the real console script, the others in this process (the same main(), without
    # a process start-up each)
    (tmp_path / "text.txt").write_text("hello")
    for i, (args, what) in enumerate((((tmp_path / "text.txt", work / "x.mcap"), "not an MCAP file"),
                                      ((tmp_path / "none.mcap", work / "x.mcap"), "no such file"),
                                      ((work, work / "x.mcap"), "is a directory"),
                                      ((tmp_path / "bad.mcap", work), "is a directory"))):
        res = _cli(*args, cwd=work) if i == 0 else run_in_process(["recover", *map(str, args)], work)
        assert res.returncode == 2 and what in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert sorted(os.listdir(work)) == ["copy.mcap", "fixed.mcap"]
