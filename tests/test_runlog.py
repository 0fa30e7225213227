"""One way to write a MuJoCo run's MCAP: streamed while it runs or written after it, the same messages."""

from mcap.reader import make_reader

import analytic
from analytic import PAPER
from diffbot_mj import compare
from diffbot_mj.runlog import streaming_log, write_log

DT = 1e-3


def _messages(path):
    with open(path, "rb") as fh:
        return [(c.topic, m.log_time, m.publish_time, bytes(m.data)) for _, c, m in make_reader(fh).iter_messages()]


def _attachments(path):
    with open(path, "rb") as fh:
        return {a.name: bytes(a.data) for a in make_reader(fh).iter_attachments()}


def test_streamed_and_after_the_fact_logs_carry_the_same_messages(tmp_path):
    sc = analytic.get_scenario("fig9")
    with streaming_log(tmp_path / "streamed.mcap", sc, PAPER, DT, "rk4", "plugin") as slog:
        res = compare("fig9", PAPER, dt=DT, t_end=1.5, on_sample=slog.on_sample, references=slog.references)
    write_log(tmp_path / "after.mcap", res, DT, "rk4", "plugin")
    a, b = _messages(tmp_path / "streamed.mcap"), _messages(tmp_path / "after.mcap")
    assert len(a) > 1000          # 1.5 s: the numeric topics at 200 Hz, /tf at 50 Hz, the scene
    topics = {t for t, *_ in a}
    assert {"/tf", "/log"} & topics and any(t.startswith("/mujoco/") for t in topics)
    assert len(a) == len(b)
    diff = [(x[0], x[1]) for x, y in zip(a, b) if x != y]
    assert not diff, f"{len(diff)} messages differ, first {diff[:5]}"
    assert _attachments(tmp_path / "streamed.mcap") == _attachments(tmp_path / "after.mcap")
