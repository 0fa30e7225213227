"""analytic.identify: round trips, identifiability, bounds, and the honesty of the intervals (paper model).

The logs here are the exact zero-order-hold paper model itself, so a noiseless
fit has no model error: what is left is roundoff and the fit's tolerances.
"""

import math

import numpy as np
import pytest
from scipy import stats

import analytic
from analytic import identify as I

SIX = ["R", "L", "K", "R_z", "k_v", "k_omega"]


def paper_log(truth, scenario="fig10", dt=5e-3, t_end=None):
    sc = analytic.get_scenario(scenario)
    tr = analytic.simulate(truth, sc.u_L, sc.u_P, t_end or sc.t_end, dt=dt, model="paper", alpha0=sc.alpha0)
    return I.LogData.from_trajectory(tr, source=f"{scenario} paper")


def noisy(log, seed, level=0.01):
    """Gaussian noise of ``level`` times each signal's peak on the six signals."""
    rng = np.random.default_rng(seed)
    peak = np.max(np.abs(log.y), axis=0)
    return I.LogData(log.t, log.u, log.y + level * peak * rng.standard_normal(log.y.shape), log.source)


# l_T = 0: the robot the paper model describes exactly (the rigid model's centre-of-gravity terms vanish);
# with l_T != 0 a paper fit of a turning run is model_error (tests/test_identify_honest.py)
START = analytic.get_scenario("fig10").params().replace(l_T=0.0)
TRUTH = START.replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11)


def start_for(free, factor=0.8):
    """The truth with the free parameters moved by ``factor``: the fixed ones are then right."""
    return TRUTH.replace(**{n: factor * getattr(TRUTH, n) for n in free})


def test_noiseless_round_trip_recovers_six_parameters_to_roundoff():
    res = I.fit(paper_log(TRUTH), START, SIX, "paper")     # START: the paper's values, K included
    # no noise: the estimate is exact and the tool says its intervals mean nothing
    assert res.status == "noiseless" and res.noiseless, res.messages
    assert any("intervals and the residual checks mean nothing" in m for m in res.messages)
    for n in SIX:
        # measured: k_v 3e-9 (its effect on the signals is ~1e-4 of k_r's), the others <= 1e-14
        assert res.estimates[n] == pytest.approx(getattr(TRUTH, n), rel=1e-7), n
    assert set(res.stderr) == set(SIX) and all(v is not None for v in res.stderr.values())


def test_fit_converges_from_the_other_side_and_at_another_rate():
    """100 Hz, start above the truth: any uniform rate works."""
    start = TRUTH.replace(R=3.0, L=0.07, K=0.15, R_z=0.1, k_omega=2.0)
    res = I.fit(paper_log(TRUTH, "fig9", dt=1e-2), start, ["R", "L", "K", "R_z", "k_omega"], "paper")
    assert res.status == "noiseless", res.messages
    for n in ["R", "L", "K", "R_z", "k_omega"]:
        assert res.estimates[n] == pytest.approx(getattr(TRUTH, n), rel=1e-8), n


def test_r_and_p_G_enter_only_as_their_ratio():
    res = I.fit(paper_log(TRUTH), start_for(["r"]), ["r", "p_G"], "paper")
    assert res.status == "rank-deficient+noiseless"
    assert res.stderr == {"r": None, "p_G": None} and res.interval95 == {"r": None, "p_G": None}
    # the null direction is exact: its singular value is the finite-difference error, ~1e-9 (measured 2e-9)
    assert res.singular_values[-1] / res.singular_values[0] < 1e-7
    assert [c.exponents for c in res.unidentified] == [{"r": 1.0, "p_G": 1.0}]
    (comb,) = res.identified
    assert comb.exponents == {"r": -1.0, "p_G": 1.0} and comb.text == "p_G/r"
    assert comb.value == pytest.approx(TRUTH.p_G / TRUTH.r, rel=1e-9)
    assert any("r*p_G is not seen" in m for m in res.messages)


def test_symmetric_geometry_cannot_separate_the_inertias():
    """l_L = l_P: J I, m g_v g_v^T and J_B g_w g_w^T are linearly dependent 2x2 matrices."""
    res = I.fit(paper_log(TRUTH), start_for(["J", "m", "J_T"]), ["J", "m", "J_T"], "paper")
    assert res.status == "rank-deficient+noiseless"
    assert len(res.unidentified) == 1 and len(res.identified) == 2
    assert all(v is None for v in res.stderr.values())
    assert np.all(np.isnan(res.correlation))


def test_without_a_voltage_everything_but_the_geometry_scales_together():
    free = ["R", "L", "K", "R_z", "U_0", "J", "k_r", "m", "J_T", "k_v", "k_omega"]
    res = I.fit(paper_log(TRUTH), start_for(free, 1.1), free, "paper")
    assert res.status == "rank-deficient+noiseless"
    # common scale; m vs J, J_T (inertias); k_v vs k_r, k_omega (drags): three directions
    assert len(res.unidentified) == 3
    basis = np.array([[c.exponents.get(n, 0.0) for n in free] for c in res.unidentified])
    ones = np.ones(len(free))
    coef = np.linalg.lstsq(basis.T, ones, rcond=None)[0]
    assert np.linalg.norm(basis.T @ coef - ones) < 1e-5     # the common scale lies in the null space


def test_a_parameter_at_its_bound_is_named():
    log = paper_log(START.replace(R_z=0.0), "fig9")
    res = I.fit(log, START.replace(R_z=0.2), ["R", "R_z"], "paper")
    assert "at-bound" in res.status.split("+")
    assert any("R_z" in m and "allowed >= 0 ohm" in m for m in res.messages)


