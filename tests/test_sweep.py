"""Parameter sweeps: rollouts over a grid on the native plugin, every point checked, validated options."""

import csv
import json
import math
import os

import mujoco
import numpy as np
import pytest
from mujoco import rollout

import diffbot_mj
from analytic import PAPER, get_scenario
from diffbot_mj import sweep as sw
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep import _worker as sweep_worker
from diffbot_mj.robot import build_model
from diffbot_mj.simulation import RUNAWAY_MARGIN, first_anomaly, speed_bound
from diffbot_mj.simulation import settle
from diffbot_mj.cli import main



def test_each_grid_point_is_its_own_run():
    grid = {"R_z": [0.0, 0.2], "l_T": [0.0, 0.02]}
    res = sw.run_in_memory("fig9", grid, t_end=2.0, threads=2, progress=None)
    assert len(res.rows) == 4
    for row in res.rows:
        p = PAPER.replace(R_z=row["R_z"], l_T=row["l_T"])
        tr = diffbot_mj.simulate_scenario("fig9", p, t_end=2.0)
        # The runner calls mj_forward between steps (for recording), which only
        # refreshes derived quantities and the solver warm start: same final pose to ~1e-12 m.
        assert math.hypot(row["x_B"] - tr["x_B"][-1], row["y_B"] - tr["y_B"][-1]) < 1e-9
        assert abs(math.remainder(row["alpha"] - tr["alpha"][-1], 2 * math.pi)) < 1e-9
    # R_z matters: the supply resistance slows the robot (it was once silently ignored, see below)
    by = {(r["R_z"], r["l_T"]): r for r in res.rows}
    assert abs(by[(0.2, 0.0)]["x_B"] - by[(0.0, 0.0)]["x_B"]) > 1e-3


