"""Drake's robot in the Foxglove log: ``/drake/...`` channels, a ghost in the 3D scene, and a layout that resolves.

Wherever a run has Drake (``simulate --model drake``; ``compare --simulators mujoco,drake``, streamed while
MuJoCo runs or written after it) the log carries Drake's robot beside MuJoCo's and the analytic models: its
state channel, its error channel against the reference robot, its transforms and its scene entities. The
layout built for the file resolves against it (every plotted path a field the file carries, the followed
frame a transform in it, every shown topic a channel with messages), and plots Drake's signals.

Cost, measured at load average ~20 on the shared 2 cores: the streamed compare ~9 s (0.3 s of fig9 on MuJoCo and
Drake, logged three times); the CLI's 20 s Drake run at dt = 0.01 s (2000 steps) ~26 s, the test that
test_drake.py ran before (moved here: it also checks that the command writes MuJoCo's files); the CLI's compare
at dt = 20 ms (1000 steps each) 43 s wall, 8.5 s of CPU with the imports.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import analytic
from analytic import PAPER
from diffbot_mj.mcaplog import read_run
from diffbot_mj.mcaplog import _records as records
from diffbot_mj.mcaplog import layout_for_log

from test_log_layout import resolve

pytest.importorskip("pydrake", reason="the optional extra diffbot-mj[drake] is not installed")

T_END = 0.3
DT = 1e-3


def _drake_entities(path) -> set[str]:
    """The ids of the scene entities drawn in Drake's frames."""
    run = read_run(path, keep_scene=True)
    return {e.id for _, _, msg in run.scene for e in msg.entities if e.frame_id.startswith("drake/")}


def _plotted(lay: dict) -> list[str]:
    return [s["value"] for c in lay["configById"].values() for s in c.get("paths", [])]


def _check_drake_is_drawn(path, reference: str) -> None:
    run = read_run(path)
    assert records.state_topic("drake") in run.channels
    lay = layout_for_log(path)
    assert resolve(lay, path) >= 20
    three_d = lay["configById"]["3D!diffbot"]
    assert three_d["followTf"] == f"{reference}/base_link"
    assert "drake" in three_d["foxglovePanelTitle"]                  # named as a ghost (or the solid robot)
    assert records.frame("drake", "base_link") in run.transforms
    assert any(p.startswith(records.state_topic("drake")) for p in _plotted(lay))
    ents = _drake_entities(path)
    assert ents, "no scene entity in Drake's frames"


@pytest.fixture(scope="module")
def short_fig9():
    from diffbot_mj.experiment import drake_run

    sc = dataclasses.replace(analytic.get_scenario("fig9"), t_end=T_END)
    return sc, drake_run(sc, PAPER, DT, "paper")


def test_a_streamed_compare_log_draws_drake_beside_mujoco(short_fig9, tmp_path):
    from diffbot_mj.experiment import run_experiment
    from diffbot_mj.outputs import compare_entries, streaming_log, write_log

    sc, drake = short_fig9
    path = tmp_path / "run.mcap"
    with streaming_log(path, sc, PAPER, DT, "rk4", "plugin", "paper", simulations={"drake": drake}) as slog:
        res = run_experiment(sc, PAPER, dt=DT, simulators=("mujoco", "drake"), on_chunk=slog.on_chunk,
                             references=slog.references, drake=drake)
        slog.outcome(compare_entries(res))
    assert res.simulations["drake"] is drake and "drake" in res.metrics["simulators"]
    _check_drake_is_drawn(path, "mujoco")
    run = read_run(path)
    # the streamed samples are Drake's own (single precision in the log)
    (g,) = [g for k, g in run.numeric.items() if k.startswith(records.state_topic("drake") + ".") and "v_B" in g]
    k = np.rint(g["t"] / DT).astype(int)
    assert len(k) > 10 and k[-1] == len(drake.t) - 1
    assert np.allclose(g["v_B"], drake["v_B"][k], rtol=1e-6, atol=1e-7)
    assert records.error_topic("mujoco", "drake") in run.channels
    # written after the run, through the same opening: the same channels
    after = write_log(tmp_path / "after.mcap", res, entries=compare_entries(res))
    assert set(read_run(after).channels) == set(run.channels)
    _check_drake_is_drawn(after, "mujoco")
    # a Drake run that ended early (diverged) is padded: no sample invented after its end
    res.simulations["drake"] = analytic.Trajectory(drake.data[:100], drake.columns, drake.meta)
    cut = read_run(write_log(tmp_path / "cut.mcap", res))
    assert cut.counts[records.state_topic("drake")] == cut.counts[records.state_topic("mujoco")]
    (g,) = [g for k, g in cut.numeric.items() if k.startswith(records.state_topic("drake") + ".") and "v_B" in g]
    late = g["t"] > 99 * DT + 1e-9
    assert late.any() and np.all(np.isnan(g["v_B"][late])) and np.all(np.isfinite(g["v_B"][~late]))


def test_simulate_model_drake_writes_the_same_files_and_logs_drake_with_the_analytic_ghosts(tmp_path):
    from diffbot_mj.cli import main

    out = tmp_path / "d"
    assert main(["simulate", "--scenario", "fig9", "--model", "drake", "--dt", "0.01", "--out", str(out)]) == 0
    tr = analytic.Trajectory.read_csv(out / "trajectory.csv")         # the same files as --model mujoco
    assert np.all(np.isfinite(tr["v_B"])) and tr.t[-1] == pytest.approx(20.0)
    assert (out / "contacts.csv").exists()
    path = out / "run.mcap"
    run = read_run(path)
    for robot in ("drake", "paper", "rigid"):
        assert records.state_topic(robot) in run.channels, robot
    assert records.error_topic("drake", "rigid") in run.channels
    _check_drake_is_drawn(path, "drake")
    assert layout_for_log(path)["configById"]["3D!diffbot"]["foxglovePanelTitle"].endswith("ghosts: paper, rigid)")


def test_compare_with_drake_streams_drake_into_its_log(tmp_path, capsys):
    """The command end to end, at a coarse step (dt = 20 ms, 1000 steps: the agreement check fails there, exit 1,
    as it should, and the log is still written whole): Drake's robot is in the file and in its layout."""
    from diffbot_mj.cli import main

    out = tmp_path / "c"
    rc = main(["compare", "--scenario", "fig9", "--simulators", "mujoco,drake", "--dt", "0.02", "--out", str(out)])
    assert rc == 1 and "agreement with rigid model" in capsys.readouterr().err
    path = out / "run.mcap"
    assert read_run(path).run_end["status"] == "failed"
    _check_drake_is_drawn(path, "mujoco")