def test_an_unfinished_fit_says_not_converged():
    res = I.fit(paper_log(TRUTH, "fig9"), START, ["R", "L"], "paper", max_nfev=1)
    assert "not-converged" in res.status.split("+")
    assert not res.ok


@pytest.mark.parametrize("free, text", [
    ([], "one or more"), (["R", "R"], "more than once"), (["Q"], "unknown parameter"),
    (["g"], "cannot be free"), (["mu"], "cannot be free"), (["l_K"], "cannot be free")])
def test_bad_free_lists_are_refused(free, text):
    with pytest.raises(I.IdentifyError, match=text):
        I.check_free(free, "paper")


def test_bad_model_and_bad_logs_are_refused():
    with pytest.raises(I.IdentifyError, match="allowed paper, rigid"):
        I.check_free(["R"], "mujoco")
    t = np.arange(10) * 0.01
    with pytest.raises(I.IdentifyError, match="not uniform"):
        I.LogData(np.r_[t[:5], t[5:] + 0.003], np.zeros((10, 2)), np.zeros((10, 6)))
    with pytest.raises(I.IdentifyError, match="not finite"):
        I.LogData(t, np.zeros((10, 2)), np.full((10, 6), np.nan))


def test_fisher_information_matches_the_fit_stderr():
    """Cramer-Rao at the truth with the true noise = the fit's own stderr, to the noise estimate's spread."""
    log = paper_log(TRUTH, "fig9", dt=1e-2)
    free = ["R", "L", "K", "R_z", "k_omega"]
    peak = np.max(np.abs(log.y), axis=0)
    F, se = I.fisher_information(log, TRUTH, free, "paper", noise=dict(zip(I.SIGNALS, 0.01 * peak)))
    res = I.fit(noisy(log, 7), start_for(free), free, "paper")
    assert res.ok, res.messages
    rel = np.array([res.stderr[n] / res.estimates[n] for n in free])
    # sigma estimated from 2001 samples per signal: +-1.6 % (1/sqrt(2n)); the Jacobian is taken at the
    # estimate, not the truth: 1e-3 relative. 5 % is three times their sum.
    np.testing.assert_allclose(rel, se, rtol=0.05)


def coverage_counts(n_seeds, free, log, start, truth):
    hits = np.zeros(len(free), dtype=int)
    n_ok = 0
    for seed in range(n_seeds):
        res = I.fit(noisy(log, 1000 + seed), start, free, "paper")
        n_ok += res.ok
        for j, n in enumerate(free):
            lo, hi = res.interval95[n]
            hits[j] += lo <= getattr(truth, n) <= hi
    # the residual checks' false alarms are held to 1e-3 a fit; the target is ok in >= 90 %
    assert n_ok >= 0.9 * n_seeds, n_ok
    return hits


def test_95_percent_intervals_cover_the_truth_paper_model():
    """The first 40 of the 200 seeded fits of benchmarks/study_interval_coverage.py (fig9's first 8 s,
    100 Hz, 1 % noise): each parameter's interval holds the truth at least 33 times.

    Binomial reasoning: with right intervals each parameter's hit count over 40 independent
    seeds is Binomial(40, 0.95); P(X <= 32) = 7.1e-4, so a correct method fails one of the five
    with probability <= 0.36 % (union bound). This short version catches intervals too narrow
    (at a true coverage of 80 % a parameter fails with probability 0.56); too wide ones, and the
    90-99 % range, need the study's 200 seeds.
    """
    free = ["R", "L", "K", "R_z", "k_omega"]
    log = paper_log(TRUTH, "fig9", dt=1e-2, t_end=8.0)
    n = 40
    hits = coverage_counts(n, free, log, start_for(free), TRUTH)
    b = stats.binom(n, 0.95)
    assert 5 * b.cdf(32) < 0.004                    # the false-alarm rate stated above
    for j, name in enumerate(free):
        assert hits[j] >= 33, (name, hits[j], n)


@pytest.mark.parametrize("model, tol", [("paper", 1e-14), ("rigid", 1e-8)])
def test_forward_models_match_analytic_simulate(model, tol):
    """The fit's forward models against analytic.simulate, relative to each signal's peak.

    paper: both exact ZOH, roundoff (measured 6e-16). rigid: two DOP853 runs at rtol 1e-12 with
    different state vectors and step sequences; their dense-output errors ~1e-9 (measured 2e-9).
    """
    from analytic import fitmodels

    sc = analytic.get_scenario("fig10")
    p = TRUTH
    tr = analytic.simulate(p, sc.u_L, sc.u_P, 30.0, dt=5e-3, model=model, alpha0=sc.alpha0)
    log = I.LogData.from_trajectory(tr)
    Y = fitmodels.signals(model, [p], log.dt, log.u)[0]
    err = np.max(np.abs(Y - log.y), axis=0) / np.max(np.abs(log.y), axis=0)
    assert np.all(err < tol), dict(zip(I.SIGNALS, err))


def test_leaving_the_valid_region_is_a_named_failure():
    """l_L, l_P may be any finite value alone, but the track l_L + l_P must stay > 0."""
    prob = I.FitProblem(paper_log(TRUTH, "fig9", dt=1e-2, t_end=2.0), TRUTH, ("l_L", "l_P"), "paper")
    with pytest.raises(I.FitFailed, match="track width must be > 0"):
        prob.params(np.array([-1.0, -1.0]))
