"""recover(): a file cut short anywhere gives a valid file with every complete chunk and all metadata."""

from __future__ import annotations

import io

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from diffbot_mj.mcaplog import RunLogger, check_file, read_run, recover
from diffbot_mj.mcaplog.demo import MUJOCO_GROUPS, MUJOCO_UNITS, demo_trajectories, write_demo

MJCF = b"<mujoco model='diffbot'/>"


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    write_demo(path, scenario="fig10", t_end=3.0, mjcf_xml=MJCF, chunk_span_s=0.25)
    with open(path, "rb") as fh:
        r = make_reader(fh)
        chunks = sorted(r.get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in r.iter_messages(log_time_order=False)]
    return path, path.read_bytes(), chunks, msgs


def _messages(path):
    with open(path, "rb") as fh:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)]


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
    pts.append(first)  # before any chunk: metadata, schemas and channels only
    pts.append(first + 40)  # inside the first chunk
    for c in chunks[:6]:
        end = c.chunk_start_offset + c.chunk_length
        pts += [end - 1, end, end + 5, end + c.message_index_length, c.chunk_start_offset + c.chunk_length // 2]
    pts.append(chunks[-1].chunk_start_offset + chunks[-1].chunk_length + chunks[-1].message_index_length + 3)
    pts.append(size - 30)  # inside the summary / footer
    return sorted(set(pts))


def test_every_cut_recovers_to_a_valid_file_with_every_complete_chunk(original, tmp_path):
    path, data, chunks, msgs = original
    assert len(chunks) >= 12
    per_chunk = _chunk_message_counts(data)
    assert sum(per_chunk) == len(msgs)
    for cut in _cut_points(chunks, len(data)):
        src = tmp_path / f"cut{cut}.mcap"
        src.write_bytes(data[:cut])
        dst = tmp_path / f"fixed{cut}.mcap"
        rep = recover(src, dst)
        n_complete = sum(1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
        want = sum(per_chunk[:n_complete])
        assert rep.chunks == n_complete, cut
        assert rep.messages == want, cut
        got = _messages(dst)
        assert got == msgs[:want], cut
        summary = check_file(dst)
        assert summary["attachments"] == ["model.xml"]
        run = read_run(dst, topics=["/none"])
        assert {"diffbot-mj/run", "diffbot-mj/params", "diffbot-mj/versions", "diffbot-mj/robot/mujoco",
                "diffbot-mj/recovered"} <= run.metadata.keys()
        assert run.metadata["diffbot-mj/recovered"]["messages"] == str(want)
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
    assert rep.last_log_time_ns < chunks[4].message_start_time + 1


def test_a_finished_file_recovers_to_the_same_messages(original, tmp_path):
    path, data, chunks, msgs = original
    rep = recover(path, tmp_path / "copy.mcap")
    assert rep.complete and rep.bytes_dropped == 0 and rep.messages == len(msgs)
    assert _messages(tmp_path / "copy.mcap") == msgs
    check_file(tmp_path / "copy.mcap")


def test_a_corrupt_chunk_ends_the_recovery_before_it(original, tmp_path):
    path, data, chunks, msgs = original
    bad = bytearray(data)
    c = chunks[3]
    bad[c.chunk_start_offset + c.chunk_length - 10] ^= 0xFF  # inside the compressed data
    src = tmp_path / "corrupt.mcap"
    src.write_bytes(bytes(bad))
    rep = recover(src, tmp_path / "fixed.mcap")
    assert rep.chunks == 3 and "corrupt" in rep.stopped_because
    per_chunk = _chunk_message_counts(data)
    assert _messages(tmp_path / "fixed.mcap") == msgs[:sum(per_chunk[:3])]
    check_file(tmp_path / "fixed.mcap")


def test_an_abandoned_logger_recovers(tmp_path):
    trajs, p = demo_trajectories("fig10", t_end=2.0)
    path = tmp_path / "abandoned.mcap"
    log = RunLogger(path, params=p, versions={}, units=MUJOCO_UNITS, chunk_span_s=0.2, handle_signals=False)
    log.add_robot("mujoco", solid=True, groups=MUJOCO_GROUPS)
    log.add_robot("paper")
    log.add_robot("rigid")
    log.log_trajectories(trajs)  # every chunk but the last is on disk
    log.abandon()
    rep = recover(path, tmp_path / "fixed.mcap")
    assert rep.chunks >= 9 and not rep.complete
    assert 1.7e9 <= rep.last_log_time_ns < 2.0e9
    check_file(tmp_path / "fixed.mcap")


def test_recover_refuses_non_mcap_and_same_path(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    with pytest.raises(ValueError, match="not an MCAP"):
        recover(junk, tmp_path / "out.mcap")
    with pytest.raises(ValueError, match="differ"):
        recover(junk, junk)
