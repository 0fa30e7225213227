"""The figures of ``diffbot identify``: what a fit's residuals and intervals look like.

* ``fit.png``: the model at the estimate over the log, signal by signal (:func:`plot_fit`);
* ``residuals.png``: model - log against time (:func:`plot_residuals`);
* ``acf.png``: per signal, the autocorrelation of the residual after its AR noise model
  (the innovations the Ljung-Box check tests), with the two levels that check uses: the
  pointwise 95 % band +-1.96 / sqrt(n) and the Ljung-Box threshold at the check's per-test
  level, drawn as the RMS autocorrelation over the tested lags that reaches it (:func:`plot_acf`);
* ``intervals.png`` and ``uncertainty.png`` (with the uncertainty report): the covariance, profile and
  bootstrap 95 % intervals of every free parameter side by side, in covariance standard errors, and the
  profiles and bootstrap histograms (:func:`plot_intervals`, :func:`plot_uncertainty`);
* the Markdown that shows them with their captions (:func:`figures_markdown`).

matplotlib is imported when a figure is drawn, not with the module: the fit itself draws nothing.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

import analytic
from analytic import identify as ident
from analytic.residuals import FAMILY_ALPHA, LB_LAGS, whiten

__all__ = ["CHECK_ALPHA", "acf", "ljung_box_level", "innovations", "plot_fit", "plot_acf", "plot_intervals",
           "plot_residuals", "plot_uncertainty", "figures_markdown"]


#: The per-test level of each residual check (analytic.identify.fit: the family's level over 3 tests x 6 signals).
CHECK_ALPHA = FAMILY_ALPHA / (3 * len(ident.SIGNALS))


def acf(e: np.ndarray, lags: int = LB_LAGS) -> np.ndarray:
    """Sample autocorrelation rho_1..rho_lags of ``e`` (n,), mean removed, as the Ljung-Box statistic forms it.

    Args:
        e: the series, shape (n,).
        lags: the largest lag (at most n - 1 are formed).

    Returns:
        (lags,) rho_1..rho_lags; zeros for a series without variance.
    """
    e = np.asarray(e, float) - np.mean(e)
    n = e.size
    lags = int(min(lags, n - 1))
    den = float(e @ e)
    if not den > 0:
        return np.zeros(lags)
    return np.array([e[: n - k] @ e[k:] for k in range(1, lags + 1)]) / den


def ljung_box_level(n: int, lags: int, ar_order: int, alpha: float = CHECK_ALPHA) -> float:
    """The |rho| that, at every one of ``lags`` lags, makes the Ljung-Box Q reach its level-``alpha`` threshold.

    Q = n (n + 2) sum_k rho_k^2 / (n - k) ~ chi^2(lags - ar_order) for noise; the returned b solves
    b^2 n (n + 2) sum_k 1 / (n - k) = chi2.isf(alpha, lags - ar_order), so an autocorrelation whose RMS
    over the lags stays under b passes the check.

    Args:
        n: the number of innovations.
        lags: the number of lags tested (at most n - 1 are used).
        ar_order: the order of the AR noise model, taken from the chi-squared's degrees of freedom (at least 1 left).
        alpha: the per-test level.

    Returns:
        The level b.
    """
    lags = int(min(lags, n - 1))
    q = float(stats.chi2.isf(alpha, max(lags - ar_order, 1)))
    return math.sqrt(q / (n * (n + 2) * float(np.sum(1.0 / (n - np.arange(1, lags + 1))))))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _signal_figure():
    """pyplot, a figure of one axis per fitted signal sharing t, its axes, and the signals' units."""
    plt = _plt()
    fig, axes = plt.subplots(len(ident.SIGNALS), 1, figsize=(9, 11), sharex=True)
    return plt, fig, axes, analytic.trajectory.UNITS


