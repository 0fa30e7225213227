"""analytic.uncertainty and identify --bootstrap: profile-likelihood and moving-block-bootstrap intervals.

fig9 for 5 s at 100 Hz (501 samples) with R, K free keeps each of the ~120 refits
cheap. Cost: ~35 s in all on the shared 2-core machine under load (two uncertainty
reports of 123 refits each, on 2 worker processes).
"""

import json

import numpy as np
import pytest

import analytic
from analytic import identify as I
from analytic import uncertainty as U
from diffbot_mj.cli import main

SC = analytic.get_scenario("fig9")
# l_T = 0: the robot the paper model describes exactly (tests/test_identify_honest.py)
TRUTH = SC.params().replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11, l_T=0.0)


def noisy_log(seed=0, t_end=5.0):
    tr = analytic.simulate(TRUTH, SC.u_L, SC.u_P, t_end, dt=1e-2, model="paper", alpha0=SC.alpha0)
    log = I.LogData.from_trajectory(tr)
    peak = np.max(np.abs(log.y), axis=0)
    return I.LogData(log.t, log.u, log.y + 0.01 * peak * np.random.default_rng(seed).standard_normal(log.y.shape))


def test_block_length_follows_the_residuals_correlation():
    rng = np.random.default_rng(1)
    n = 2000
    assert U.block_length(rng.standard_normal((n, 6))) == 13                 # ceil(2000^(1/3)): white noise
    from scipy.signal import lfilter

    e = lfilter([1.0], [1.0, -0.95], rng.standard_normal((n, 6)), axis=0)
    # AR(1) 0.95 falls below 1/e after 1/-ln(0.95) = 19.5 lags, so 3 x 20 = 60; the largest of six sample
    # autocorrelations errs high: measured 60-105 over 30 seeds (this one 75)
    assert 60 <= U.block_length(e) <= 105


def test_cli_bootstrap_report_the_three_intervals_agree_on_a_well_determined_fit(tmp_path):
    """R and K from fig9 at 1 % noise, a nearly linear problem: the profile's deviance is the parabola
    (measured 8.99-9.01 at +-3 standard errors), its interval the covariance's to 0.4 % of the width; the
    bootstrap's widths are 0.83 and 0.87 of the covariance's (the 95 % interval of 100 draws has ~10 %
    noise): no disagreement. uncertainty.json is strict JSON."""
    log = noisy_log()
    path = tmp_path / "log.csv"
    a = np.column_stack([log.t, log.u, log.y])
    path.write_text(",".join(["t", "u_L", "u_P", *I.SIGNALS]) + "\n"
                    + "\n".join(",".join(repr(float(v)) for v in r) for r in a) + "\n")
    sets = [x for n in ("l_L", "l_P", "l_T", "k_v", "L", "R_z", "k_omega") for x in ("--set", f"{n}={getattr(TRUTH, n)!r}")]
    out = tmp_path / "fit"
    assert main(["identify", "--log", str(path), "--free", "R,K", "--bootstrap", "100", "--out", str(out), *sets,
                 "--set", "R=2.0", "--set", "K=0.09"]) == 0
    text = (out / "uncertainty.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    d = json.loads(text)
    assert d["disagree"] == {} and d["messages"] == []
    for n in ("R", "K"):
        iv = d["intervals95"][n]
        cov, prof, boot = iv["covariance"], iv["profile"], iv["bootstrap"]
        w = cov[1] - cov[0]
        assert abs(prof[0] - cov[0]) < 0.02 * w and abs(prof[1] - cov[1]) < 0.02 * w, (n, cov, prof)
        assert 1 / U.DISAGREE_FACTOR < (boot[1] - boot[0]) / w < U.DISAGREE_FACTOR, (n, cov, boot)
        g = d["profile_grid"][n]
        assert len(g["values"]) == 11
        assert g["deviance"][0] == pytest.approx(9.0, abs=0.3) and g["deviance"][-1] == pytest.approx(9.0, abs=0.3)
        assert min(g["deviance"]) == pytest.approx(0.0, abs=1e-3)
    md = (out / "identify.md").read_text()
    assert "| parameter | covariance | profile | bootstrap |" in md and "agree within a factor 1.5" in md
    assert json.loads((out / "manifest.json").read_text())["seeds"]["bootstrap"] == 0
    png = (out / "uncertainty.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_a_parameter_the_log_hardly_sees_gets_intervals_that_disagree_and_says_so():
    """k_v on 5 s of fig9 (truth 0.15; measured estimate 0.58 +- 0.76, relative standard error 1.3): the
    covariance interval [-0.91, 2.07] reaches below 0, the profile's lower end does not close on its grid
    (k_v < 0 is off the range), the bootstrap's is [0, 2.01]: said, per parameter."""
    log = noisy_log(seed=5)
    res = I.fit(log, TRUTH, ["R", "k_v"], "paper", checks=False)
    unc = U.uncertainty(log, res, refits=100, workers=2)
    assert "k_v" in unc.disagree
    assert any(m.startswith("k_v: the 95 % intervals disagree") for m in unc.messages), unc.messages
    assert len(unc.profile_grid["R"][0]) == 11


def test_bad_arguments_are_refused_naming_them():
    log = noisy_log()
    res = I.fit(log, TRUTH.replace(R=2.0), ["R"], "paper", checks=False)
    with pytest.raises(I.IdentifyError, match="refits = 50: the bootstrap needs at least 100"):
        U.uncertainty(log, res, refits=50)
    with pytest.raises(I.IdentifyError, match="points = 5: a profile needs at least 11"):
        U.uncertainty(log, res, points=5)
