"""The controller designed on (16)-(18): its design against closed forms, the loop's behaviour, and the
closed-loop runs of MuJoCo against the analytic models (docs/control.md).

Cost (2 cores, loaded machine): about 15 s in all; the MuJoCo runs (a 10 s step, a 25 s piece of the
square) and the rigid RK4 of the square dominate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import analytic
from analytic.closedloop import Controller, simulate_closed_loop
from analytic.control import ControlError, check_sample_period, design, scalar_margins, step_metrics, zoh
from analytic.controllers import Odometry
from analytic.references import Square, VelocityStep
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, ClosedLoopScenario

P = CLOSED_LOOP_SCENARIOS["step_v"].params(analytic.PAPER)


@pytest.fixture(scope="module")
def d():
    return design(P)


def test_riccati_solution_satisfies_its_equation(d):
    A, B, Q, R, P_, K = d.Aa, d.Ba, d.Q, d.R, d.P, d.K
    res = A.T @ P_ @ A - P_ - A.T @ P_ @ B @ np.linalg.solve(R + B.T @ P_ @ B, B.T @ P_ @ A) + Q
    assert np.max(np.abs(res)) <= 1e-9 * np.max(np.abs(P_))
    assert np.allclose(K, np.linalg.solve(R + B.T @ P_ @ B, B.T @ P_ @ A), rtol=1e-12, atol=0)
    assert np.max(np.abs(d.eigenvalues())) < 1.0


def test_zoh_is_exact_on_a_scalar_system():
    a, b, T = -3.0, 2.0, 0.01
    Ad, Bd = zoh(np.array([[a]]), np.array([[b]]), T)
    assert Ad[0, 0] == pytest.approx(math.exp(a * T), rel=1e-14)
    assert Bd[0, 0] == pytest.approx(b * (math.exp(a * T) - 1) / a, rel=1e-13)


def test_margins_of_a_known_first_order_loop():
    # L(z) = k / (z - a): phase crossover at z = -1 (GM = (1 + a) / k); |L| = 1 where |e^{jwT} - a| = k
    k, a, T = 0.5, 0.6, 0.01
    m = scalar_margins(lambda z: k / (z - a), T)
    assert m.gain_margin == pytest.approx((1 + a) / k, rel=1e-9)
    c = (1 + a * a - k * k) / (2 * a)                 # cos(wT) at |L| = 1
    w = math.acos(c) / T
    pm = 180.0 + math.degrees(np.angle(k / (np.exp(1j * w * T) - a)))
    assert m.phase_margin == pytest.approx(pm, abs=1e-7)
    assert m.w_phase == pytest.approx(w, rel=1e-8)


def test_the_gain_margin_is_where_the_loop_loses_stability(d):
    """Scaling input u_L by its predicted gain margin puts a closed-loop eigenvalue on the unit circle."""
    gm = d.margins()["u_L"].gain_margin
    assert math.isfinite(gm) and gm > 1

    def rho(g):
        G = np.diag([g, 1.0])
        return np.max(np.abs(np.linalg.eigvals(d.Aa - d.Ba @ G @ d.K)))

    assert rho(gm) == pytest.approx(1.0, abs=1e-7)
    assert rho(0.99 * gm) < 1.0 < rho(1.01 * gm)


def test_paper_closed_loop_step_is_the_linear_prediction(d):
    pr = d.predictions()["steps"]["v_B"]
    r = simulate_closed_loop(CLOSED_LOOP_SCENARIOS["step_v"], analytic.PAPER, model="paper")
    m = step_metrics(r.trajectory.t, r.trajectory["v_B"], 0.05)
    # the same exact ZOH flow: the only differences are roundoff
    assert m.rise == pytest.approx(pr["rise"], rel=1e-9)
    assert m.settling == pytest.approx(pr["settling"], rel=1e-9)
    assert np.max(np.abs(r.col("u_L"))) == pytest.approx(pr["peak_u"], rel=1e-9)
    assert pr["peak_u"] < 1.0 and pr["largest_step_unsaturated"] > 0.05


def test_anti_windup_limits_the_overshoot_of_a_saturating_step():
    sc = ClosedLoopScenario("big_step", VelocityStep(v=0.12), 10.0, feedforward=False)
    runs = {aw: simulate_closed_loop(sc, analytic.PAPER, model="paper", anti_windup=aw) for aw in (True, False)}
    over = {aw: float(np.max(r.trajectory["v_B"])) / 0.12 - 1 for aw, r in runs.items()}
    sat = {aw: float(np.mean(r.col("saturated"))) for aw, r in runs.items()}
    assert sat[True] > 0 and sat[False] > 0                       # both saturate: 0.12 m/s > the 0.061 limit
    assert np.all(np.abs(runs[True].col("u_L")) <= 1.0)
    assert over[False] > 3 * over[True] and over[False] > 0.02     # windup overshoots; the clamp does not
    # a saturated sample leaves the integrators as they were (row k logs z after sample k's update)
    z = runs[True].col("z_v")
    s = runs[True].col("saturated").astype(bool)
    assert np.all(np.diff(z)[s[1:]] == 0) and np.any(np.diff(z)[~s[1:]] != 0)


def test_odometry_is_exact_on_a_constant_arc():
    p = P
    gv, gw = analytic.kinematic_rows(p)
    w = np.array([30.0, 40.0])                     # motor speeds [rad/s]
    v, om = gv @ w, gw @ w
    odo = Odometry(p, 0.0, 0.0, 0.3, (0.0, 0.0))
    T = 0.01
    for k in range(1, 501):
        x, y, a = odo.update(w * k * T)
    t = 500 * T
    R = v / om
    assert a == pytest.approx(0.3 + om * t, abs=1e-12)
    assert x == pytest.approx(R * (math.sin(0.3 + om * t) - math.sin(0.3)), abs=1e-12)
    assert y == pytest.approx(-R * (math.cos(0.3 + om * t) - math.cos(0.3)), abs=1e-12)


def test_the_rigid_models_scalar_rhs_is_its_rhs():
    from analytic.rigid import RigidModel

    rm = RigidModel(P.replace(l_T=0.03, l_L=0.02, l_P=0.07))
    f = rm.scalar_rhs()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, u = rng.normal(size=4) * [2, 2, 40, 40], rng.uniform(-1, 1, size=2)
        b = rm.rhs(x, u)
        assert np.allclose(f(*x, *u), b, rtol=1e-13, atol=1e-13 * np.max(np.abs(b)))


def test_sample_period_must_be_a_multiple_of_dt():
    assert check_sample_period(0.01, 1e-3) == 10
    with pytest.raises(ControlError, match="T_s = 0.0015"):
        check_sample_period(0.0015, 1e-3)
    with pytest.raises(ControlError, match="T_s"):
        check_sample_period(0.0, 1e-3)


def test_the_square_reference_is_continuous_and_closed():
    sq = Square()
    t = np.linspace(0, sq.duration(), 20001)
    R = np.array([sq.at(x) for x in t])
    h = t[1] - t[0]
    # no jumps: the speeds change at most by the profile's acceleration times the grid step
    assert np.max(np.abs(np.diff(R[:, 3]))) <= sq.a * h * (1 + 1e-9)
    assert np.max(np.abs(np.diff(R[:, 4]))) <= sq.w_dot * h * (1 + 1e-9)
    assert np.max(np.hypot(np.diff(R[:, 0]), np.diff(R[:, 1]))) <= sq.v * h * (1 + 1e-9)
    assert np.hypot(R[-1, 0], R[-1, 1]) < 1e-12
    assert np.max(R[:, 3]) == pytest.approx(0.08) and np.max(R[:, 4]) == pytest.approx(0.5)


def test_mujoco_step_v_matches_the_rigid_loop_and_the_prediction():
    from diffbot_mj.closedloop._compare import TARGETS
    from diffbot_mj.closedloop import compare_closed_loop

    res = compare_closed_loop(CLOSED_LOOP_SCENARIOS["step_v"], analytic.PAPER)
    assert res.ok, res.failures
    rel = res.metrics["closed_loop"]["step_vs_prediction"]["relative_difference"]
    # straight line: the rigid terms vanish and MuJoCo's contacts do not move the wheels (measured 1e-7)
    assert max(rel.values()) <= 1e-5 < TARGETS["step_rel"]


def test_the_closed_loop_is_judged_by_checks_and_a_stopped_run_sets_its_status(monkeypatch):
    """Every target is a Check with its value and tolerance; MuJoCo's run is judged as every run is
    (comparison.judge_run), so a run that stopped is the status "diverged", not "ok". The stop is written into
    the run's record here (Euler at 5 ms does not diverge); 2 s of step_v, about 1 s of CPU."""
    import json

    from diffbot_mj.closedloop import _compare as closedloop_compare
    from diffbot_mj.closedloop._compare import TARGETS
    from diffbot_mj.closedloop import compare_closed_loop

    real = closedloop_compare.simulate_closed_loop

    def stopped(*a, **k):
        r = real(*a, **k)
        r.trajectory.meta.update(diverged_at=1.0, diverged_cause="diverged", diverged_why="stopped here by the test")
        return r
    monkeypatch.setattr(closedloop_compare, "simulate_closed_loop", stopped)
    res = compare_closed_loop(CLOSED_LOOP_SCENARIOS["step_v"], analytic.PAPER, t_end=2.0, dt=0.005,
                              integrator="euler")
    assert res.status == "diverged" and res.metrics["status"] == "diverged" and not res.ok
    assert "stopped here by the test" in res.status_reason
    c = {c.name: c for c in res.checks}
    i_l = c["closed loop MuJoCo vs rigid: i_L"]
    assert i_l.tolerance == TARGETS["signal_rel"] and i_l.value > i_l.tolerance and i_l.fails    # Euler at 5 ms
    assert c["closed loop MuJoCo vs rigid: path of B"].unit == "m"
    assert res.failures == res.metrics["failures"] == [x.message for x in res.checks if x.fails]
    json.dumps(res.metrics["checks"], allow_nan=False)