def plot_fit(res: ident.FitResult, log: ident.LogData, path) -> None:
    """fit.png: per fitted signal the log (grey) and the model at the estimate (blue) against time.

    Args:
        res: the fit's result.
        log: the log that was fitted.
        path: the file (or binary file object) the PNG is saved to.
    """
    plt, fig, axes, tu = _signal_figure()
    for k, (ax, s) in enumerate(zip(axes, ident.SIGNALS)):
        ax.plot(log.t, log.y[:, k], lw=0.6, color="0.55", label="log")
        ax.plot(log.t, res.fitted[:, k], lw=1.0, color="C0", label="model at the estimate")
        ax.set_ylabel(f"{s} [{tu[s]}]")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"fit vs log ({res.model} model, free {', '.join(res.free)}); status {res.status}", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)


def innovations(res: ident.FitResult, log: ident.LogData) -> dict[str, np.ndarray]:
    """Per signal, the residual whitened by its fitted AR noise model, as the Ljung-Box check sees it.

    Args:
        res: the fit's result (its residual checks hold each signal's AR model).
        log: the log that was fitted.

    Returns:
        {signal: (n,) innovations [the signal's unit]}; a signal without an AR model keeps its residual (model - log).
    """
    checks = {c.signal: c for c in res.checks}
    out = {}
    for k, s in enumerate(ident.SIGNALS):
        x = res.fitted[:, k] - log.y[:, k]
        a = np.asarray(checks[s].ar if s in checks else (), float)
        out[s] = whiten(x - np.mean(x), a) if a.size else x
    return out


