"""identify stays honest on logs that are not the model plus white noise.

Garbage in (duplicated, unknown or absurd columns) is exit 2; a fit the
residual checks reject (a sensor offset below the noise, a wrong geometry) is
``model_error``, exit 1; coloured noise alone is not flagged; with the offsets
as nuisance parameters the intervals cover the truth again; every JSON written
is strict. The benchmark with the full replicate counts is
benchmarks/bench_identify_coverage.py; here a few fixed seeds of each case.

Cost (measured on the shared 2-core machine): about 60 s in all, most of it
the 24 paper-model fits of the replicate tests (~1-3 s each with the holdout
refit).
"""

import json

import numpy as np
import pytest

import analytic
from analytic import identify as I
from analytic import residuals
from diffbot_mj.cli import main

FREE = ["R", "L", "K", "R_z", "k_omega"]
SC = analytic.get_scenario("fig9")
# the paper model's own robot has its centre of gravity on the axle (l_T = 0, where the rigid model's
# extra terms vanish); RIGID_TRUTH is the same robot with the CoG 2 cm ahead, which the paper model misses
RIGID_TRUTH = SC.params().replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11)
TRUTH = RIGID_TRUTH.replace(l_T=0.0)
START = TRUTH.replace(**{n: 0.8 * getattr(TRUTH, n) for n in FREE})
GEOM = ["--set", "l_L=0.05", "--set", "l_P=0.05"]


@pytest.fixture(scope="module")
def clean():
    """fig9 on the paper model, 20 s at 100 Hz (2001 samples a signal)."""
    tr = analytic.simulate(TRUTH, SC.u_L, SC.u_P, 20.0, dt=1e-2, model="paper", alpha0=SC.alpha0)
    return I.LogData.from_trajectory(tr)


def ar1(rng, n, rho):
    """(n, 6) AR(1) noise of unit variance, started in its stationary distribution."""
    from scipy.signal import lfilter

    e = rng.standard_normal((n, 6)) * np.sqrt(1 - rho**2)
    e[0] /= np.sqrt(1 - rho**2)
    return lfilter([1.0], [1.0, -rho], e, axis=0)


def replicate(log, case, seed):
    """``white``: 1 % of each signal's peak; ``ar1``: the same level, AR(1) rho = 0.95; ``offset``: white plus
    0.3 % of the peak on both currents (smaller than the noise, like a Hall sensor's)."""
    rng = np.random.default_rng(seed)
    peak = np.max(np.abs(log.y), axis=0)
    noise = ar1(rng, log.t.size, 0.95) if case == "ar1" else rng.standard_normal(log.y.shape)
    y = log.y + 0.01 * peak * noise
    if case == "offset":
        y[:, :2] += 0.003 * peak[:2]
    return I.LogData(log.t, log.u, y)


def covers(res):
    return [res.interval95[n][0] <= getattr(TRUTH, n) <= res.interval95[n][1] for n in FREE]


SEEDS = range(3)


@pytest.mark.parametrize("case", ["white", "ar1"])
def test_noise_alone_white_or_coloured_is_ok_and_covered(clean, case):
    """Measured over 20 seeds: ok 20/20 for white and AR(1); coverage 18-20/20 per parameter. Three seeds
    here: all ok, and at most one miss per parameter (a 95 % interval misses 2 of 3 with probability 0.7 %)."""
    results = [I.fit(replicate(clean, case, s), START, FREE, "paper") for s in SEEDS]
    assert [r.status for r in results] == ["ok"] * len(SEEDS), [r.messages for r in results]
    hits = np.sum([covers(r) for r in results], axis=0)
    assert np.all(hits >= len(SEEDS) - 1), dict(zip(FREE, hits))
    if case == "ar1":
        # the noise model found the colour: AR(p >= 1) on every signal, so the checks are on its innovations
        assert all(len(c.ar) >= 1 for r in results for c in r.checks)


