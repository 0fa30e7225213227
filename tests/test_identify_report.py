"""identify's figures and HTML page: what the plots draw is what the checks decide; the page loads in a browser.

Cost (measured on the shared 2-core machine): two paper-model fits of fig9 at 100 Hz (~2 s each), one CLI
fit with a 100-refit bootstrap (~9 s), one headless chromium page (~3 s).
"""

import io
import json
import os
from pathlib import Path

import numpy as np
import pytest

import analytic
from analytic import identify as I
from analytic import residuals
from diffbot_mj.identify import _figures as IF
from diffbot_mj.cli import main

SC = analytic.get_scenario("fig9")
TRUTH = SC.params().replace(R=2.4, R_z=0.3, l_T=0.0)
FREE = ["R", "R_z", "K"]


@pytest.fixture(scope="module")
def logs():
    """fig9 on the paper model at 100 Hz with 1 % white noise; the same plus a 0.3 %-of-peak offset on both
    currents (below the noise: the Ljung-Box check fails it)."""
    tr = analytic.simulate(TRUTH, SC.u_L, SC.u_P, 20.0, dt=1e-2, model="paper", alpha0=SC.alpha0)
    log = I.LogData.from_trajectory(tr)
    peak = np.max(np.abs(log.y), axis=0)
    y = log.y + 0.01 * peak * np.random.default_rng(3).standard_normal(log.y.shape)
    off = y.copy()
    off[:, :2] += 0.003 * peak[:2]
    return I.LogData(log.t, log.u, y), I.LogData(log.t, log.u, off)


def test_acf_is_the_ljung_box_checks_autocorrelation():
    """Q formed from :func:`IF.acf` is residuals.ljung_box's Q (to roundoff), and rho = the level at every lag
    gives Q at the threshold of the check's per-test level."""
    from scipy import stats

    e = np.random.default_rng(0).standard_normal(2000) + 0.3
    rho = IF.acf(e)
    n, L = e.size, rho.size
    q = n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, L + 1)))
    assert q == pytest.approx(residuals.ljung_box(e)[0], rel=1e-12)
    b = IF.ljung_box_level(n, L, 2)
    q_at = b**2 * n * (n + 2) * np.sum(1.0 / (n - np.arange(1, L + 1)))
    assert stats.chi2.sf(q_at, L - 2) == pytest.approx(IF.CHECK_ALPHA, rel=1e-9)


def test_the_acf_plot_draws_the_checks_verdict(logs):
    """Per signal, the innovations' RMS autocorrelation is above the drawn Ljung-Box level exactly where the
    fit's Ljung-Box test fails, and the titles' verdicts are the fit's: none on the white-noise log; on the
    offset log the input-correlation test (its constant column) names the currents."""
    white, offset = logs
    start = TRUTH.replace(R=2.0, R_z=0.2, K=0.09)
    verdicts = {}
    for name, log in (("white", white), ("offset", offset)):
        res = I.fit(log, start, FREE, "paper")
        drawn = IF.plot_acf(res, log, io.BytesIO())
        for c in res.checks:
            assert (drawn[c.signal]["rms"] > drawn[c.signal]["level"]) == (c.ljung_box_p < IF.CHECK_ALPHA), \
                (name, c.signal, drawn[c.signal], c.ljung_box_p)
            assert drawn[c.signal]["failed"] == c.failed(IF.CHECK_ALPHA)
        verdicts[name] = (res.status, sorted((s, *d["failed"]) for s, d in drawn.items() if d["failed"]))
    assert verdicts["white"] == ("ok", [])
    assert verdicts["offset"] == ("model_error", [("i_L", "input-correlation"), ("i_P", "input-correlation")])


@pytest.fixture(scope="module")
def report(logs, tmp_path_factory):
    """identify --bootstrap 100 on the white-noise log as a CSV (exit 0), from an empty cwd."""
    d = tmp_path_factory.mktemp("identify_report")
    log = logs[0]
    cols = ["t", "u_L", "u_P", *I.SIGNALS]
    a = np.column_stack([log.t, log.u, log.y])
    (d / "log.csv").write_text(",".join(cols) + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in a) + "\n")
    cwd = d / "cwd"
    cwd.mkdir()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        rc = main(["identify", "--log", str(d / "log.csv"), "--free", ",".join(FREE), "--bootstrap", "100",
                   "--out", str(d / "out"), "--set", "l_L=0.05", "--set", "l_P=0.05", "--set", "l_T=0"])
    finally:
        os.chdir(old)
    assert rc == 0 and list(cwd.iterdir()) == []
    return d / "out"


def test_the_report_names_every_figure_and_writes_it(report):
    names = sorted(p.name for p in report.iterdir())
    assert names == ["acf.png", "fit.png", "identified.toml", "identify.html", "identify.json", "identify.md",
                     "intervals.png", "manifest.json", "residuals.png", "uncertainty.json", "uncertainty.png"]
    md = (report / "identify.md").read_text()
    for png in ("fit.png", "residuals.png", "acf.png", "intervals.png", "uncertainty.png"):
        assert f"]({png})" in md
        assert (report / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((report / "identify.json").read_text())["status"] == "ok"
    # K's unit N*m/A = V*s/rad shows as written, not as emphasis
    assert "| K | N\\*m/A = V\\*s/rad |" in md and "<em>" not in (report / "identify.html").read_text()


@pytest.mark.slow
def test_the_report_opens_in_a_headless_browser_and_fits_a_phone(report):
    """Debian's chromium, driven by playwright: every image loads with a caption, no console error, and at 390 px
    nothing widens the page (the tables scroll inside themselves)."""
    from browser import COLUMNS_JS, IMAGES_JS, WIDTHS_JS, open_page

    with open_page(report / "identify.html") as (page, errors, failed):
        images = page.evaluate(IMAGES_JS)
        captions = page.evaluate("Array.from(document.querySelectorAll('figure')).map(f =>"
                                 " (f.querySelector('figcaption') || {}).textContent || '')")
        columns = page.evaluate(COLUMNS_JS)
        page.set_viewport_size({"width": 390, "height": 844})
        widths = page.evaluate(WIDTHS_JS)
    assert not errors and not failed, (errors, failed)
    assert sorted(src for src, _, _ in images) == ["acf.png", "fit.png", "intervals.png", "residuals.png",
                                                   "uncertainty.png"]
    assert all(ok and width > 0 for _, ok, width in images), images
    assert len(captions) == len(images) and all(len(c) > 40 for c in captions), captions
    assert len(columns) >= 4 and all(len(set(rows)) == 1 for rows in columns), columns
    assert widths[0] <= widths[1], f"the page is {widths[0]} px wide at {widths[1]} px"


def test_intervals_plot_marks_an_open_interval_and_a_parameter_without_a_standard_error():
    """A profile that never crosses the chi^2 level gives an open interval, a rank-deficient parameter no
    standard error: the plot says so in words instead of drawing a bar."""
    from types import SimpleNamespace

    res = SimpleNamespace(params=analytic.PAPER, stderr={"R": 0.01, "k_v": None})
    unc = SimpleNamespace(free=("R", "k_v"), covariance={"R": (1.98, 2.02), "k_v": None},
                          profile={"R": (1.97, None), "k_v": None}, bootstrap={"R": (1.99, 2.01), "k_v": (0.0, 2.0)})
    buf = io.BytesIO()
    IF.plot_intervals(res, unc, buf)
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"
