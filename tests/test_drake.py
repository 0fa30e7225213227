"""The robot in Drake (diffbot_mj.drake) against the rigid model, and through the CLI.

Measured (Drake 1.51.1, SAP, fig9 on the paper world, 5 s; benchmarks/bench_drake.py runs 20 s and
the other scenarios): every signal's error against the rigid model halves with dt (first order:
omega_L 5.79e-4, 2.88e-4, 1.44e-4 of its peak at dt = 1, 0.5, 0.25 ms), the two-level extrapolation
2 y(dt/2) - y(dt) leaves <= 2.7e-6 (omega_L) and <= 2.9e-7 m on the contact points, inside MuJoCo's
tolerances (2e-5 of each peak, 0.1 mm). The first second measured here: ratios 1.98 ... 2.01 (i_P 2.26),
extrapolated <= 3.9e-6 (v_B), points <= 6.4e-8 m; at rest N_L = 3.06562 N, N_K = 6.13126 N (statics 3.065625, 6.13125).
Cost: ~12 s (two Drake runs of 1 s, a CLI run at dt = 10 ms, two refusals), and ~5 s for the
pulses and case D from rest (four runs of 1 s).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

import analytic
from analytic import PAPER, get_scenario
from diffbot_mj.cli import main
from analytic.integration_error import richardson
from diffbot_mj.simulation import ALL_COLUMNS

FIG9 = get_scenario("fig9")


@pytest.fixture(scope="module")
def drake_sim():
    pytest.importorskip("pydrake")
    from diffbot_mj import drake as drake_sim

    return drake_sim


@pytest.fixture(scope="module")
def fig9_runs(drake_sim):
    T = 1.0
    runs = [drake_sim.simulate_drake(FIG9, PAPER, dt=h, t_end=T) for h in (1e-3, 5e-4)]
    ref = analytic.simulate(FIG9.params(PAPER), FIG9.u_L, FIG9.u_P, T, dt=1e-3, model="rigid", alpha0=FIG9.alpha0)
    return runs, ref


def test_drake_is_first_order_and_extrapolates_to_the_rigid_model(fig9_runs):
    (coarse, fine), ref = fig9_runs
    r = richardson(coarse, fine, ref)
    for s in ("i_L", "omega_L", "omega_P", "v_B", "omega_B"):
        # first order: the error halves with dt (i_P, nearly constant in fig9's first second, is
        # excluded from the ratio: its error is the 1e-6 start transient of a constant)
        assert 1.8 < r[s]["coarse"] / r[s]["fine"] < 2.2, (s, r[s])
    for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"):
        assert r[s]["extrapolated"] <= 2e-5, (s, r[s])        # MuJoCo's signal tolerance
        assert r[s]["extrapolated"] < r[s]["coarse"], s
    for s in ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        assert r[s]["extrapolated"] <= 1e-4, (s, r[s])        # MuJoCo's 0.1 mm on contact points


def test_drake_records_mujoco_s_columns_and_the_static_loads(fig9_runs):
    from diffbot_mj.contact_law import static_loads

    (coarse, _), _ = fig9_runs
    assert coarse.columns == ALL_COLUMNS
    n = static_loads(FIG9.params(PAPER))
    for k in "LPK":
        # the paper world at rest: statics, to the settle's residual motion
        assert coarse[f"N_{k}"][0] == pytest.approx(n[k], rel=1e-4), k
    assert coarse.meta["model"] == "drake" and coarse.meta["contact_approximation"] == "sap"


def test_model_drake_refuses_mujoco_options(drake_sim, tmp_path, capsys):
    rc = main(["simulate", "--scenario", "fig9", "--model", "drake", "--motor", "plugin", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "--motor applies to --model mujoco only" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_without_drake_the_command_exits_2_saying_how_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "pydrake", None)        # import pydrake raises ImportError
    rc = main(["simulate", "--scenario", "fig9", "--model", "drake", "--out", str(tmp_path / "x")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "pip install 'diffbot-mj[drake]'" in err and "--model drake" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("value,needle", [("bullet", "unknown simulator(s) ['bullet']"),
                                          ("drake", "compare always runs MuJoCo"),
                                          ("mujoco,mujoco", "named twice"),
                                          ("mujoco,", "unknown simulator(s) ['']")])
def test_bad_simulators_are_named(value, needle, tmp_path, capsys):
    rc = main(["compare", "--scenario", "fig9", "--simulators", value, "--out", str(tmp_path / "x")])
    assert rc == 2
    err = capsys.readouterr().err
    assert needle in err and "allowed" in err
    assert not (tmp_path / "x").exists()


def test_sweep_refuses_bad_simulators(tmp_path, capsys):
    rc = main(["sweep", "--scenario", "fig9", "--grid", "mu=1", "--simulators", "ode", "--out", str(tmp_path / "s")])
    assert rc == 2 and "unknown simulator(s) ['ode']" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_a_sap_stall_is_detected():
    """SAP stops a slowly accelerating state when the per-step change falls under its stopping tolerance
    (measured: fig8, dt = 0.25 ms, from t = 16.75 s): bit-identical speeds while a current changes."""
    from diffbot_mj.drake._sim import STALL_STEPS, sap_stall

    col = {c: k for k, c in enumerate(ALL_COLUMNS)}
    data = np.zeros((400, len(ALL_COLUMNS)))
    data[:, col["i_L"]] = np.linspace(2.0, 1.0, 400)
    data[:, col["omega_L"]] = data[:, col["omega_P"]] = np.minimum(np.arange(400), 150) * 0.1
    data[:, col["v_B"]] = np.minimum(np.arange(400), 150) * 1e-3
    assert sap_stall(data, col, 1e-3) == pytest.approx(0.150)
    data[:, col["omega_L"]] = np.arange(400) * 0.1           # still moving: no stall
    assert sap_stall(data, col, 1e-3) is None
    assert STALL_STEPS == 100


def _pulses_and_a_case():
    from analytic.inputs import PulseTrain
    from diffbot_mj.comparison import case_scenario

    # fig10's amplitudes with periods 20x shorter, so that a pulse edge (left off at 0.5 s) falls in
    # the first second; and case D from rest (l_L = 0: the outrigger caster), its first second
    pulses = analytic.Scenario("fig10-fast", PulseTrain(0.3, 1.0), PulseTrain(0.4, 2.0), 1.0,
                               figure="fig10's pulses, periods / 20")
    return pulses, case_scenario(analytic.get_case("D"), PAPER)


@pytest.mark.parametrize("which", [0, 1], ids=["fig10-pulses", "caseD-from-rest"])
def test_drake_is_first_order_on_pulses_and_from_rest(drake_sim, which):
    """The short form of ``benchmarks/bench_drake.py --study fig10,A,B,C,D`` (80 s and 56 s there).

    Measured over 1 s (dt = 1 ms, 0.5 ms): the speeds' errors halve (ratios 1.999 ... 2.008), the
    two-level extrapolation leaves <= 5.0e-6 (pulses, v_B) and <= 1.0e-5 (case D, v_B) of each peak,
    and <= 5.8e-8 m on the contact points; the currents' error is the start transient (6.6e-7,
    ratio 2.2-2.3), left out of the ratio. No SAP stall within the second. ~5 s of CPU.
    """
    sc = _pulses_and_a_case()[which]
    T = 1.0
    runs = [drake_sim.simulate_drake(sc, PAPER, dt=h, t_end=T) for h in (1e-3, 5e-4)]
    assert [tr.meta["stalled_at"] for tr in runs] == [None, None]
    ref = analytic.simulate(sc.params(PAPER), sc.u_L, sc.u_P, T, dt=1e-3, model="rigid", alpha0=sc.alpha0)
    r = richardson(runs[0], runs[1], ref)
    for s in ("omega_L", "omega_P", "v_B", "omega_B"):
        assert 1.9 < r[s]["coarse"] / r[s]["fine"] < 2.1, (s, r[s])     # first order
    for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"):
        assert r[s]["extrapolated"] <= 2e-5, (s, r[s])                  # MuJoCo's signal tolerance
    for s in ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        assert r[s]["extrapolated"] <= 1e-4, (s, r[s])                  # and 0.1 mm on contact points


def _wheel_steps(drake_sim, solver: str, deficit: float, n: int = 30, dt: float = 1e-3) -> np.ndarray:
    """The left wheel's speed over ``n`` steps from fig8's rigid steady state with the speeds short by ``deficit``."""
    from analytic.rigid import steady_state_rigid

    p = get_scenario("fig8").params(PAPER)
    ss = steady_state_rigid(p, 1.0, 1.0)
    s = drake_sim.Session(drake_sim.build(p, dt, "paper", solver=solver))
    drake_sim.settle(s, 0.0, 0.05)
    _, v = s.state()
    v[s.wheel_v[0]] = v[s.wheel_v[1]] = (1 - deficit) * ss["omega_L"] / p.p_G      # rolling, along heading 0
    v[s.v0 + 3] = (1 - deficit) * ss["v_B"]
    s.robot.plant.SetVelocities(s.pctx, v)
    s.dctx.get_mutable_discrete_state(0).SetFromVector(np.array([ss["i_L"], ss["i_P"]]))
    s.set_duty([1.0, 1.0])
    w = []
    for k in range(n):
        s.advance((k + 0.5) * dt)
        w.append(s.state()[1][s.wheel_v[0]])
    return np.array(w)


def test_sap_keeps_the_previous_velocities_when_a_step_changes_them_by_less_than_1e_6(drake_sim):
    """Why SAP stalls (fig8 at dt/4 from 16.75 s, dt/2 from 19.5 s, case A at dt from 22.3 s): its Newton
    iteration starts from the previous velocities and stops at once when the momentum residual is below
    rel_tolerance 1e-6 of the momentum (D-scaled; the wheels' reflected inertia dominates it), i.e. when the
    step's relative velocity change is below ~1e-6. Measured on fig8's run at dt = 1 ms: the change per step,
    scaled to dt/4, dt/2 and dt, reaches 1.0e-6 at 16.75 s, 19.5 s and (extrapolated) 22.3 s, the three
    stall times. Here, from the steady state with the speeds 3 % short (2.7e-6 ... 6.3e-6 per step, rising
    with the currents) both solvers move, alike to 1e-4; 0.1 % short (8.8e-8 ... 2.0e-7 per step) SAP returns
    the same velocities, bit for bit, while TAMSI (which always takes its Newton step) moves them.
    pydrake 1.51.1 does not expose SAP's tolerance. ~2 s of CPU (four 80-step runs)."""
    sap, tamsi = (np.diff(w) / w[1:] for w in (_wheel_steps(drake_sim, s, 3e-2) for s in ("sap", "tamsi")))
    assert np.all(sap > 2e-6) and np.all(sap < 7e-6), sap                # above the tolerance: every step moves
    assert np.allclose(sap, tamsi, rtol=1e-3), (sap, tamsi)
    stuck = _wheel_steps(drake_sim, "sap", 1e-3)
    assert np.all(np.diff(stuck) == 0.0)                                 # below it: SAP keeps them
    moving = np.diff(_wheel_steps(drake_sim, "tamsi", 1e-3)) / stuck[1:]
    assert np.all(moving > 5e-8) and np.all(moving < 1e-6), moving


def test_the_tamsi_reference_is_for_the_paper_world_only(drake_sim):
    with pytest.raises(ValueError, match="coupler constraints need SAP"):
        drake_sim.build(PAPER, 1e-3, "real", solver="tamsi")
    with pytest.raises(ValueError, match="solver = 'pgs': must be one of sap, tamsi"):
        drake_sim.build(PAPER, 1e-3, "paper", solver="pgs")