def test_mujoco_square_in_the_paper_world_follows_the_rigid_loop():
    """25 s of the square (the first side and the start of the first turn)."""
    from diffbot_mj.closedloop._compare import TARGETS
    from diffbot_mj.closedloop import compare_closed_loop

    res = compare_closed_loop(CLOSED_LOOP_SCENARIOS["square"], analytic.PAPER, t_end=25.0)
    assert res.ok, res.failures
    vs = res.metrics["closed_loop"]["mujoco_vs"]["rigid"]
    # measured 2.5e-7 of omega_B's peak and 2 um over the whole square; the open loop's fig9 budget is 2e-5
    assert max(s["max_rel"] for s in vs["signals"].values()) <= TARGETS["signal_rel"] / 10
    assert vs["path_max"] <= TARGETS["path"] / 10
    sc = res.metrics["closed_loop"]["models"]["mujoco"]
    assert sc["odometry_drift"]["position_max"] < 1e-4
    assert sc["saturation"]["time"] == 0.0


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--scenario", "square", "--encoder-cpr", "-1"], ["--encoder-cpr", "-1"]),
    (["simulate", "--scenario", "square", "--set", "T_s=0.0015"], ["T_s = 0.0015", "dt"]),
    (["simulate", "--scenario", "square", "--set", "T_s=0"], ["T_s", "0"]),
    (["simulate", "--scenario", "square", "--set", "T_s=0.03"], ["T_s = 0.03", "samples"]),
    (["simulate", "--scenario", "fig8", "--controller", "lqr"], ["--controller", "closed-loop"]),
    (["compare", "--scenario", "fig9", "--pose-source", "truth"], ["--pose-source", "closed-loop"]),
    (["simulate", "--scenario", "square", "--model", "paper-dae"], ["paper-dae"]),
    (["compare", "--scenario", "square", "--motor", "builtin"], ["--motor builtin", "plugin"]),
    (["simulate", "--scenario", "square", "--model", "rigid", "--physics", "real"], ["--physics"]),
    (["simulate", "--scenario", "square", "--set", "l_L=0.02"], ["l_L", "square"]),
    (["compare", "--scenario", "square", "--live"], ["--live", "closed-loop"]),
    (["simulate", "--scenario", "lemniscate", "--speed", "2"], ["--speed"]),
    (["sweep", "--scenario", "square", "--grid", "u_L=0.5"], ["--grid u_L", "closed loop"]),
    (["sweep", "--scenario", "step_v", "--grid", "T_s=0.0015"], ["--grid T_s=0.0015", "dt"]),
    (["sweep", "--scenario", "step_v", "--grid", "T_s=0.03"], ["--grid T_s=0.03", "samples"]),
])
def test_bad_closed_loop_inputs_exit_2_named(tmp_path, capsys, argv, words):
    from diffbot_mj.cli import main

    out = tmp_path / "out"
    assert main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv", [["--pose-source", "gps"], ["--controller", "pid"], ["--encoder-cpr", "1.5"]])