def test_an_offset_below_the_noise_is_model_error_and_nuisance_offsets_recover_it(clean):
    """0.3 % current offsets under 1 % noise: without nuisance terms the residual checks flag every seed
    (measured 20/20 on this log, the currents named); with --nuisance offsets the fit is ok and covers."""
    hits = np.zeros(len(FREE))
    off_hits = np.zeros(2)
    for s in SEEDS:
        log = replicate(clean, "offset", s)
        bad = I.fit(log, START, FREE, "paper")
        assert bad.status == "model_error", (s, bad.status)
        assert any("i_L fails" in m or "i_P fails" in m for m in bad.messages)
        good = I.fit(log, START, FREE, "paper", nuisance=("offsets",))
        assert good.ok, (s, good.messages)
        peak = np.max(np.abs(clean.y), axis=0)
        for j, sig in enumerate(("i_L", "i_P")):
            lo, hi = good.nuisance_interval95[f"offset_{sig}"]
            off_hits[j] += lo <= 0.003 * peak[j] <= hi
        hits += covers(good)
    # each interval misses 2 of 3 with probability 0.7 % (a seed's misses come together: the estimates
    # are correlated, so this is per parameter)
    assert np.all(off_hits >= len(SEEDS) - 1), off_hits
    assert np.all(hits >= len(SEEDS) - 1), dict(zip(FREE, hits))


