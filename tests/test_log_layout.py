"""Every log folder gets a layout.json built from the channels that log has, and its /log says what the run did.

A layout is resolved against its own file: every plotted message path is a field the file carries, the
followed frame is a transform in it, every shown topic is one of its channels. Logs of one robot, two
(one of them of another simulator's name), three (a compare run) and one with a further numeric channel
(a controller's) are checked.

Cost: about 4 s (two short MuJoCo compares of fig9, 0.6 s of simulated time each, and three tiny logs).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import analytic
from analytic import PAPER, Trajectory
from diffbot_mj.mcaplog import read_run, write_run
from diffbot_mj.mcaplog import _records as records
from diffbot_mj.mcaplog import LAYOUT_FILE, layout_for_log, write_layout_for_log

T_END = 0.6


def _leaves(node):
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def resolve(layout: dict, path) -> int:
    """Assert every panel of ``layout`` resolves against the MCAP at ``path``; return the plotted paths."""
    run = read_run(path)
    cfg = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(cfg)
    n = 0
    for pid, c in cfg.items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            assert c["paths"], pid
            for s in c["paths"]:
                head, _, fld = s["value"].rpartition(".")
                assert head in run.numeric and fld in run.numeric[head], (pid, s["value"], sorted(run.numeric))
                assert len(run.numeric[head][fld]) > 0
                n += 1
        elif kind == "3D":
            if "followTf" in c:
                assert c["followTf"] in run.transforms, c["followTf"]
            for t in c["topics"]:
                assert t in run.channels and run.counts.get(t, 0) > 0, t
        elif kind == "RosOut":
            assert c["topicToRender"] in run.channels
        else:
            raise AssertionError(f"unexpected panel {pid}")
    return n


def _tiny(robots: dict[str, str], path, n: int = 50):
    cols = ("t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "alpha", "x_B", "y_B")
    trajs = {}
    for k, name in enumerate(robots):
        d = np.zeros((n, len(cols)))
        d[:, 0] = np.arange(n) * 1e-3
        d[:, 1:] = np.sin(np.arange(n)[:, None] * 0.1 + k + np.arange(len(cols) - 1))
        trajs[name] = Trajectory(d, cols)
    return write_run(path, trajs, PAPER, {"scenario": "fig9"}, reference=next(iter(robots)))


@pytest.fixture(scope="module")
def compare_run(tmp_path_factory):
    from diffbot_mj import compare
    from diffbot_mj.outputs import compare_entries, write_log

    d = tmp_path_factory.mktemp("cmp")
    res = compare("fig9", PAPER, t_end=T_END)
    path = write_log(d / "run.mcap", res, entries=compare_entries(res))
    return res, path


def test_three_robots_a_compare_log(compare_run):
    _, path = compare_run
    lay = layout_for_log(path)
    assert resolve(lay, path) >= 30
    assert lay["configById"]["3D!diffbot"]["followTf"] == "mujoco/base_link"
    assert "Plot!loads" in lay["configById"]          # MuJoCo's contact loads are in this log


def test_one_robot_an_analytic_run_has_only_its_own_panels(tmp_path):
    path = _tiny({"paper": "paper"}, tmp_path / "run.mcap")
    lay = layout_for_log(path)
    n = resolve(lay, path)
    assert n == 6      # i_L, i_P, omega_L, omega_P, v_B, omega_B of the one robot: no error, no load plot
    cfg = lay["configById"]
    assert cfg["3D!diffbot"]["followTf"] == "paper/base_link"
    assert not any(k.startswith("Plot!err") for k in cfg)


def test_two_robots_one_named_as_no_robot_before(tmp_path):
    path = _tiny({"mujoco": "mujoco", "drake": "drake"}, tmp_path / "run.mcap")
    lay = layout_for_log(path)
    resolve(lay, path)
    series = [s["value"] for c in lay["configById"].values() for s in c.get("paths", [])]
    assert any(v.startswith("/drake/state.") for v in series)
    assert any(v.startswith("/error/mujoco_minus_drake.") for v in series)


def test_a_further_numeric_channel_gets_its_own_plot(tmp_path):
    src = _tiny({"mujoco": "mujoco"}, tmp_path / "src.mcap")
    path = tmp_path / "run.mcap"
    # the same file with a controller's channel added (the way another part of the project would log one)
    name = "diffbot_mj.controller"
    with open(src, "rb") as fi, open(path, "wb") as fo:
        r = make_reader(fi)
        w = Writer(fo)
        w.start(profile="", library="test")
        summ = r.get_summary()
        ids = {sid: w.register_schema(sc.name, sc.encoding, sc.data) for sid, sc in summ.schemas.items()}
        chans = {cid: w.register_channel(ch.topic, ch.message_encoding, ids.get(ch.schema_id, 0), ch.metadata)
                 for cid, ch in summ.channels.items()}
        for m in r.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        sid = w.register_schema(name, "protobuf", records.grouped_schema(name, {"command_duty": ("u_L", "u_P")}))
        ctl = w.register_channel("/controller", "protobuf", sid)
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

        pool = descriptor_pool.DescriptorPool()
        for f in descriptor_pb2.FileDescriptorSet.FromString(records.grouped_schema(
                name, {"command_duty": ("u_L", "u_P")})).file:
            pool.Add(f)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
        for _, ch, msg in r.iter_messages(log_time_order=True):
            w.add_message(chans[ch.id], msg.log_time, msg.data, msg.publish_time)
        for k in range(10):
            m = cls()
            m.command_duty.u_L, m.command_duty.u_P = 0.1 * k, -0.1 * k
            w.add_message(ctl, k * 1_000_000, m.SerializeToString(), k * 1_000_000)
        w.finish()
    lay = layout_for_log(path)
    resolve(lay, path)
    plots = [c for c in lay["configById"].values() if c.get("foxglovePanelTitle", "").startswith("/controller")]
    assert len(plots) == 1 and {s["value"] for s in plots[0]["paths"]} == {
        "/controller.command_duty.u_L", "/controller.command_duty.u_P"}


def test_the_cli_writes_the_layout_beside_every_log(tmp_path, capsys):
    from diffbot_mj.cli import main

    assert main(["simulate", "--scenario", "fig9", "--model", "rigid", "--dt", "0.01", "--out",
                 str(tmp_path / "o")]) == 0
    lay = tmp_path / "o" / LAYOUT_FILE
    assert f"with its layout {lay})" in capsys.readouterr().out
    resolve(json.loads(lay.read_text()), tmp_path / "o" / "run.mcap")


def test_write_layout_for_log_writes_beside_the_file(compare_run, tmp_path):
    _, path = compare_run
    out = write_layout_for_log(path)
    assert out == path.with_name(LAYOUT_FILE) and json.loads(out.read_text()) == layout_for_log(path)


# ---------------------------------------------------------------------------- the Log panel

def test_log_says_start_each_check_with_value_and_tolerance_and_the_verdict(compare_run):
    res, path = compare_run
    run = read_run(path, topics=[records.LOG_TOPIC])
    logs = run.logs
    assert logs[0][0] == 0 and logs[0][1:3] == ("INFO", "run") and logs[0][3].startswith("start: fig9")
    checks = [m for _, lv, name, m in logs if name in ("checks", "findings")]
    # every check of the experiment once, with its numbers: the paper's assumptions, the run's trust checks
    # (warnings, divergence, B's path, the contacts' load, finite references) and the agreement of 6 signals
    # and 4 points
    named = [c.name for c in res.checks]
    assert len(named) == len(set(named)) and len(named) >= len(res.feasibility.findings) + 6 + 4 + 3
    assert sorted(m.split(": ", 1)[1].split(" (value ")[0] for m in checks) == sorted(named), checks
    assert all("value " in m and ("tolerance " in m or "limit " in m) for m in checks), checks
    verdict = logs[-1]
    assert verdict[2] == "verdict" and verdict[3].startswith("verdict: PASS" if res.ok else "verdict: FAILED")


def test_each_finding_at_its_own_first_time_streamed_and_after_the_fact(tmp_path):
    """--physics real: the broken assumptions are findings, each first happening at another time."""
    from diffbot_mj import compare
    from diffbot_mj.outputs import compare_entries, streaming_log, write_log

    sc = analytic.get_scenario("fig9")
    with streaming_log(tmp_path / "s.mcap", sc, PAPER, 1e-3, "rk4", "plugin", physics="real") as slog:
        res = compare("fig9", PAPER, on_chunk=slog.on_chunk, references=slog.references, t_end=T_END,
                      model_kwargs={"physics": "real"})
        slog.outcome(compare_entries(res), failed=bool(res.failures))
    write_log(tmp_path / "a.mcap", res, entries=compare_entries(res))
    firsts = sorted({f.t_first for f in res.feasibility.findings if not f.ok and f.t_first is not None})
    assert len(firsts) >= 3, firsts        # several findings, at several times
    for name in ("s.mcap", "a.mcap"):
        run = read_run(tmp_path / name, topics=[records.LOG_TOPIC])
        stamps = {m: s for (t, lv, n, m), s in zip(run.logs, run.log_stamps) if n == "findings"}
        for f in res.feasibility.findings:
            if not f.ok and f.t_first is not None:
                (msg,) = [m for m in stamps if m.startswith(f"finding: {f.assumption} (")]
                assert stamps[msg] == round(f.t_first * 1e9), (name, msg)
        times = [t for t, *_ in run.logs]
        assert times == sorted(times)
        if name == "a.mcap":       # after the fact: a finding is logged when it happens, among the samples
            log_t = {m: t for t, lv, n, m in run.logs if n == "findings"}
            assert all(log_t[m] == stamps[m] for m in stamps if stamps[m] < round(res.trajectory.t[-1] * 1e9))
