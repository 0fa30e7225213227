"""The files of ``diffbot identify``: what a fit shows a person.

``identified.toml``, ``identify.json`` and ``identify.md`` (:func:`write_outputs`; ``fisher.md``'s table of
candidate inputs, :func:`inputs_markdown`), the figures of :mod:`diffbot_mj.identify._figures` (fit,
residuals, their autocorrelation, the intervals), and ``identify.html``: identify.md with every figure, for a
browser (tables scroll on a phone).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from pathlib import Path

import analytic
from analytic import identify as ident
from analytic.params import names
from analytic.residuals import LB_LAGS
from analytic.design import CANDIDATES

from .. import __version__
from ..outdir import json_safe, write_atomic
from ._figures import figures_markdown, plot_acf, plot_fit, plot_intervals, plot_residuals, plot_uncertainty

__all__ = ["html_page", "result_dict", "toml_text", "markdown", "write_outputs", "inputs_markdown"]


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