def test_bad_closed_loop_choices_exit_2(tmp_path, capsys, argv):
    from diffbot_mj.cli import main

    assert main(["simulate", "--scenario", "square", "--out", str(tmp_path / "o")] + argv) == 2
    assert argv[0] in capsys.readouterr().err


def test_a_closed_loop_sweep_maps_where_the_nominal_design_saturates(tmp_path):
    """The controller designed on the paper's U_0 = 10 V on robots with 10 V and 5 V (2 s of step_v)."""
    from diffbot_mj.sweep import make_spec
    from diffbot_mj.sweep._point import run_point

    spec = make_spec("step_v", {"U_0": [10.0, 5.0]}, t_end=2.0)
    rows = [run_point(spec, i) for i in range(spec.n_points)]
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    # the design's first duty (0.82 at 10 V) would need 1.64 at 5 V: the 5 V robot saturates, the 10 V one not
    assert rows[0]["saturated_s"] == 0.0 and rows[1]["saturated_s"] > 0.1
    assert rows[0]["max_rel_error_vs_rigid"] < 1e-6 and rows[1]["emergent"] == "valid"


def test_a_closed_loop_sweep_reads_back_its_scores_as_numbers(tmp_path):
    """sweep.csv read back (a resume keeps its rows, the report reads them) gives the closed-loop scores as the
    run made them: floats, or None where a score does not apply (step_v follows no path), never the CSV's text."""
    from diffbot_mj.cli import main
    from diffbot_mj.sweep import make_spec
    from diffbot_mj.sweep._files import iter_rows
    from diffbot_mj.sweep._point import CLOSED_LOOP_COLUMNS, run_point

    assert main(["sweep", "--scenario", "step_v", "--grid", "U_0=10,5", "--t-end", "2", "--threads", "1",
                 "--out", str(tmp_path / "s")]) == 0
    spec = make_spec("step_v", {"U_0": [10.0, 5.0]}, t_end=2.0)
    read = list(iter_rows(tmp_path / "s" / "sweep.csv", spec))
    for i, r in enumerate(read):
        made = run_point(spec, i)
        assert {c: r[c] for c in CLOSED_LOOP_COLUMNS} == {c: made[c] for c in CLOSED_LOOP_COLUMNS}, (r, made)
    assert read[1]["saturated_s"] > 0.1 and read[0]["tracking_max_m"] is None


