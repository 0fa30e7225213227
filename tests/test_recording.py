"""The rollout recorder (chunked mujoco.rollout + sensors) records what the per-step recorder does.

Columns read straight from the state or a sensor are bit-identical: the chunked
rollout carries the solver's warmstart, so it integrates exactly as mj_step in a
loop. Columns derived from the chassis orientation (v_B, omega_B, alpha, tilt,
roll, pitch, friction demand, slip) differ by roundoff only: the recorder turns
the quaternion into a matrix in numpy, the per-step path reads MuJoCo's xmat
(measured: <= 3.6e-15 absolute on fig9 and fig10).
"""

import numpy as np
import pytest

from analytic import PAPER
from diffbot_mj import simulate_scenario

EXACT = ("i_L", "i_P", "omega_L", "omega_P", "x_B", "y_B", "z_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K",
         "z_L", "z_P", "z_K", "N_L", "N_P", "N_K", "N_K2", "n_other_contacts", "u_L", "u_P", "t")
ROUNDOFF = 1e-13


def _same(a, b):
    assert a.columns == b.columns and a.data.shape == b.data.shape
    for c in a.columns:
        x, y = a[c], b[c]
        assert np.array_equal(np.isnan(x), np.isnan(y)), c
        ok = ~np.isnan(x)
        if c in EXACT:
            assert np.array_equal(x[ok], y[ok]), (c, np.max(np.abs(x[ok] - y[ok])))
        else:
            assert np.max(np.abs(x[ok] - y[ok]), initial=0.0) <= ROUNDOFF, c


@pytest.mark.parametrize("kw", [
    dict(scenario="fig9", t_end=5.0),                                      # chunk boundaries at 2 s, 4 s
    dict(scenario="fig10", t_end=12.0, motor="builtin"),
    dict(scenario="fig8", t_end=2.0, integrator="implicitfast"),
    dict(scenario="fig9", t_end=3.0, params=PAPER.replace(mu=1.0)),       # sliding, lift-off
    dict(scenario="fig9", t_end=2.0, params=PAPER.replace(l_T=0.0)),      # with the outrigger caster
])
def test_rollout_recorder_equals_the_per_step_recorder(kw):
    kw = dict(kw)
    sc = kw.pop("scenario")
    _same(simulate_scenario(sc, recorder="python", **kw), simulate_scenario(sc, recorder="rollout", **kw))


def test_divergence_is_found_at_the_same_step_by_both():
    # the plugin refuses dt = 0.1 s (its current loop is unstable there); MuJoCo's own
    # dcmotor runs it, and the chassis then diverges
    a = simulate_scenario("fig9", dt=0.1, recorder="python", motor="builtin")
    b = simulate_scenario("fig9", dt=0.1, recorder="rollout", motor="builtin")
    assert a.meta["diverged_at"] == b.meta["diverged_at"] == pytest.approx(2.2)      # measured, both recorders
    assert a.meta["diverged_why"] == b.meta["diverged_why"]
    _same(a, b)


def test_callback_motor_cannot_use_the_rollout_recorder():
    with pytest.raises(ValueError, match="callback"):
        simulate_scenario("fig9", motor="callback", recorder="rollout", t_end=0.1)


def test_a_library_run_writes_no_mujoco_log_in_the_working_directory(tmp_path, monkeypatch, caplog):
    # MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the cwd; a run routes the text to the
    # diffbot_mj logger instead and restores the handler it found
    import mujoco

    monkeypatch.chdir(tmp_path)
    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(None)             # MuJoCo's default handler, whatever ran before in this process
    try:
        _run_without_handler(tmp_path, caplog)
    finally:
        mujoco.set_mju_user_warning(old)


def _run_without_handler(tmp_path, caplog):
    import mujoco

    tr = simulate_scenario("fig9", dt=0.1, motor="builtin")            # warns mjWARN_BADQACC at 2.3 s
    assert tr.meta["warnings"].get("mjWARN_BADQACC")
    assert list(tmp_path.iterdir()) == []
    assert any("MuJoCo warning: Nan, Inf or huge value in QACC" in r.getMessage() for r in caplog.records)
    assert mujoco.get_mju_user_warning() is None
