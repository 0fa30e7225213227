"""One way to write a MuJoCo run's MCAP: streamed while it runs or written after it, the same messages."""

from mcap.reader import make_reader

import analytic
from analytic import PAPER
from diffbot_mj import compare
from diffbot_mj.outputs import streaming_log, write_log

DT = 1e-3


def _messages(path):
    with open(path, "rb") as fh:
        return [(c.topic, m.log_time, m.publish_time, bytes(m.data)) for _, c, m in make_reader(fh).iter_messages()]


def _attachments(path):
    with open(path, "rb") as fh:
        return {a.name: bytes(a.data) for a in make_reader(fh).iter_attachments()}


def test_streamed_and_after_the_fact_logs_carry_the_same_messages(tmp_path):
    # the whole fig9 (its heading turns through 21 rad: the streamed unwrap must equal the runner's)
    sc = analytic.get_scenario("fig9")
    with streaming_log(tmp_path / "streamed.mcap", sc, PAPER, DT, "rk4", "plugin") as slog:
        res = compare("fig9", PAPER, dt=DT, on_chunk=slog.on_chunk, references=slog.references)
    write_log(tmp_path / "after.mcap", res)
    a, b = _messages(tmp_path / "streamed.mcap"), _messages(tmp_path / "after.mcap")
    assert len(a) > 20_000        # 20 s: the numeric topics at 200 Hz, /tf at 50 Hz, the scene
    topics = {t for t, *_ in a}
    assert {"/tf", "/log"} & topics and any(t.startswith("/mujoco/") for t in topics)
    assert len(a) == len(b)
    diff = [(x[0], x[1]) for x, y in zip(a, b) if x != y]
    assert not diff, f"{len(diff)} messages differ, first {diff[:5]}"
    assert _attachments(tmp_path / "streamed.mcap") == _attachments(tmp_path / "after.mcap")


def test_the_streamed_unwrap_is_np_unwrap_of_the_whole_bit_for_bit():
    import numpy as np

    from diffbot_mj.outputs._log import Unwrap

    rng = np.random.default_rng(7)
    raw = np.angle(np.exp(1j * np.cumsum(rng.normal(0.0, 0.8, 5000))))   # wraps hundreds of times
    raw[[10, 11, 2500]] = np.nan
    ok = np.isfinite(raw)
    whole = raw.copy()
    whole[ok] = np.unwrap(raw[ok])
    u, cuts = Unwrap(), [0, 1, 2, 11, 12, 700, 701, 2499, 2501, 4000, 5000]
    pieces = np.concatenate([u(raw[a:b]) for a, b in zip(cuts[:-1], cuts[1:])])
    np.testing.assert_array_equal(pieces, whole)
    assert np.nanmax(np.abs(whole)) > 20 * np.pi