def test_rollout_shares_thread_data_across_models_with_their_own_configuration():
    """mujoco.rollout steps every model with the same per-thread MjData: the plugin
    must re-read its configuration (R_z here) when the model changes."""
    sc = get_scenario("fig9")
    models, inits = [], []
    for rz in (0.0, 0.4):
        bm = build_model(sc.params(PAPER.replace(R_z=rz)), motor="plugin")
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, 0.1)
        s = np.empty(mujoco.mj_stateSize(bm.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(bm.model, d, s, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        models.append(bm.model)
        inits.append(s)
    n = 300
    ctrl = np.tile([0.0, 1.0], (2, n, 1))
    shared = rollout.rollout(models, [mujoco.MjData(models[0])], np.array(inits), ctrl)[0]
    for k in range(2):
        own = rollout.rollout(models[k], mujoco.MjData(models[k]), inits[k][None], ctrl[k:k + 1])[0]
        np.testing.assert_array_equal(shared[k], own[0])
    assert not np.allclose(shared[0, -1], shared[1, -1])


def test_cli_sweep_writes_table_and_plot(tmp_path, capsys):
    assert main(["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.2", "--grid", "l_T=0,0.02", "--t-end", "1",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| R_z | l_T |" in out
    for f in ("sweep.csv", "sweep.md", "sweep.png"):
        assert (tmp_path / f).stat().st_size > 0


def test_bad_grid_is_a_clear_error(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--scenario", "fig9", "--grid", "Rz=0,1", "--out", "x"]) == 2
    assert "unknown parameter name 'Rz'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="expected name=v1,v2"):
        sw.parse_grid(["R_z"])
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- every point checked

# k_r = 2000 N m s/rad: the wheel hinge's damping p_G^2 k_r over its inertia p_G^2 J
# is a rate of 8e4 1/s, h*lambda = 80 at the 1 ms RK4 step (stable only down to
# -2.79): MuJoCo flags a bad qvel while the robot settles. (An L far below the
# current loop's stable range used to serve here; the plugin now refuses such an
# L when the model compiles, which makes that point an `error`, tested below.)
DIVERGING = ["--grid", "k_r=0.002,2000"]


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_diverging_point_is_flagged_and_carries_no_numbers(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "S"
    rc = main(["sweep", "--scenario", "fig9", *DIVERGING, "--t-end", "0.5", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 1
    assert "1 of 2 point(s) not ok: point 1 diverged" in cap.err
    rows = _csv(out / "sweep.csv")
    assert [r["index"] for r in rows] == ["0", "1"]
    good, bad = rows
    assert good["status"] == "ok" and good["status_reason"] == ""
    assert all(math.isfinite(float(good[c])) for c in sweep_point.RESULT_COLUMNS)
    assert bad["status"] == "diverged" and "mjWARN_BADQ" in bad["status_reason"]
    assert all(bad[c] == "" for c in sweep_point.RESULT_COLUMNS)
    md = (out / "sweep.md").read_text()
    assert "| 1 | 2000 | diverged |" in md
    man = json.loads((out / "sweep.manifest.json").read_text())
    assert man["status"] == "complete" and man["verdict"] == "failed"
    assert man["counts"] == {"ok": 1, "diverged": 1, "non_finite": 0, "mujoco_warning": 0, "error": 0}
    # nothing beside --out but nothing at all in the current directory (no MUJOCO_LOG.TXT, no lock)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S"]
    assert sorted(p.name for p in out.iterdir()) == ["sweep.csv", "sweep.manifest.json", "sweep.md", "sweep.png",
                                                    "validity.png", "validity.svg"]


def test_a_current_loop_the_plugin_refuses_is_an_error_row_naming_the_stable_range():
    # L = 1e-4 H: -(R + 2 R_z)/L = -2.4e4 1/s, h*lambda = -24 at 1 ms, outside RK4's (-2.79, 0)
    oc = sw.run_in_memory("fig9", {"L": [0.05, 1e-4]}, t_end=0.05, threads=1)
    good, bad = oc.rows
    assert good["status"] == "ok" and bad["status"] == "error"
    assert "makes the current loop unstable" in bad["status_reason"] and "stable range: L >" in bad["status_reason"]
    assert all(bad[c] is None for c in sweep_point.RESULT_COLUMNS)


def test_a_point_that_cannot_be_built_is_an_error_row_not_a_crash():
    oc = sw.run_in_memory("fig9", {"m": [1.25, 0.01]}, t_end=0.05, threads=1)
    good, bad = oc.rows
    assert good["status"] == "ok" and bad["status"] == "error"
    assert bad["status_reason"].startswith("ModelBuildError: m = 0.01 kg is too small")
    assert all(bad[c] is None for c in sweep_point.RESULT_COLUMNS)
    assert not oc.ok and oc.n_not_ok == 1


def test_a_reset_inside_the_rollout_is_divergence():
    """The old sweep's bug, reproduced: one MjData shared by the models of l_L = 0.05 and 0.2
    makes MuJoCo reset the second rollout (time back to 0, pose back to qpos0) with no warning
    left on the data. The runner's check of every chunk (simulation.first_anomaly) stops it at or
    before the reset; the same point on its own data is fine."""
    sc = get_scenario("fig9")
    S = mujoco.mjtState.mjSTATE_FULLPHYSICS
    models, inits, ps = [], [], []
    for l_L in (0.05, 0.2):
        p = sc.params(PAPER).replace(l_L=l_L)
        bm = build_model(p, motor="plugin")
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, 0.5)
        s = np.empty(mujoco.mj_stateSize(bm.model, S))
        mujoco.mj_getState(bm.model, d, s, S)
        models.append(bm.model)
        inits.append(s)
        ps.append(p)
    ctrl = np.tile([0.0, 1.0], (2, 1000, 1))
    with sweep_worker.quiet_mujoco():
        shared = rollout.rollout(models, [mujoco.MjData(models[0])], np.array(inits), ctrl)[0]
        own = rollout.rollout(models[1], mujoco.MjData(models[1]), inits[1][None], ctrl[1:])[0]
    m = models[1]

    def anomaly(states, s0):
        texp = s0[0] + (np.arange(len(states)) + 1) * 1e-3
        return first_anomaly(states, texp, 1 + m.nq, RUNAWAY_MARGIN * speed_bound(ps[1]), m.nq, m.nv, m.na)

    texp = inits[1][0] + np.arange(1, 1001) * 1e-3
    late = np.abs(shared[1][:, 0] - texp) > 0.5e-3
    assert late.any()                                   # MuJoCo did reset the shared rollout
    # caught at the first row it runs away (B faster than physics explains), at or before the reset
    j, cause, why = anomaly(shared[1], inits[1])
    assert j is not None and j <= int(np.argmax(late)) and cause == "diverged", (j, why)
    assert anomaly(own[0], inits[1]) == (None, None, None)
    assert anomaly(shared[0], inits[0]) == (None, None, None)


@pytest.mark.parametrize("args, message", [
    (["--threads", "-1"], "--threads -1: must be a whole number from 1 to"),
    (["--threads", "0"], "--threads 0: must be a whole number from 1 to"),
    (["--dt", "0"], "--dt 0.0: the timestep must be a finite number > 0 s"),
    (["--dt", "nan"], "--dt nan: the timestep must be a finite number > 0 s"),
    (["--t-end", "0.0001"], "not a whole multiple of --dt 0.001 s (0.1 steps); the nearest valid values are 0.001 s"),
    (["--t-end", "0.0015"], "the nearest valid values are 0.001 s and 0.002 s"),
    (["--t-end", "-1"], "--t-end -1.0: must be a finite number > 0 s"),
    (["--grid", "R=-1,2"], "--grid R=-1.0: parameter R = -1.0 is outside its range (allowed: > 0 ohm)"),
    (["--grid", "l_L=-0.06"], "the track width must be > 0 m"),
    (["--workers", "2"], "--address and --workers are options of --engine ray"),
    (["--chunk", "0"], "--chunk 0: must be a whole number >= 1"),
    (["--resume", "--overwrite"], "--resume and --overwrite exclude each other"),
])
def test_bad_options_are_named_errors_and_write_nothing(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # an option is given once (a second --t-end is refused on its own)
    t_end = [] if "--t-end" in args else ["--t-end", "0.01"]
    rc = main(["sweep", "--scenario", "fig9", "--grid", "R_z=0.2", *t_end, *args, "--out", "S"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert message in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- --out, --resume

ARGS = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.2", "--grid", "l_T=0,0.02", "--t-end", "0.2", "--chunk", "1"]


def test_existing_out_is_refused_resume_of_complete_does_nothing(tmp_path, capsys):
    out = tmp_path / "S"
    assert main([*ARGS, "--out", str(out)]) == 0
    first = (out / "sweep.csv").read_bytes()
    stamp = (out / "sweep.csv").stat().st_mtime_ns
    capsys.readouterr()
    assert main([*ARGS, "--out", str(out)]) == 2
    assert "holds earlier results; pass --resume" in capsys.readouterr().err
    assert main([*ARGS, "--out", str(out), "--resume"]) == 0
    assert "already complete (4 point(s): 4 ok); nothing to do" in capsys.readouterr().out
    assert (out / "sweep.csv").stat().st_mtime_ns == stamp
    changed = [a if a != "l_T=0,0.02" else "l_T=0,0.03" for a in ARGS]
    assert main([*changed, "--out", str(out), "--resume"]) == 2
    assert "holds a different sweep: grid.l_T: was [0.0, 0.02], now [0.0, 0.03]" in capsys.readouterr().err
    assert main([*ARGS, "--set", "R=2.5", "--out", str(out), "--resume"]) == 2
    assert "params.R: was 2.0, now 2.5" in capsys.readouterr().err
    assert main([*ARGS, "--out", str(out), "--overwrite"]) == 0
    assert (out / "sweep.csv").read_bytes() == first
    assert not (tmp_path / "S.lock").exists()


def test_resume_drops_a_torn_last_line_and_completes_equal(tmp_path):
    ref = tmp_path / "ref"
    assert main([*ARGS, "--out", str(ref)]) == 0
    text = (ref / "sweep.csv").read_text()
    lines = text.splitlines(keepends=True)
    cut = tmp_path / "cut"
    cut.mkdir()
    # a sweep killed while writing its third point: header, 2 rows, half a row
    (cut / "sweep.csv").write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    man = json.loads((ref / "sweep.manifest.json").read_text())
    # what the sweep recorded after its second point was fsynced: the rows and the checksum of their bytes
    import hashlib
    kept = "".join(lines[:3]).encode()
    man.update(status="running", rows=2, csv_bytes=len(kept), csv_sha256=hashlib.sha256(kept).hexdigest())
    (cut / "sweep.manifest.json").write_text(json.dumps(man))
    assert main([*ARGS, "--out", str(cut), "--resume"]) == 0
    assert (cut / "sweep.csv").read_text() == text
    man = json.loads((cut / "sweep.manifest.json").read_text())
    assert man["status"] == "complete" and man["resumed_from"] == 2


def test_threads_engine_rows_do_not_depend_on_threads_or_chunks():
    grid = {"R_z": [0.0, 0.4], "l_T": [0.0, 0.01, 0.02]}
    a = sw.run_in_memory("fig9", grid, t_end=0.3, threads=1)
    from diffbot_mj.sweep._engines import ThreadsEngine
    spec = sw.make_spec("fig9", grid, t_end=0.3)
    with ThreadsEngine(2) as eng:
        b = [r for rows in eng.map_ordered(sweep_worker.run_chunk, spec, [(0, 1), (1, 4), (4, 6)]) for r in rows]
    assert [r["index"] for r in b] == list(range(6))
    assert a.rows == b


def test_progress_in_place_on_a_terminal_a_line_at_a_time_elsewhere():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        p = sw.SweepProgress(stream, 10, 0)
        p.update(4)
        p.update(10)
    assert "[4/10] points" in tty.getvalue() and "points/s" in tty.getvalue() and "s left" in tty.getvalue()
    lines = pipe.getvalue().splitlines()      # the first update and the end; the one between within 5 s
    assert "\r" not in pipe.getvalue() and len(lines) == 2, lines
    assert "[4/10] points" in lines[0] and "[10/10] points" in lines[1] and lines[1].startswith("sweep: ")
