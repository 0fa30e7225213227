"""Which input determines the parameters: PRBS sequences, the candidates' Fisher ranking, the prbs scenario.

Cost (measured on the shared 2-core machine): three paper-model fits of the 124 s prbs run at 100 Hz (~0.7 s
each), seven Fisher matrices of fig9 at 100 Hz (~0.4 s in all), two CLI calls (~3 s).
"""

import json
import os

import numpy as np
import pytest

import analytic
from analytic import design as D
from analytic import identify as I
from analytic.inputs import PRBS_TAPS, InputError, prbs, prbs_bits
from analytic.scenarios import IDENTIFICATION_SCENARIOS, PRBS_DESIGN, SCENARIOS
from diffbot_mj.cli import main

FREE8 = ["R", "L", "K", "R_z", "k_v", "k_omega", "m", "J_T"]


@pytest.mark.parametrize("order", sorted(PRBS_TAPS))
def test_prbs_is_a_maximal_length_sequence(order):
    """Every register state once per period: 2^(n-1) ones in 2^n - 1 bits, and the +-1 sequence's circular
    autocorrelation is -1 at every shift but 0 (a wrong tap gives a shorter cycle and breaks both)."""
    b = prbs_bits(order)
    n = 2**order - 1
    assert b.size == n and int(b.sum()) == 2 ** (order - 1)
    s = 2 * b - 1
    corr = np.array([s @ np.roll(s, k) for k in range(n)])
    assert corr[0] == n and np.all(corr[1:] == -1)
    # another seed is the same sequence shifted
    b2 = prbs_bits(order, seed=3)
    assert any(np.array_equal(b2, np.roll(b, k)) for k in range(n))


def test_prbs_refuses_bad_arguments_naming_them():
    with pytest.raises(InputError, match="prbs order = 4: allowed 5, 6"):
        prbs_bits(4)
    with pytest.raises(InputError, match=r"prbs seed = 0: the register's start state, allowed 1 \.\. 31"):
        prbs_bits(5, seed=0)
    with pytest.raises(InputError, match="prbs bit_time = -1.0 s must be > 0 s"):
        prbs(5, -1.0, 0.0, 1.0)


def test_the_prbs_scenario_is_for_identify_and_not_for_the_main_job():
    """prbs is registered apart from the paper's scenarios: get_scenario and 'simulate' know it, the main job
    (run-all) runs the paper's three only, and run-all --only refuses it."""
    from diffbot_mj import mainjob as run_all

    sc = analytic.get_scenario("prbs")
    assert "prbs" in IDENTIFICATION_SCENARIOS and "prbs" not in SCENARIOS
    assert run_all.MAIN_JOB_SCENARIOS == ("fig8", "fig9", "fig10")
    assert main(["run-all", "--only", "prbs", "--out", "o"]) == 2
    n_bits = 2 ** PRBS_DESIGN["order"] - 1
    assert sc.t_end == n_bits * PRBS_DESIGN["bit_time"] == 124.0
    t = np.arange(0.0, sc.t_end, 0.5)
    for u, seed in ((sc.u_L, PRBS_DESIGN["seeds"][0]), (sc.u_P, PRBS_DESIGN["seeds"][1])):
        assert set(np.unique(u(t))) == {-1.0, 1.0}
        edges = u.breakpoints(0.0, sc.t_end)
        assert np.all(np.mod(edges, PRBS_DESIGN["bit_time"]) == 0.0)      # every edge on a sample at 1-1000 Hz
        bits = (u(np.arange(n_bits) * PRBS_DESIGN["bit_time"]) > 0).astype(float)
        assert np.array_equal(bits, prbs_bits(PRBS_DESIGN["order"], seed))
    # the two motors' sequences are shifted, not equal: a turning and a straight component both
    assert not np.array_equal(sc.u_L(t), sc.u_P(t))


