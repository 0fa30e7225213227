"""Parameter sweeps: rollouts over a grid on the native plugin, several threads."""

import math

import mujoco
import numpy as np
import pytest
from mujoco import rollout

import diffbot_mj
from analytic import PAPER, get_scenario
from diffbot_mj import sweep as sw
from diffbot_mj._model import build_model
from diffbot_mj._runner import settle
from diffbot_mj.cli import main


def test_each_grid_point_is_its_own_run():
    grid = {"R_z": [0.0, 0.2], "l_T": [0.0, 0.02]}
    res = sw.sweep("fig9", grid, t_end=2.0, threads=2, progress=None)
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


def test_bad_grid_is_a_clear_error(capsys):
    assert main(["sweep", "--scenario", "fig9", "--grid", "Rz=0,1", "--out", "x"]) == 2
    assert "unknown parameter name 'Rz'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="expected name=v1,v2"):
        sw.parse_grid(["R_z"])
