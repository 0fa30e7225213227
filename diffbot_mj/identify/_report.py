"""The files of ``diffbot identify``: what a fit shows a person.

``identified.toml``, ``identify.json`` and ``identify.md`` (:func:`write_outputs`; ``fisher.md``'s table of
candidate inputs, :func:`inputs_markdown`), ``residuals.png`` (model - log against time), and

* ``fit.png``: the model at the estimate over the log, signal by signal;
* ``acf.png``: per signal, the autocorrelation of the residual after its AR noise model
  (the innovations the Ljung-Box check tests), with the two levels that check uses: the
  pointwise 95 % band +-1.96 / sqrt(n) and the Ljung-Box threshold at the check's per-test
  level, drawn as the RMS autocorrelation over the tested lags that reaches it;
* ``intervals.png`` (with the uncertainty report): the covariance, profile and bootstrap
  95 % intervals of every free parameter side by side, in covariance standard errors;
* ``identify.html``: identify.md with every figure, for a browser (tables scroll on a phone).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

import analytic
from analytic import identify as ident
from analytic.params import names
from analytic.residuals import FAMILY_ALPHA, LB_LAGS, whiten
from analytic.design import CANDIDATES

from .. import __version__
from ..outdir import json_safe, write_atomic

__all__ = ["CHECK_ALPHA", "acf", "ljung_box_level", "innovations", "plot_fit", "plot_acf", "plot_intervals", "figures_markdown",
           "html_page", "result_dict", "toml_text", "markdown", "plot_residuals", "plot_uncertainty", "write_outputs",
           "inputs_markdown"]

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


def plot_fit(res: ident.FitResult, log: ident.LogData, path) -> None:
    """fit.png: per fitted signal the log (grey) and the model at the estimate (blue) against time.

    Args:
        res: the fit's result.
        log: the log that was fitted.
        path: the file (or binary file object) the PNG is saved to.
    """
    plt = _plt()
    tu = analytic.trajectory.UNITS
    fig, axes = plt.subplots(len(ident.SIGNALS), 1, figsize=(9, 11), sharex=True)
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
                "refits' histogram; the three intervals marked.*"]
    return out


def html_page(md: str, title: str) -> str:
    """identify.html: identify.md through the report's Markdown renderer (figures with captions, scrolling tables).

    Args:
        md: identify.md's text.
        title: the page's title.

    Returns:
        The HTML page.
    """
    from ..report import markdown_to_html

    return markdown_to_html(md, title=title)


# ----------------------------------------------------------------------------- the fit's files

def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.6g}"


def result_dict(res: ident.FitResult, log_path: str) -> dict:
    """identify.json's content.

    Args:
        res: the fit's result.
        log_path: the log's file, as recorded under "log".

    Returns:
        The JSON object (non-finite numbers as None where the fit may give them).
    """
    def nn(x):
        return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)

    corr = [[nn(float(v)) for v in row] for row in res.correlation]
    return {
        "model": res.model,
        "free": list(res.free),
        "estimates": res.estimates,
        "stderr": {n: nn(v) for n, v in res.stderr.items()},
        "interval95": {n: (None if v is None else [float(v[0]), float(v[1])]) for n, v in res.interval95.items()},
        "correlation": corr,
        "residual_rms": res.residual_rms,
        "condition_number": nn(res.condition_number),
        "status": res.status,
        "messages": list(res.messages),
        "noise_sigma": res.sigma,
        "singular_values_relative": [float(s / res.singular_values[0]) if res.singular_values[0] > 0 else 0.0
                                     for s in res.singular_values],
        "identified": [{"combination": c.text, "exponents": c.exponents, "value": c.value,
                        "rel_stderr": c.rel_stderr} for c in res.identified],
        "unidentified": [{"direction": c.text, "exponents": c.exponents} for c in res.unidentified],
        "start": {n: getattr(res.start, n) for n in res.free},
        "n_residuals": res.n_residuals,
        "model_evaluations": res.nfev,
        "reweights": res.reweights,
        "log": log_path,
        "nuisance": {n: {"estimate": res.nuisance_estimates[n], "stderr": nn(res.nuisance_stderr[n]),
                         "interval95": None if res.nuisance_interval95[n] is None
                         else [float(v) for v in res.nuisance_interval95[n]]} for n in res.nuisance},
        "noiseless": res.noiseless,
        "residual_checks": {c.signal: {"ar_noise_model": list(c.ar), "ljung_box": c.ljung_box,
                                       "ljung_box_lags": LB_LAGS, "ljung_box_p": c.ljung_box_p,
                                       "input_correlation": c.cross, "input_correlation_dof": c.cross_dof,
                                       "input_correlation_p": c.cross_p, "residual_rms_over_peak": c.rel_rms}
                            for c in res.checks},
        "holdout": res.holdout,
        "omitted_cog_terms": res.omitted,
    }


def toml_text(res: ident.FitResult, provenance: dict[str, str]) -> str:
    """identified.toml: every parameter under [params]; provenance and caveats as comments.

    Args:
        res: the fit's result.
        provenance: the header's comments, key -> value.

    Returns:
        The file's text.
    """
    lines = ["# Parameters identified by 'diffbot identify' (SI units; load with --params FILE).", "#"]
    for k, v in provenance.items():
        lines.append(f"# {k}: {v}")
    lines.append(f"# status: {res.status}")
    for m in res.messages:
        lines.append(f"# {m}")
    lines += ["#", "# Free parameters carry their standard error; the others are the fixed values the fit used.",
              "", "[params]"]
    unid = {n for c in res.unidentified for n in c.exponents}
    for n in names():
        v = getattr(res.params, n)
        note = ""
        if n in res.free:
            se = res.stderr[n]
            note = ("  # fitted, not identified alone (see the identified combinations in identify.json)"
                    if n in unid or se is None else f"  # fitted, stderr {se:.3g}")
        lines.append(f"{n} = {v!r}{note}")
    return "\n".join(lines) + "\n"


def markdown(res: ident.FitResult, log_path: str) -> str:
    """identify.md: the estimates, the combinations and the residuals as tables.

    Args:
        res: the fit's result.
        log_path: the log's file, as named on the page.

    Returns:
        The page's Markdown.
    """
    # a '*' in a unit (N*m/A) would open Markdown emphasis: escaped, it shows as written
    units = {d["name"]: d["unit"].replace("*", "\\*") for d in analytic.params.describe()}
    out = [f"# Identification: {', '.join(res.free)} ({res.model} model)", "",
           f"Log: `{log_path}`; {res.n_residuals} residuals; status **{res.status}**; "
           f"condition number {_fmt(res.condition_number)}.", ""]
    for m in res.messages:
        out.append(f"- {m}")
    if res.messages:
        out.append("")
    out += ["| parameter | unit | start | estimate | stderr | 95 % interval | rel. stderr |",
            "|---|---|---|---|---|---|---|"]
    for n in res.free:
        est, se, iv = getattr(res.params, n), res.stderr[n], res.interval95[n]
        rel = None if se is None or est == 0 else abs(se / est)
        out.append(f"| {n} | {units[n]} | {_fmt(getattr(res.start, n))} | {_fmt(est)} | {_fmt(se)} | "
                   + ("not identified alone" if iv is None else f"[{iv[0]:.6g}, {iv[1]:.6g}]")
                   + f" | {_fmt(rel)} |")
    out += ["", "Identified combinations (value, relative standard error):", "",
            "| combination | value | rel. stderr |", "|---|---|---|"]
    for c in res.identified:
        out.append(f"| {c.text} | {_fmt(c.value)} | {_fmt(c.rel_stderr)} |")
    if res.unidentified:
        out += ["", "Directions the log cannot see (scaling these together leaves every signal unchanged):", ""]
        out += [f"- {c.text}" for c in res.unidentified]
    tu = analytic.trajectory.UNITS
    if res.nuisance:
        out += ["", "Sensor nuisance parameters (fitted with the physical ones, not physics):", "",
                "| nuisance | unit | estimate | stderr | 95 % interval |", "|---|---|---|---|---|"]
        for n in res.nuisance:
            unit = "s" if n == "delay" else tu[n.split("_", 1)[1]] if n.startswith("offset_") else "1"
            iv = res.nuisance_interval95[n]
            out.append(f"| {n} | {unit} | "
                       f"{_fmt(res.nuisance_estimates[n])} | {_fmt(res.nuisance_stderr[n])} | "
                       + ("not identified alone" if iv is None else f"[{iv[0]:.6g}, {iv[1]:.6g}]") + " |")
    out += ["", "| signal | unit | residual RMS | noise sigma (innovation, weight 1/sigma) | noise model | "
            f"Ljung-Box p ({LB_LAGS} lags) | input-correlation p | holdout fit % | holdout RMS / fit's |",
            "|---|---|---|---|---|---|---|---|---|"]
    checks = {c.signal: c for c in res.checks}
    hold = res.holdout.get("signals", {})
    for s in ident.SIGNALS:
        c = checks.get(s)
        h = hold.get(s, {})
        out.append(f"| {s} | {tu[s]} | {_fmt(res.residual_rms[s])} | {_fmt(res.sigma[s])} | "
                   + (("white" if not c.ar else f"AR({len(c.ar)})") if c else "—") + " | "
                   + (f"{c.ljung_box_p:.3g} | {c.cross_p:.3g}" if c else "— | —") + " | "
                   + f"{_fmt(h.get('fit_percent'))} | {_fmt(h.get('rms_ratio'))} |")
    if res.holdout.get("dof"):
        out += ["", f"Holdout: the first {1 - res.holdout['fraction']:.0%} of the log fitted alone; its estimates "
                f"differ from the whole log's by up to {math.sqrt(res.holdout['stat']):.3g} standard errors of "
                f"the difference (p = {res.holdout['p']:.3g} over {res.holdout['dof']} parameters)."]
    om = res.omitted
    if om.get("shift_se"):
        out += ["", f"Centre-of-gravity terms the paper model leaves out (m*l_T = {om['m_l_T']:.4g} kg m): on this log "
                "they move the estimates by " + ", ".join(f"{n} {z:+.3g}" for n, z in om["shift_se"].items())
                + f" standard errors (allowed {om['max_bias_se']:.3g}); the residual tests see them with probability "
                f"at most {om['detect_power']:.2g}."]
    return "\n".join(out) + "\n"


def plot_residuals(res: ident.FitResult, log: ident.LogData, path) -> None:
    """residuals.png: model - log of each signal against time, with the +-2 sigma noise band.

    Args:
        res: the fit's result.
        log: the log that was fitted.
        path: the file (or binary file object) the PNG is saved to.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tu = analytic.trajectory.UNITS
    fig, axes = plt.subplots(len(ident.SIGNALS), 1, figsize=(9, 11), sharex=True)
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

    The three 95 % intervals are marked (covariance, profile, bootstrap).

    Args:
        unc: the profile and bootstrap intervals (:mod:`analytic.uncertainty`).
        path: the file (or binary file object) the PNG is saved to.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    p = len(unc.free)
    fig, axes = plt.subplots(2, p, figsize=(max(3.2 * p, 6), 6), squeeze=False)
    kinds = (("covariance", unc.covariance, "C0"), ("profile", unc.profile, "C1"), ("bootstrap", unc.bootstrap, "C2"))
    for j, n in enumerate(unc.free):
        vals, dev = unc.profile_grid[n]
        ax = axes[0, j]
        ax.plot(vals, dev, "o-", ms=3, color="C1")
        ax.axhline(float(stats.chi2.ppf(0.95, 1)), color="0.5", lw=0.8, ls="--")
        ax.set_title(n, fontsize=9)
        ax.set_ylabel("profile deviance" if j == 0 else "")
        hx = axes[1, j]
        hx.hist(unc.bootstrap_estimates[:, j], bins=20, color="C2", alpha=0.6)
        hx.set_ylabel("bootstrap refits" if j == 0 else "")
        for row, a in ((0, ax), (1, hx)):
            for label, ivs, colour in kinds:
                iv = ivs[n]
                for x in (iv or ()):
                    if x is not None:
                        a.axvline(x, color=colour, lw=0.9, label=label if (row == 1 and x == iv[0]) else None)
        for a in (ax, hx):
            a.tick_params(axis="x", labelsize=7)
            a.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(4))
    axes[1, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"95 % intervals: covariance, profile (dashed: chi2 level 3.84),\nbootstrap of "
                 f"{unc.bootstrap_estimates.shape[0]} refits (blocks of {unc.block} samples)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _uncertainty_markdown(unc) -> list[str]:
    """identify.md's section for the profile and bootstrap intervals (or why there are none)."""
    if isinstance(unc, str):
        return ["", f"No profile or bootstrap intervals: {unc}."]
    out = ["", f"95 % intervals three ways: the covariance, the profile likelihood ({unc.points} points over "
           f"+-3 standard errors), a moving-block bootstrap ({unc.bootstrap_estimates.shape[0]} refits, blocks of "
           f"{unc.block} samples); {unc.refits} refits in {unc.seconds:.1f} s.", "",
           "| parameter | covariance | profile | bootstrap | widths max / min |", "|---|---|---|---|---|"]

    def iv(v):
        return "—" if v is None or None in v else f"[{v[0]:.6g}, {v[1]:.6g}]"

    for n in unc.free:
        ws = [w[1] - w[0] for w in (unc.covariance[n], unc.profile[n], unc.bootstrap[n])
              if w is not None and None not in w]
        ratio = max(ws) / min(ws) if ws and min(ws) > 0 else math.inf
        out.append(f"| {n} | {iv(unc.covariance[n])} | {iv(unc.profile[n])} | {iv(unc.bootstrap[n])} | {ratio:.3g}"
                   + (" (disagree)" if n in unc.disagree else "") + " |")
    if unc.messages:
        out += [""] + [f"- {m}" for m in unc.messages]
    else:
        out += ["", f"They agree within a factor {unc.factor:g} for every parameter."]
    return out


def _version() -> str:
    return __version__


def write_outputs(out: Path, res: ident.FitResult, log: ident.LogData, log_path: Path, unc=None) -> list[Path]:
    """Every file of a fit, each through a temporary file in ``out`` and a rename (never half-written).

    The figures, identified.toml, identify.json, identify.md, identify.html; uncertainty.json with the
    uncertainty report. The images are written first: the page that shows them after them.

    Args:
        out: the output folder (made if absent).
        res: the fit's result.
        log: the log that was fitted.
        log_path: the log's file (named, with its SHA-256, in the provenance).
        unc: the profile and bootstrap intervals (:mod:`analytic.uncertainty`), or a string saying why there are
            none, or None (no such section).

    Returns:
        The files written, in order.
    """
    out.mkdir(parents=True, exist_ok=True)
    prov = {"log": str(log_path), "log sha256": _sha256(log_path), "model": res.model, "free": ",".join(res.free),
            "written": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "diffbot-mj": _version()}
    md = markdown(res, str(log_path)) + ("\n".join(_uncertainty_markdown(unc)) + "\n" if unc is not None else "")
    full = unc is not None and not isinstance(unc, str)
    import io


    pngs = {}
    for name, draw in (("fit.png", lambda b: plot_fit(res, log, b)),
                       ("residuals.png", lambda b: plot_residuals(res, log, b)),
                       ("acf.png", lambda b: pngs.setdefault("acf", plot_acf(res, log, b))),
                       *((("intervals.png", lambda b: plot_intervals(res, unc, b)),
                          ("uncertainty.png", lambda b: plot_uncertainty(unc, b))) if full else ())):
        buf = io.BytesIO()
        draw(buf)
        pngs[name] = buf.getvalue()
    acf_drawn = pngs.pop("acf")
    md += "\n".join(figures_markdown(acf_drawn, full)) + "\n"
    files = {
        "identified.toml": toml_text(res, prov),
        "identify.json": json.dumps(json_safe(result_dict(res, str(log_path))), indent=2, allow_nan=False) + "\n",
        "identify.md": md,
        "identify.html": html_page(md, f"diffbot identify: {', '.join(res.free)} ({res.model} model)"),
    }
    if full:
        files["uncertainty.json"] = json.dumps(json_safe(unc.as_dict()), indent=2, allow_nan=False) + "\n"
    written = []
    # the images first: the page that shows them is written after them
    for name, data in pngs.items():
        written.append(write_atomic(out / name, data))
    for name, text in files.items():
        written.append(write_atomic(out / name, text))
    return written


def inputs_markdown(scores, free) -> list[str]:
    """fisher.md's table of candidate inputs.

    Per input the relative Cramer-Rao errors (all free jointly), the worst of them, the D-criterion, and how many
    times smaller its worst error is than the log's own.

    Args:
        scores: the candidates' scores (:class:`analytic.design.InputScore`), best first, one named "this log".
        free: the free parameters, the table's columns.

    Returns:
        The section's Markdown lines.
    """
    own = next(s for s in scores if s.name == "this log")
    out = ["", "Candidate inputs on this log's grid (same duration, rate, parameter values and absolute noise per "
           "signal), best first: relative Cramer-Rao standard errors with every listed parameter free.", "",
           "| input | " + " | ".join(free) + " | worst | log det F / p | worst: this log's / the input's |",
           "|---|" + "---|" * (len(free) + 3)]

    def g(v):
        return "not identified" if not math.isfinite(v) else f"{v:.3g}"

    for s in scores:
        gain = own.worst / s.worst if math.isfinite(s.worst) and s.worst > 0 else 0.0
        out.append(f"| {s.name} | " + " | ".join(g(s.rel_stderr[n]) for n in free) + f" | {g(s.worst)} | "
                   + (f"{s.d_criterion:.3g}" if math.isfinite(s.d_criterion) else "singular") + f" | {gain:.3g} |")
    best = scores[0]
    out += [""] + [f"- {n}: {CANDIDATES[n]}" for n in CANDIDATES if any(s.name == n for s in scores)]
    if best.name == "this log":
        out += ["", "No candidate determines the parameters better than this log's own inputs."]
    else:
        worst_n = max(free, key=lambda n: own.rel_stderr[n])
        out += ["", f"Best: **{best.name}**; its worst relative error is {g(best.worst)} against this log's "
                f"{g(own.worst)} ({worst_n} here: {g(own.rel_stderr[worst_n])} -> {g(best.rel_stderr[worst_n])})"
                + (f", still above 1: no candidate determines {max(free, key=lambda n: best.rel_stderr[n])} at "
                   "this noise and length; fix it from another measurement or log longer" if best.worst > 1 else "")
                + "."]
    return out
