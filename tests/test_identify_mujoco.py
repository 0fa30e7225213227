"""Round trip through MuJoCo: logs of the MuJoCo robot with perturbed parameters, fitted back with the rigid model.

The rigid-body model matches MuJoCo (the native motor plugin, RK4 at 1 ms) to
~1e-8 of each signal's peak here (residual RMS of the noiseless fits: 6e-9 A on
~1 A currents); the paper model would miss it by its neglected CoG terms (4e-3)
and bias the fit. The logs are decimated to 200 Hz, the MCAP log's rate.
"""

import numpy as np
import pytest
from scipy import stats

import analytic
import diffbot_mj
from analytic import identify as I

pytestmark = pytest.mark.slow

BASE = analytic.PAPER
TRUTH = BASE.replace(R=BASE.R * 1.2, L=BASE.L * 0.8, R_z=0.35, k_v=BASE.k_v * 1.5, k_omega=BASE.k_omega * 0.7)
PERTURBED = ["R", "L", "R_z", "k_v", "k_omega"]


def mujoco_log(scenario, t_end=None):
    tr = diffbot_mj.simulate_scenario(scenario, TRUTH, dt=1e-3, t_end=t_end)
    log = I.LogData.from_trajectory(tr, source=f"{scenario} MuJoCo")
    keep = slice(None, None, 5)
    return I.LogData(log.t[keep], log.u[keep], log.y[keep], log.source)


@pytest.fixture(scope="module")
def fig9_log():
    return mujoco_log("fig9", t_end=8.0)


def test_fig10_noiseless_all_six_back_within_1e_3():
    """R, L, K, R_z, k_v, k_omega from the paper's values (K unperturbed: it must stay put).

    The first 40 s of the 80 s run: one period of u_P's pulse train, two of u_L's, so every combination of
    the two inputs. Measured relative errors: R, L, K, R_z, k_omega <= 1.9e-7; k_v 7.0e-4 (over the whole
    80 s: <= 1.9e-7 and 6.7e-4; over 20 s k_v is 8.7e-4, too near its bound). k_v moves the
    motor-side damping by k_v r_G^2 / 2 = 1.5e-7 N m s against k_r = 2e-3: its error is
    MuJoCo's remaining ~1e-8 mismatch magnified 1e4 times (docs/identification.md).
    """
    log = mujoco_log("fig10", t_end=40.0)
    sc = analytic.get_scenario("fig10")
    free = ["R", "L", "K", "R_z", "k_v", "k_omega"]
    res = I.fit(log, sc.params(BASE), free, "rigid")
    # noiseless: the estimate is checked against the truth below, the intervals mean nothing and it says so
    assert res.status == "noiseless", res.messages
    truth = sc.params(TRUTH)
    for n in free:
        assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=1e-3), n
    for n in ("R", "L", "K", "R_z", "k_omega"):
        assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=1e-5), n


def test_fig9_noiseless_back_within_1e_3(fig9_log):
    """fig9 (u = (0, 1)) hardly determines k_v (docs/identification.md): k_v stays fixed at its true value."""
    sc = analytic.get_scenario("fig9")
    free = ["R", "L", "K", "R_z", "k_omega"]
    res = I.fit(fig9_log, sc.params(BASE.replace(k_v=TRUTH.k_v)), free, "rigid")
    assert res.status == "noiseless", res.messages
    for n in free:
        assert res.estimates[n] == pytest.approx(getattr(sc.params(TRUTH), n), rel=1e-5), n


def test_fig9_noisy_95_percent_intervals_cover_the_truth(fig9_log):
    """The first 20 of the 80 seeds of benchmarks/study_interval_coverage.py x 5 parameters, 1 % noise
    on the six signals: at least 75 of the 100 intervals hold the truth.

    Binomial reasoning, safe even if a seed's five checks were fully correlated (a seed's misses
    tend to come together): then the seeds that hit all five are Binomial(20, 0.95), and fewer than
    75 hits means at most 14 such seeds, probability 3.3e-4 with right intervals (computed below).
    This short version catches intervals far too narrow (at 50 % coverage it fails surely); the
    study's 400 checks test the 90-99 % range (measured there: 372, 93 %). The paper-model test
    (tests/test_identify.py) checks each parameter on its own; this one that the same holds
    through MuJoCo and the rigid model.
    """
    sc = analytic.get_scenario("fig9")
    free = ["R", "L", "K", "R_z", "k_omega"]
    truth = sc.params(TRUTH)
    noiseless = I.fit(fig9_log, sc.params(BASE.replace(k_v=TRUTH.k_v)), free, "rigid")
    start = noiseless.params          # warm start: the estimator's spread does not depend on it
    peak = np.max(np.abs(fig9_log.y), axis=0)
    n_seeds = 20
    hits = 0
    n_ok = 0
    for seed in range(n_seeds):
        rng = np.random.default_rng(500 + seed)
        y = fig9_log.y + 0.01 * peak * rng.standard_normal(fig9_log.y.shape)
        res = I.fit(I.LogData(fig9_log.t, fig9_log.u, y), start, free, "rigid")
        # the residual checks hold their false alarms to 1e-3 a fit; the target is ok in >= 90 %
        n_ok += res.ok
        for n in free:
            lo, hi = res.interval95[n]
            hits += lo <= getattr(truth, n) <= hi
    m = n_seeds * len(free)
    assert stats.binom(n_seeds, 0.95).cdf(14) < 4e-4          # the false-alarm rate stated above
    assert hits >= 75, (hits, m)
    assert n_ok >= 0.9 * n_seeds, n_ok
