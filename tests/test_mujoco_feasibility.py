"""Every broken assumption is detected and named (never silent).

Each test constructs a run that breaks one assumption and checks that
:func:`diffbot_mj.assess` / :func:`diffbot_mj.compare` reports it by name.
Runs are short (<= 5 s) to keep the suite lean.
"""

import math

import mujoco
import numpy as np
import pytest

from analytic import PAPER, get_case
from analytic.inputs import Constant, Function
from analytic.scenarios import Scenario
from diffbot_mj import assess, compare, simulate_scenario


def failed(tr):
    return {f.assumption: f for f in assess(tr, tr.meta["params"]["mu"]).findings if not f.ok}


def test_clean_run_has_no_findings():
    tr = simulate_scenario("fig9", t_end=2.0)
    assert failed(tr) == {}


def test_slip_and_friction_saturation_detected():
    """fig9 needs |f_t|/f_n ~ 5.6 at the wheels (yaw drag 1.67 N m from a 0.1 m
    track on ~3 N loads); with mu = 2 the wheels slide."""
    tr = simulate_scenario("fig9", params=PAPER.replace(mu=2.0), t_end=5.0)
    bad = failed(tr)
    assert "friction demand within mu" in bad
    assert "left wheel rolls without slip" in bad or "right wheel rolls without slip" in bad
    assert bad["friction demand within mu"].t_first < 2.0


def test_tipping_and_lift_off_detected_without_the_outrigger():
    """Case C geometry, CoG outside the L-P-K triangle, no outrigger: it tips over."""
    c = get_case("C")
    sc = Scenario("C", Constant(c.u_L), Constant(c.u_P), 2.0, l_L=c.l_L, l_P=c.l_P)
    tr = simulate_scenario(sc, outrigger=False)
    bad = failed(tr)
    assert "no tipping" in bad and "planar motion" in bad
    assert any(k.endswith("on the ground") for k in bad)


def test_caster_lift_off_detected():
    """CoG behind the axle (l_T = -0.02): the caster unloads and leaves the ground."""
    tr = simulate_scenario("fig9", params=PAPER.replace(l_T=-0.02), t_end=1.0, outrigger=False)
    bad = failed(tr)
    assert "caster on the ground" in bad
    assert bad["caster on the ground"].t_first < 0.1


def test_mujoco_warning_and_nan_input_detected(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)         # MuJoCo writes MUJOCO_LOG.TXT into the cwd on warnings
    sc = Scenario("nan", Function(lambda t: math.nan if t > 0.5 else 0.0), Constant(1.0), 1.0)
    tr = simulate_scenario(sc)
    assert "mjWARN_BADCTRL" in tr.meta["warnings"]
    bad = failed(tr)
    assert "no MuJoCo warnings" in bad and "no divergence" in bad
    assert bad["no divergence"].t_first == pytest.approx(0.501)


def test_divergence_detected(tmp_path, monkeypatch):
    """Euler at dt = 0.1 s is unstable for the current loop (L/R = 25 ms).

    The plugin refuses that configuration when it compiles (tests/test_plugin_config.py);
    the Python callback motor runs it, and the runner must catch the divergence.
    """
    monkeypatch.chdir(tmp_path)
    tr = simulate_scenario("fig9", dt=0.1, integrator="euler", t_end=5.0, motor="callback")
    bad = failed(tr)
    assert "no divergence" in bad
    # caught at the first step a physical bound breaks, before MuJoCo's bad-qacc reset
    # could splice the trajectory: nothing is recorded after it
    assert tr.meta["diverged_at"] is not None and tr.meta["diverged_why"]
    assert tr.t[-1] < tr.meta["diverged_at"] and np.all(np.isfinite(tr["x_B"]))


def test_compare_fails_naming_the_assumption(tmp_path):
    from diffbot_mj.outputs import write_compare_outputs

    res = compare("fig9", PAPER.replace(mu=2.0), dt=2e-3)
    assert not res.ok
    assert not any(tmp_path.iterdir())      # compare measures; writing is the caller's job
    write_compare_outputs(res, tmp_path, 2e-3)
    assert any(f.startswith("friction demand within mu") for f in res.failures)
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "trajectory.csv").exists()
    import json
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ok"] is False and m["failures"] == res.failures


def test_default_callbacks_restored_after_failed_runs():
    assert mujoco.get_mjcb_act_dyn() is None and mujoco.get_mjcb_passive() is None