def test_the_prbs_run_is_identified_with_intervals_as_fisher_predicts():
    """The paper model's prbs run at 100 Hz with 1 % white noise, R, L, K, R_z, k_omega, J_T free from 0.8 x the
    truth: status ok for seeds 1-3, every estimate within 3.5 of its standard errors of the truth (18 z-values:
    false alarm 0.8 %; measured |z| <= 1.92), and each standard error the Cramer-Rao bound of the Fisher
    information at the truth within 3 % (measured 0.992-1.001; the fitted noise sigma alone scatters 0.6 %)."""
    sc = analytic.get_scenario("prbs")
    truth = sc.params().replace(l_T=0.0, R=2.4)
    tr = analytic.simulate(truth, sc.u_L, sc.u_P, sc.t_end, dt=1e-2, model="paper", alpha0=sc.alpha0)
    log = I.LogData.from_trajectory(tr)
    peak = np.max(np.abs(log.y), axis=0)
    free = ["R", "L", "K", "R_z", "k_omega", "J_T"]
    start = truth.replace(**{n: 0.8 * getattr(truth, n) for n in free})
    _, cr = I.fisher_information(log, truth, free, "paper", noise=dict(zip(I.SIGNALS, 0.01 * peak)))
    for seed in (1, 2, 3):
        y = log.y + 0.01 * peak * np.random.default_rng(seed).standard_normal(log.y.shape)
        res = I.fit(I.LogData(log.t, log.u, y), start, free, "paper")
        assert res.status == "ok", (seed, res.messages)
        for k, n in enumerate(free):
            z = (getattr(res.params, n) - getattr(truth, n)) / res.stderr[n]
            assert abs(z) < 3.5, (seed, n, z)
            assert res.stderr[n] / getattr(truth, n) / cr[k] == pytest.approx(1.0, abs=0.03), (seed, n)


@pytest.fixture(scope="module")
def fig9():
    sc = analytic.get_scenario("fig9")
    p = sc.params().replace(R=2.4)
    tr = analytic.simulate(p, sc.u_L, sc.u_P, 20.0, dt=1e-2, model="paper", alpha0=sc.alpha0)
    return I.LogData.from_trajectory(tr), p


def test_rank_inputs_on_fig9_puts_prbs_first_and_the_straight_run_last(fig9):
    """On fig9's grid (20 s at 100 Hz) with 1 % of fig9's peaks as the noise, eight parameters free: prbs's worst
    relative Cramer-Rao error is 2.24 x smaller than fig9's own (measured 8.27 against 18.5; m and k_v stay above
    1, which the report says), and fig8 (both motors alike) cannot see R_z. No noise is drawn: the numbers are
    deterministic, 2 % allows for the finite-difference Jacobian's roundoff on another BLAS."""
    from diffbot_mj.identify import fisher_report

    log, p = fig9
    sig = fisher_report(log, p, FREE8, "paper", 0.01)["noise_sigma"]
    scores = D.rank_inputs(log, p, FREE8, "paper", sig)
    names = [s.name for s in scores]
    assert names[0] == "prbs" and names[-1] == "fig8" and set(names) == {"this log", *D.CANDIDATES}
    by = {s.name: s for s in scores}
    assert by["this log"].rel_stderr == pytest.approx(by["fig9"].rel_stderr, rel=1e-12)
    assert by["fig9"].worst / by["prbs"].worst == pytest.approx(2.24, rel=0.02)
    assert by["fig8"].rel_stderr["R_z"] == np.inf
    assert all(by["prbs"].rel_stderr[n] <= by["fig9"].rel_stderr[n] for n in ("R", "L", "K", "R_z", "m", "J_T"))


def test_identify_fisher_inputs_prints_the_table_and_writes_it(tmp_path, capsys):
    d = tmp_path / "sim"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        assert main(["simulate", "--scenario", "prbs", "--dt", "0.01", "--out", str(d)]) == 0
        capsys.readouterr()
        rc = main(["identify", "--log", str(d / "run.mcap"), "--free", "R,K,J_T", "--fisher", "--inputs",
                   "all", "--out", str(tmp_path / "f")])
    finally:
        os.chdir(old)
    text = capsys.readouterr().out
    assert rc == 0 and list(cwd.iterdir()) == []
    assert "| input | R | K | J_T | worst |" in text
    rep = json.loads((tmp_path / "f" / "fisher.json").read_text())
    rows = {r["input"]: r for r in rep["inputs"]}
    assert set(rows) == {"this log", *D.CANDIDATES}
    # the log is the prbs run itself: its own inputs and the candidate are the same experiment, and none is better
    assert rows["this log"]["worst"] == pytest.approx(rows["prbs"]["worst"], rel=1e-9)
    assert rep["inputs"][0]["input"] == "this log" and rep["inputs"][1]["input"] == "prbs"
    assert "No candidate determines the parameters better than this log's own inputs." in text
    assert rows["fig8"]["worst"] is None          # fig8 cannot see R_z, J_T: strict JSON, no inf