def test_a_wrong_geometry_is_not_called_ok(tmp_path, capsys):
    """fig8's CSV fitted without its l_L = l_P = 0.05 (the paper's Table I geometry is assumed): R = 146 and
    K = 1.04 used to come out 'ok'. Now exit 1, a named check."""
    tr = analytic.simulate_scenario("fig8", analytic.get_scenario("fig8").params(), dt=0.02)
    log = I.LogData.from_trajectory(tr)
    noisy = replicate(log, "white", 1)
    path = tmp_path / "fig8.csv"
    cols = ["t", "u_L", "u_P", *I.SIGNALS]
    a = np.column_stack([noisy.t, noisy.u, noisy.y])
    path.write_text(",".join(cols) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in a) + "\n")
    out = tmp_path / "fit"
    rc = main(["identify", "--log", str(path), "--free", "R,K", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1, err
    d = json.loads((out / "identify.json").read_text())
    assert d["status"] != "ok" and "model_error" in d["status"].split("+"), d["status"]


def _csv(tmp_path, header, rows):
    p = tmp_path / "log.csv"
    p.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return p


@pytest.mark.parametrize("header, value, text", [
    (["t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "i_L"], None,
     "column(s) i_L appear more than once"),
    (["t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "speed"], None,
     "unknown column(s) 'speed'"),
    (["t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"], 1e300,
     "column i_L sample 3 (t = 0.03 s) is 1e+300; allowed |i_L| <= 1e+100"),
])
def test_garbage_columns_and_values_exit_2_naming_them(tmp_path, capsys, header, value, text):
    rows = [[k * 0.01] + [0.0] * (len(header) - 1) for k in range(20)]
    if value is not None:
        rows[3][3] = value
    out = tmp_path / "o"
    assert main(["identify", "--log", str(_csv(tmp_path, header, rows)), "--free", "R", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("value, text", [("bias", "'bias' unknown"), ("offsets,offsets", "each once"),
                                         ("", "allowed a comma-separated subset of offsets, gains")])
def test_bad_nuisance_is_exit_2(tmp_path, capsys, value, text):
    rows = [[k * 0.01] + [0.0] * 8 for k in range(20)]
    header = ["t", "u_L", "u_P", *I.SIGNALS]
    out = tmp_path / "o"
    assert main(["identify", "--log", str(_csv(tmp_path, header, rows)), "--free", "R", "--nuisance", value,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--nuisance" in err and text in err and "Traceback" not in err
    assert not out.exists()


def test_fisher_json_is_strict_where_a_parameter_is_unseen(tmp_path):
    """fig8 (u_L = u_P) does not see k_omega: its Cramer-Rao error is infinite, written as null."""
    tr = analytic.simulate_scenario("fig8", analytic.get_scenario("fig8").params(), dt=0.02)
    p = tr.write_csv(tmp_path / "trajectory.csv")
    out = tmp_path / "f"
    assert main(["identify", "--log", str(p), "--free", "R,R_z,k_omega", "--fisher", "--out", str(out), *GEOM]) == 0
    text = (out / "fisher.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    d = json.loads(text)
    assert d["rel_stderr_joint"]["k_omega"] is None


def test_the_checks_are_calibrated_on_pure_noise():
    """The tests' null distributions: on AR(1) rho = 0.95 noise alone (no fit), 20 seeds x 6 signals, each
    p-value below 0.01 in about 1 % of cases (measured over 200 seeds: 0.6 % input correlation, 1.7 %
    Ljung-Box), never below the per-test level a fit uses (1e-3 / 18)."""
    from scipy import stats

    tr = analytic.simulate(TRUTH, SC.u_L, SC.u_P, 20.0, dt=1e-2, model="paper", alpha0=SC.alpha0)
    u = np.column_stack([tr["u_L"], tr["u_P"]])
    lb, xc = [], []
    for seed in range(20):
        x = ar1(np.random.default_rng(seed), u.shape[0], 0.95)
        for c in residuals.check_signals(x, u, I.SIGNALS, np.ones(6)):
            lb.append(c.ljung_box_p)
            xc.append(c.cross_p)
    lb, xc = np.array(lb), np.array(xc)
    # 120 p-values each: more than 6 below 0.01 has probability 4e-4 for a calibrated test
    assert stats.binom(120, 0.01).sf(6) < 5e-4
    assert np.sum(lb < 0.01) <= 6 and np.sum(xc < 0.01) <= 6
    assert lb.min() > residuals.FAMILY_ALPHA / 18 and xc.min() > residuals.FAMILY_ALPHA / 18
    # and they are not vacuous: uniform p-values have a median of 0.5
    assert 0.3 < np.median(lb) < 0.7 and 0.3 < np.median(xc) < 0.7


def test_an_interval_reaching_below_zero_is_not_ok(clean):
    """fig9 hardly sees k_v (relative Cramer-Rao error 7.1 alone at 1 % noise, docs/identification.md): its
    linearised interval reaches below 0, which a positive parameter cannot; the fit says so, exit-1 status."""
    res = I.fit(replicate(clean, "white", 5), TRUTH, ["R", "k_v"], "paper")
    assert "interval-outside-range" in res.status.split("+"), res.status
    assert res.interval95["k_v"][0] < 0
    assert any("k_v [" in m and "does not determine it" in m for m in res.messages)


def test_the_paper_model_on_a_robot_with_its_cog_ahead_is_model_error_with_the_shift_it_causes():
    """fig9 of the rigid model (CoG 2 cm ahead of the axle), 1 % white noise, fitted with the paper model:
    k_omega comes out 6.7-6.8 standard errors high (its 95 % interval covered the truth 0 of 40 times)
    while the residual tests pass, because what the parameters cannot absorb is 1.7 noise standard
    deviations over the whole log (the most powerful test at 1e-3 sees it 8 % of the time). Flagged from
    the omitted terms: every seed model_error naming k_omega. The predicted shift is checked against
    the paired truth: the same noise on the paper model's log, the two fits' difference (measured:
    within 2.6 % of the prediction for every parameter over 3 seeds; 5 % allowed). ~20 s."""
    rigid = I.LogData.from_trajectory(analytic.simulate(RIGID_TRUTH, SC.u_L, SC.u_P, 20.0, dt=1e-2, model="rigid",
                                                        alpha0=SC.alpha0))
    paper = I.LogData.from_trajectory(analytic.simulate(RIGID_TRUTH, SC.u_L, SC.u_P, 20.0, dt=1e-2, model="paper",
                                                        alpha0=SC.alpha0))
    start = RIGID_TRUTH.replace(**{n: 0.8 * getattr(RIGID_TRUTH, n) for n in FREE})
    peak = np.max(np.abs(rigid.y), axis=0)
    for s in SEEDS:
        e = 0.01 * peak * np.random.default_rng(s).standard_normal(rigid.y.shape)
        res = I.fit(I.LogData(rigid.t, rigid.u, rigid.y + e), start, FREE, "paper")
        assert "model_error" in res.status.split("+"), (s, res.status)
        assert any("centre-of-gravity" in m and "k_omega by +" in m for m in res.messages), res.messages
        om = res.omitted
        assert om["shift_se"]["k_omega"] > I.MAX_BIAS_SE and om["detect_power"] < 0.5
        # the residual tests alone pass: the flag comes from the omitted terms, not the residual
        assert all(not c.failed(residuals.FAMILY_ALPHA / 18) for c in res.checks)
        twin = I.fit(I.LogData(paper.t, paper.u, paper.y + e), start, FREE, "paper", checks=False)
        for n in FREE:
            moved = res.estimates[n] - twin.estimates[n]
            assert moved == pytest.approx(om["shift"][n], rel=0.05), (s, n, moved, om["shift"][n])


def test_a_straight_run_does_not_see_the_cog_terms_and_stays_ok():
    """fig8 (u_L = u_P, symmetric geometry): omega_B = 0, so the dropped terms m l_T omega_B^2 and
    m l_T v_B omega_B are 0 and the paper model is exact for the robot with l_T = 0.02: no shift, ok."""
    sc = analytic.get_scenario("fig8")
    assert RIGID_TRUTH.l_T * RIGID_TRUTH.m > 0
    tr = analytic.simulate(RIGID_TRUTH, sc.u_L, sc.u_P, 20.0, dt=1e-2, model="rigid", alpha0=sc.alpha0)
    log = I.LogData.from_trajectory(tr)
    sigma = 0.01 * np.max(np.abs(log.y), axis=0)
    # a gyro's noise does not vanish on a straight run (1 % of omega_B's peak would be 1e-18 rad/s, below
    # the models' roundoff, which the fit would then chase): 0.01 rad/s, 1 % of a 1 rad/s turn
    sigma[I.SIGNALS.index("omega_B")] = 0.01
    y = log.y + sigma * np.random.default_rng(2).standard_normal(log.y.shape)
    res = I.fit(I.LogData(log.t, log.u, y), RIGID_TRUTH.replace(R=2.0, K=0.09), ["R", "K"], "paper")
    assert res.ok, res.messages
    assert max(abs(z) for z in res.omitted["shift_se"].values()) < 1e-6, res.omitted


def test_a_real_physics_log_fitted_for_r_and_k_is_a_named_failure(tmp_path, capsys):
    """The MuJoCo robot of real parts (--physics real: rotor bodies, mu 1, the stated contact law; fig9's
    start lifts the caster) is neither analytic model: fitted with --free R,K its log used to come out 'ok'.
    Measured: the whole 20 s log is exit 1 (not-converged+model_error, the residual's lag-1 autocorrelation
    0.994; 21 s of CPU for identify alone); its first 2 s, kept by `diffbot recover` from the log cut short,
    the same finding (model_error, lag-1 autocorrelation 0.996, K = 0.073 against the log's 0.1) for 4.5 s.
    This test: simulate, cut, recover, identify in this process, about 9 s of CPU."""
    run, fit = tmp_path / "real", tmp_path / "fit"
    assert main(["simulate", "--scenario", "fig9", "--model", "mujoco", "--physics", "real", "--out", str(run)]) == 0
    data = (run / "run.mcap").read_bytes()
    cut, short = tmp_path / "cut.mcap", tmp_path / "short.mcap"
    cut.write_bytes(data[: len(data) * 13 // 100])        # about its first 2 s (2.5 MB for 20 s)
    assert main(["recover", str(cut), str(short)]) == 1    # a chunk was lost: the cut
    said = "".join(capsys.readouterr())
    last = float(said.split("last log time ")[1].split(" s")[0])
    assert 1.0 <= last <= 5.0, said
    rc = main(["identify", "--log", str(short), "--free", "R,K", "--out", str(fit)])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "FAIL: fit not trustworthy" in err and "model_error" in err and "Traceback" not in err
    text = (fit / "identify.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    d = json.loads(text)
    assert d["status"] != "ok" and "model_error" in d["status"].split("+"), d["status"]