def plot_acf(res: ident.FitResult, log: ident.LogData, path) -> dict[str, dict]:
    """acf.png: the innovations' autocorrelation at lags 1..LB_LAGS per signal with the check's levels.

    Args:
        res: the fit's result.
        log: the log that was fitted.
        path: the file (or binary file object) the PNG is saved to.

    Returns:
        {signal: {"rms": RMS of rho over the lags, "level": :func:`ljung_box_level`,
        "pointwise": 1.96 / sqrt(n), "n": innovations, "failed": the checks it fails}} (what the plot draws).
    """
    plt = _plt()
    checks = {c.signal: c for c in res.checks}
    inn = innovations(res, log)
    fig, axes = plt.subplots(len(ident.SIGNALS), 1, figsize=(9, 11), sharex=True)
    drawn = {}
    for ax, s in zip(axes, ident.SIGNALS):
        e = inn[s]
        n = e.size
        rho = acf(e)
        p = len(checks[s].ar) if s in checks else 0
        level = ljung_box_level(n, rho.size, p)
        point = 1.96 / math.sqrt(n)
        rms = float(np.sqrt(np.mean(rho**2))) if rho.size else 0.0
        c = checks.get(s)
        fails = c.failed(CHECK_ALPHA) if c is not None else []
        drawn[s] = {"rms": rms, "level": level, "pointwise": point, "n": n, "failed": fails}
        lags = np.arange(1, rho.size + 1)
        ax.vlines(lags, 0, rho, color="C0", lw=1.5)
        ax.axhline(0, color="0.3", lw=0.6)
        ax.axhspan(-point, point, color="C1", alpha=0.18, lw=0)
        for y in (level, -level):
            ax.axhline(y, color="C3", lw=0.9, ls="--")
        ax.axhline(rms, color="C0", lw=0.8, ls=":")
        # the input-correlation test is no autocorrelation, but its verdict belongs beside this one
        verdict = "" if c is None else (f"; Ljung-Box p = {c.ljung_box_p:.2g}, input correlation p = {c.cross_p:.2g}: "
                                        + (("fails " + ", ".join(fails)) if fails else "passes"))
        ax.set_title(f"{s}: AR({p}) innovations, RMS rho = {rms:.3g} vs level {level:.3g}{verdict}", fontsize=8)
        ax.set_ylabel("rho")
        top = max(float(np.max(np.abs(rho))) if rho.size else 0.0, level, point) * 1.3
        ax.set_ylim(-top, top)
    axes[-1].set_xlabel(f"lag [samples] (shaded: pointwise 95 % +-1.96/sqrt(n); dashed: the Ljung-Box level at "
                        f"p = {CHECK_ALPHA:.2g} as an RMS over {LB_LAGS} lags; dotted: the measured RMS)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)
    return drawn


def plot_intervals(res: ident.FitResult, unc, path) -> None:
    """intervals.png: per free parameter the covariance, profile and bootstrap 95 % intervals side by side.

    Each is drawn as (value - estimate) / covariance standard error (each parameter on one row, one scale for all).

    Args:
        res: the fit's result (the estimates and their covariance standard errors).
        unc: the profile and bootstrap intervals (:mod:`analytic.uncertainty`).
        path: the file (or binary file object) the PNG is saved to.
    """
    plt = _plt()
    kinds = (("covariance", unc.covariance, "C0"), ("profile", unc.profile, "C1"), ("bootstrap", unc.bootstrap, "C2"))
    free = list(unc.free)
    fig, ax = plt.subplots(figsize=(7, 0.9 + 0.75 * len(free)))
    for i, n in enumerate(free):
        est, se = getattr(res.params, n), res.stderr.get(n)
        if se is None or not se > 0:
            ax.text(0, i, f"{n}: no covariance standard error (not identified alone)", ha="center", va="center",
                    fontsize=8)
            continue
        for j, (label, ivs, colour) in enumerate(kinds):
            iv = ivs.get(n)
            y = i + (j - 1) * 0.22
            if iv is None or None in iv:
                ax.text(0, y, f"{label}: open", fontsize=6, color=colour, va="center", ha="center")
                continue
            lo, hi = (iv[0] - est) / se, (iv[1] - est) / se
            ax.plot([lo, hi], [y, y], color=colour, lw=4, solid_capstyle="butt", label=label if i == 0 else None)
    ax.axvline(0, color="0.3", lw=0.8)
    ax.set_yticks(range(len(free)), [f"{n}\n{getattr(res.params, n):.4g}" for n in free], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("(interval bound - estimate) / covariance standard error")
    # below the axes: inside, it would cover the last parameter's bars
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=3)
    ax.set_title("95 % intervals side by side: covariance, profile likelihood, moving-block bootstrap", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png", bbox_inches="tight")
    plt.close(fig)


def figures_markdown(acf_drawn: dict[str, dict], with_uncertainty: bool) -> list[str]:
    """identify.md's section of figures: each image alone in its paragraph, its caption in italics after it.

    Args:
        acf_drawn: what :func:`plot_acf` drew, per signal (names the signal closest to its level and those failing).
        with_uncertainty: also show intervals.png and uncertainty.png.

    Returns:
        The section's Markdown lines.
    """
    worst = max(acf_drawn, key=lambda s: acf_drawn[s]["rms"] / acf_drawn[s]["level"])
    w = acf_drawn[worst]
    failing = [(s, d["failed"]) for s, d in acf_drawn.items() if d["failed"]]
    out = ["", "## Figures", "",
           "![fit](fit.png)", "",
           "*The model at the estimate (blue) over the log (grey), signal by signal.*", "",
           "![residuals](residuals.png)", "",
           "*Model minus log against time; the band is +-2 sigma of each signal's fitted noise.*", "",
           "![autocorrelation](acf.png)", "",
           f"*Autocorrelation of each residual after its AR noise model, lags 1-{LB_LAGS}: the shaded band is the "
           f"pointwise 95 % level, the dashed lines the Ljung-Box check's level (p = {CHECK_ALPHA:.2g}) as an RMS "
           f"over the lags; each title gives both residual tests' p-values (Ljung-Box, input correlation) and the verdict. "
           f"Closest to the level: {worst}, RMS {w['rms']:.3g} against {w['level']:.3g}"
           + ("" if not failing else "; failing: " + ", ".join(f"{s} ({', '.join(f)})" for s, f in failing)) + ".*"]
    if with_uncertainty:
        out += ["", "![intervals](intervals.png)", "",
                "*The three 95 % intervals of every free parameter side by side, in covariance standard errors "
                "about the estimate.*", "",
                "![profiles and bootstrap](uncertainty.png)", "",
                "*Top: each parameter's profile deviance with the chi-squared level 3.84; bottom: the bootstrap "
                "refits' histogram; the three intervals marked; in covariance standard errors about the estimate.*"]
    return out


def plot_residuals(res: ident.FitResult, log: ident.LogData, path) -> None:
    """residuals.png: model - log of each signal against time, with the +-2 sigma noise band.

    Args:
        res: the fit's result.
        log: the log that was fitted.
        path: the file (or binary file object) the PNG is saved to.
    """
    plt, fig, axes, tu = _signal_figure()
    for k, (ax, s) in enumerate(zip(axes, ident.SIGNALS)):
        r = res.fitted[:, k] - log.y[:, k]
        ax.plot(log.t, r, lw=0.5, color="C0")
        sg = res.sigma[s]
        ax.axhspan(-2 * sg, 2 * sg, color="C1", alpha=0.2, lw=0)
        ax.set_ylabel(f"{s} [{tu[s]}]")
    axes[0].set_title(f"model - log ({res.model} model, free {', '.join(res.free)}; band: ±2σ noise); "
                      f"status {res.status}", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)


def plot_uncertainty(unc, path) -> None:
    """uncertainty.png: per free parameter, its profile deviance (top) and the bootstrap histogram (bottom).

    The three 95 % intervals are marked (covariance, profile, bootstrap). A parameter with a covariance interval
    is drawn in covariance standard errors from its estimate (the panels then share one scale, and values such
    as 0.099997 need no offset notation), its estimate and standard error in the panel's title; one without is
    drawn in its own SI units.

    Args:
        unc: the profile and bootstrap intervals (:mod:`analytic.uncertainty`).
        path: the file (or binary file object) the PNG is saved to.
    """
    plt = _plt()
    import matplotlib.ticker

    p = len(unc.free)
    fig, axes = plt.subplots(2, p, figsize=(max(3.2 * p, 6), 6), squeeze=False)
    kinds = (("covariance", unc.covariance, "C0"), ("profile", unc.profile, "C1"), ("bootstrap", unc.bootstrap, "C2"))
    scaled = False
    for j, n in enumerate(unc.free):
        cov = unc.covariance[n]
        if cov is not None and cov[1] > cov[0]:
            centre, se = 0.5 * (cov[0] + cov[1]), 0.5 * (cov[1] - cov[0]) / ident.Z95
            title = f"{n} = {centre:.6g} (se {se:.2g})"
            scaled = True
        else:
            centre, se, title = 0.0, 1.0, n

        def x_of(v, centre=centre, se=se):
            return (np.asarray(v, dtype=float) - centre) / se

        vals, dev = unc.profile_grid[n]
        ax = axes[0, j]
        ax.plot(x_of(vals), dev, "o-", ms=3, color="C1")
        ax.axhline(float(stats.chi2.ppf(0.95, 1)), color="0.5", lw=0.8, ls="--")
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("profile deviance" if j == 0 else "")
        hx = axes[1, j]
        hx.hist(x_of(unc.bootstrap_estimates[:, j]), bins=20, color="C2", alpha=0.6)
        hx.set_ylabel("bootstrap refits" if j == 0 else "")
        for row, a in ((0, ax), (1, hx)):
            for label, ivs, colour in kinds:
                iv = ivs[n]
                for x in (iv or ()):
                    if x is not None:
                        a.axvline(float(x_of(x)), color=colour, lw=0.9,
                                  label=label if (row == 1 and x == iv[0]) else None)
        for a in (ax, hx):
            a.tick_params(axis="x", labelsize=7)
            a.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
    axes[1, 0].legend(fontsize=7, loc="upper left")
    if scaled:
        fig.supxlabel("(value - estimate) / covariance standard error", fontsize=9)
    fig.suptitle(f"95 % intervals: covariance, profile (dashed: chi2 level 3.84),\nbootstrap of "
                 f"{unc.bootstrap_estimates.shape[0]} refits (blocks of {unc.block} samples)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)