def test_quantised_encoders_keep_the_square_and_the_odometry():
    """20 s of the square on the paper model with 512 counts per motor revolution: the speed estimate's
    quantum is 2 pi / 512 / T_s = 1.2 rad/s (motor side); measured over the whole square: 5.5 mm tracking,
    25 um odometry drift."""
    exact = simulate_closed_loop(CLOSED_LOOP_SCENARIOS["square"], analytic.PAPER, model="paper", t_end=20.0)
    enc = simulate_closed_loop(CLOSED_LOOP_SCENARIOS["square"], analytic.PAPER, model="paper", t_end=20.0,
                               encoder_cpr=512)
    q = 2 * math.pi / 512
    odo = np.hypot(enc.col("x_odo") - enc.trajectory["x_B"][::10], enc.col("y_odo") - enc.trajectory["y_B"][::10])
    gv = analytic.kinematic_rows(P)[0]
    # the plant is exact, the controller sees quantised angles: its odometry is at most a count per wheel behind
    assert np.max(odo) <= 2 * q * float(np.sum(gv)) + 1e-9
    e = np.hypot(enc.trajectory["x_B"] - exact.trajectory["x_B"], enc.trajectory["y_B"] - exact.trajectory["y_B"])
    assert 0 < np.max(e) < 1e-3
