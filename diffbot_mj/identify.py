"""``diffbot identify``: fit the analytic model to a run log; write the estimates, their intervals and plots.

Reads a ``run.mcap`` of this project (:func:`diffbot_mj.mcaplog.read_run`) or a
CSV with the columns of ``trajectory.csv`` (t, u_L, u_P and the six fitted
signals at least), fits with :func:`analytic.identify.fit` and writes into DIR:

* ``identified.toml``: every parameter under ``[params]`` (loadable with
  ``--params``), the provenance as comments;
* ``identify.json``: estimates, standard errors, 95 % intervals, correlation,
  residual RMS, condition number, status, identified combinations;
* ``identify.md``: the same as Markdown tables;
* ``residuals.png``: model - log for each fitted signal, with the noise band;
* ``fit.png``, ``acf.png`` (and with ``--bootstrap`` ``intervals.png``): the fit over the log, the
  residuals' autocorrelation with the check's levels, the three intervals side by side
  (:mod:`diffbot_mj.identify_report`);
* ``identify.html``: identify.md with every figure, for a browser.

``--fisher`` fits nothing: it writes the Fisher information (relative
Cramer-Rao errors) of the log's inputs at the starting values instead.

Exit 0: the fit is trustworthy; 1: it is not (named: not-converged, at-bound,
rank-deficient), the files are written all the same; 2: bad input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

import analytic
from analytic import identify as ident
from analytic.fitmodels import signals as _signals
from analytic.params import ParameterError, Params, names, resolve
from analytic.residuals import LB_LAGS

from . import budget
from .errors import CheckFailed, DiffbotError, UsageError, regular_input
from .identify_cli import DEFAULT_FISHER_NOISE
from .outdir import json_safe, write_atomic, write_json


__all__ = ["DEFAULT_FISHER_NOISE", "REQUIRED_COLUMNS", "KNOWN_COLUMNS", "MAX_ABS", "check_values", "default_model", "read_log", "check_scenario_edges", "result_dict", "toml_text", "markdown",
           "plot_residuals", "plot_uncertainty", "write_outputs", "run", "fisher_report", "inputs_markdown", "cmd_identify",
           "log_samples", "check_log_memory"]


#: The CSV columns a fit needs.
REQUIRED_COLUMNS: tuple[str, ...] = ("t", "u_L", "u_P") + ident.SIGNALS
#: Every column a log of this project may hold (trajectory.csv, with the analytic and MuJoCo extras).
KNOWN_COLUMNS: tuple[str, ...] = analytic.conventions.COLUMNS + analytic.conventions.EXTRA_COLUMNS + \
    analytic.conventions.MUJOCO_COLUMNS
#: |value| above this [SI] is refused: 1e100 squared still fits a float, and no robot logs it.
MAX_ABS = 1e100
#: MCAP group of each needed column (diffbot_mj.mcaplog.records.GROUPS): ``/<robot>/state.<group>``.
_TOPIC_OF = {"u_L": "input_duty", "u_P": "input_duty", "i_L": "current_A", "i_P": "current_A",
             "omega_L": "motor_speed_rad_s", "omega_P": "motor_speed_rad_s", "v_B": "v_B_m_s",
             "omega_B": "omega_B_rad_s"}


# ----------------------------------------------------------------------------- reading logs

def read_log(path: str | Path, robot: str | None = None) -> tuple[ident.LogData, Params | None, dict]:
    """A log as :class:`analytic.identify.LogData`, the parameters it was made with (MCAP only) and its run metadata.

    Raises:
        UsageError: missing file, unknown format, missing column or topic, unknown robot, bad samples.
    """
    path = regular_input(path, "--log", "a run.mcap or a trajectory.csv")
    suffix = path.suffix.lower()
    try:
        if suffix == ".mcap":
            return _read_mcap(path, robot)
        if suffix == ".csv":
            if robot is not None:
                raise UsageError(f"--robot {robot!r}: a CSV holds one robot; --robot is for MCAP logs")
            return _read_csv(path), None, {}
    except ident.IdentifyError as e:
        raise UsageError(str(e)) from None
    raise UsageError(f"--log {str(path)!r}: unknown format {suffix!r}; allowed: .mcap (run.mcap), .csv")


#: measured peak memory of a fit (identify --free R,K of fig9's trajectory.csv with 4,001 and 200,001 rows,
#: /usr/bin/time: 168 and 410 MB): 1.23 kB a sample over 0.16 GB; and its CPU time, 23 us a sample (3.3 and
#: 7.8 s user time). A fit's evaluations are bounded (max_nfev), so both grow with the log's samples only
_FIT_BYTES_PER_SAMPLE = 1230
_FIT_BASE_BYTES = 0.16e9
_FIT_S_PER_SAMPLE = 23e-6
#: the smallest MCAP Message record [bytes]: opcode 1, length 8, channel 2, sequence 4, two times 8 each
_MIN_MESSAGE_BYTES = 31


def log_samples(path: Path) -> tuple[int, str]:
    """An upper bound of the samples a log holds, read without loading it: a CSV's lines; an MCAP's message
    count from its summary (every channel's, so at least the state's), else its size over the smallest
    message record. Returns (samples, how they were counted)."""
    if path.suffix.lower() == ".csv":
        lines = 0
        with open(path, "rb") as fh:
            while block := fh.read(1 << 20):
                lines += block.count(b"\n")
        return lines, "lines of the CSV"
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
        if summary is not None and summary.statistics is not None:
            return int(summary.statistics.message_count), "messages in the MCAP's summary"
    except Exception:  # noqa: BLE001 - a damaged file: read_log names what is wrong with it
        pass
    return budget.input_bytes(path) // _MIN_MESSAGE_BYTES, "bytes of the MCAP / 31 (it has no summary)"


def check_log_memory(path, max_gb: float) -> None:
    """identify's memory and time, estimated from the log's samples before it is read (exit 2 beyond
    ``--max-memory-gb``)."""
    path = regular_input(path, "--log", "a run.mcap or a trajectory.csv")   # never count a FIFO's lines
    n, how = log_samples(path)
    budget.log.debug("identify of %s: about %s at %.0f us a sample", path,
                     budget.duration(n * _FIT_S_PER_SAMPLE), _FIT_S_PER_SAMPLE * 1e6)
    budget.check_memory(_FIT_BASE_BYTES + n * _FIT_BYTES_PER_SAMPLE, max_gb, f"identify of --log {str(path)!r}",
                        f"{n:,} samples ({how}) x {_FIT_BYTES_PER_SAMPLE / 1e3:.2f} kB, plus "
                        f"{_FIT_BASE_BYTES / 1e9:.2f} GB", "fit a shorter log (or every n-th row of it)")


def _read_csv(path: Path) -> ident.LogData:
    import csv

    try:
        return _read_csv_text(path)
    except UnicodeDecodeError:
        # trajectory.csv is ASCII; a spreadsheet's latin-1 or UTF-16 export, or a binary file, is not.
        # The decoder's offset is within its buffer: the file's own is found again to name the line
        data = path.read_bytes()
        try:
            data.decode("utf-8")
            where = "somewhere"
        except UnicodeDecodeError as e:
            line = data.count(b"\n", 0, e.start) + 1
            where = f"{data[e.start]:#04x} at offset {e.start}, line {line},"
        raise UsageError(f"--log {str(path)!r}: not UTF-8 text (byte {where} cannot be decoded; a binary file, "
                         "or a CSV saved as latin-1 or UTF-16?): save it as UTF-8 (trajectory.csv is plain "
                         "ASCII)") from None
    except csv.Error as e:               # e.g. a NUL byte: a binary file named .csv
        raise UsageError(f"--log {str(path)!r}: not a CSV file the reader accepts ({e}); a binary file named "
                         ".csv? give a trajectory.csv") from None


def _read_csv_text(path: Path) -> ident.LogData:
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        r = csv.reader(fh)
        try:
            header = [h.strip() for h in next(r)]
        except StopIteration:
            raise UsageError(f"--log {str(path)!r}: empty file; expected a header with {', '.join(REQUIRED_COLUMNS)}")
        dup = sorted({h for h in header if header.count(h) > 1})
        if dup:
            raise UsageError(f"--log {str(path)!r}: column(s) {', '.join(dup)} appear more than once in the header; "
                             "which one is the signal is ambiguous: keep one")
        unknown = [h for h in header if h not in KNOWN_COLUMNS]
        if unknown:
            raise UsageError(f"--log {str(path)!r}: unknown column(s) {', '.join(repr(u) for u in unknown)}; a log's "
                             f"columns are those of trajectory.csv: {', '.join(KNOWN_COLUMNS)}")
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            raise UsageError(f"--log {str(path)!r}: missing column(s) {', '.join(missing)}; a fit needs "
                             f"{', '.join(REQUIRED_COLUMNS)} (the columns of trajectory.csv, analytic.COLUMNS)")
        idx = [header.index(c) for c in REQUIRED_COLUMNS]
        rows = []
        for line, row in enumerate(r, start=2):
            if not row:
                continue
            try:
                rows.append([float(row[k]) for k in idx])
            except (ValueError, IndexError):
                raise UsageError(f"--log {str(path)!r} line {line}: expected numbers in columns "
                                 f"{', '.join(REQUIRED_COLUMNS)}, got {row!r}") from None
    if not rows:
        raise UsageError(f"--log {str(path)!r}: a header and no samples")
    a = np.asarray(rows)
    check_values(a, REQUIRED_COLUMNS, str(path))
    return ident.LogData(a[:, 0], a[:, 1:3], a[:, 3:], source=str(path))


def check_values(a: np.ndarray, columns, source: str) -> None:
    """Refuse values no run can log: |x| > :data:`MAX_ABS` (non-finite ones LogData names).

    Args:
        a: (n, len(columns)) the log's values.
        columns: their names.
        source: the file, for the message.

    Raises:
        UsageError: naming the column, the sample, the value and the allowed range.
    """
    for j, c in enumerate(columns):
        col = a[:, j]
        bad = np.isfinite(col) & (np.abs(col) > MAX_ABS)
        if bad.any():
            k = int(np.argmax(bad))
            raise UsageError(f"--log {source!r}: column {c} sample {k} (t = {float(a[k, 0])!r} s) is {float(col[k])!r}; allowed "
                             f"|{c}| <= {MAX_ABS:g} (SI: larger values overflow the residual's squares, and no robot "
                             "logs them)")


def _read_mcap(path: Path, robot: str | None) -> tuple[ident.LogData, Params | None, dict]:
    from . import mcaplog

    try:
        run = mcaplog.read_run(path)
    except Exception as e:   # the mcap reader raises its own types for a corrupt file
        raise UsageError(f"--log {str(path)!r}: not a readable MCAP file ({type(e).__name__}: {e}); "
                         "a cut-short log can be repaired with 'diffbot recover'") from None
    from .mcaplog.records import META_PARAMS, META_RUN, message_path, state_topic

    # run.numeric is keyed by message path: /<robot>/state.<group>
    robots = sorted({key.split("/")[1] for key in run.numeric if key.count("/") == 2
                     and not key.startswith("/error/")})
    if robot is None:
        robot = "mujoco" if "mujoco" in robots else (robots[0] if len(robots) == 1 else None)
        if robot is None and not robots:
            raise UsageError(f"--log {str(path)!r} holds no robot's state (no /<robot>/state topic with messages): "
                             "not a diffbot run log, or one cut before its first sample; give a run.mcap of "
                             "simulate or compare")
        if robot is None:
            raise UsageError(f"--log {str(path)!r} holds robots {', '.join(robots)}; choose one with --robot")
    if robot not in robots:
        raise UsageError(f"--robot {robot!r}: not in {str(path)!r}; it holds {', '.join(robots) or 'no robot'}")
    cols: dict[str, np.ndarray] = {}
    t = None
    first = None
    for c in REQUIRED_COLUMNS[1:]:
        where = message_path(state_topic(robot), _TOPIC_OF[c])
        data = run.numeric.get(where)
        if data is None or c not in data:
            raise UsageError(f"--log {str(path)!r}: no signal {c} ({where}) for robot {robot!r}")
        tt = np.asarray(data["t"], dtype=float)
        if t is None:
            t, first = tt, where
        elif tt.shape != t.shape or np.any(np.abs(tt - t) > 1e-9):
            raise UsageError(f"--log {str(path)!r}: {where} is sampled at other times than "
                             f"{first}; a fit needs every signal at the same samples")
        cols[c] = np.asarray(data[c], dtype=float)
    meta = dict(run.metadata.get(META_RUN, {}))
    params = None
    if META_PARAMS in run.metadata:
        known = set(names())
        vals = {k: float(v) for k, v in run.metadata[META_PARAMS].items() if k in known}
        try:
            params = Params(**vals)
        except ParameterError as e:
            raise UsageError(f"--log {str(path)!r}: its parameter metadata is invalid: {e}") from None
    check_values(np.stack([t] + [cols[c] for c in REQUIRED_COLUMNS[1:]], axis=1), REQUIRED_COLUMNS, str(path))
    meta["robot"] = robot
    log = ident.LogData(t, np.stack([cols["u_L"], cols["u_P"]], axis=1),
                        np.stack([cols[s] for s in ident.SIGNALS], axis=1), source=str(path))
    check_scenario_edges(log, meta.get("scenario"), path)
    return log, params, meta


def default_model(meta: dict) -> tuple[str, str]:
    """The forward model a log's metadata calls for, and why: MuJoCo's robot is a rigid body (the CoG
    terms the paper drops are in it), an analytic robot of an MCAP log is its own model, a CSV says nothing."""
    robot = meta.get("robot")
    if robot == "mujoco":
        return "rigid", "the log is MuJoCo's robot, a rigid body with the CoG terms the paper model drops"
    if robot in ident.FIT_MODELS:
        return robot, f"the log is the analytic {robot} model's robot"
    return "paper", "a CSV carries no simulator metadata; the paper's model (16-18)"


def check_scenario_edges(log: ident.LogData, scenario: str | None, path: Path) -> None:
    """Where the log names its scenario, its input edges must fall on samples (the model holds u between them)."""
    try:
        sc = analytic.get_scenario(scenario) if scenario else None
    except KeyError:
        sc = None
    if sc is None:
        return
    t_end = float(log.t[-1])
    for name, u in (("u_L", sc.u_L), ("u_P", sc.u_P)):
        for e in u.breakpoints(0.0, t_end):
            k = e / log.dt
            if abs(k - round(k)) > 1e-6:
                raise UsageError(
                    f"--log {str(path)!r}: the {scenario} input {name} switches at t = {e:g} s, between the samples "
                    f"{math.floor(k) * log.dt:g} s and {math.ceil(k) * log.dt:g} s (step {log.dt:g} s); the model "
                    "holds each logged input until the next sample, so a fit would be biased. Log at a rate whose "
                    "step divides the edge times")


# ----------------------------------------------------------------------------- outputs

def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.6g}"


def result_dict(res: ident.FitResult, log_path: str) -> dict:
    """identify.json's content."""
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
    """identified.toml: every parameter under [params]; provenance and caveats as comments."""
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
            note = (f"  # fitted, not identified alone (see the identified combinations in identify.json)"
                    if n in unid or se is None else f"  # fitted, stderr {se:.3g}")
        lines.append(f"{n} = {v!r}{note}")
    return "\n".join(lines) + "\n"


def markdown(res: ident.FitResult, log_path: str) -> str:
    """identify.md: the estimates, the combinations and the residuals as tables."""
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
    """residuals.png: model - log of each signal against time, with the +-2 sigma noise band."""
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
    """uncertainty.png: per free parameter, its profile deviance (top) and the bootstrap histogram (bottom),
    with the three 95 % intervals marked (covariance, profile, bootstrap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    from scipy import stats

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


def _nuisance_kinds(args) -> tuple[str, ...]:
    return tuple(args.nuisance.split(",")) if args.nuisance is not None else ()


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


def write_outputs(out: Path, res: ident.FitResult, log: ident.LogData, log_path: Path, unc=None) -> list[Path]:
    """Every file (the figures, identified.toml, identify.json, identify.md, identify.html; uncertainty.json with
    the uncertainty report), each through a temporary file in ``out`` and a rename (never half-written)."""
    out.mkdir(parents=True, exist_ok=True)
    prov = {"log": str(log_path), "log sha256": _sha256(log_path), "model": res.model, "free": ",".join(res.free),
            "written": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "diffbot-mj": _version()}
    md = markdown(res, str(log_path)) + ("\n".join(_uncertainty_markdown(unc)) + "\n" if unc is not None else "")
    full = unc is not None and not isinstance(unc, str)
    import io

    from . import identify_report as IR

    pngs = {}
    for name, draw in (("fit.png", lambda b: IR.plot_fit(res, log, b)),
                       ("residuals.png", lambda b: plot_residuals(res, log, b)),
                       ("acf.png", lambda b: pngs.setdefault("acf", IR.plot_acf(res, log, b))),
                       *((("intervals.png", lambda b: IR.plot_intervals(res, unc, b)),
                          ("uncertainty.png", lambda b: plot_uncertainty(unc, b))) if full else ())):
        buf = io.BytesIO()
        draw(buf)
        pngs[name] = buf.getvalue()
    acf_drawn = pngs.pop("acf")
    md += "\n".join(IR.figures_markdown(acf_drawn, full)) + "\n"
    files = {
        "identified.toml": toml_text(res, prov),
        "identify.json": json.dumps(json_safe(result_dict(res, str(log_path))), indent=2, allow_nan=False) + "\n",
        "identify.md": md,
        "identify.html": IR.html_page(md, f"diffbot identify: {', '.join(res.free)} ({res.model} model)"),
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




def _version() -> str:
    from . import __version__

    return __version__


# ----------------------------------------------------------------------------- the command

def run(args) -> int:
    """The command's work; raises UsageError (2) or CheckFailed (1)."""
    free = tuple(n.strip() for n in (args.free or "").split(",")) if args.free is not None else ()
    log_path = Path(args.log)
    # --noise is the Fisher report's assumed noise; a fit measures its own, so there it would change nothing
    if args.noise is not None and not args.fisher:
        raise UsageError(f"--noise {args.noise!r} applies to --fisher only (a fit estimates the noise from the "
                         "log's residuals): add --fisher, or drop --noise")
    if args.bootstrap is not None and args.fisher:
        raise UsageError(f"--bootstrap {args.bootstrap!r} applies to a fit, and --fisher fits nothing: drop one")
    if args.bootstrap is not None and not 100 <= args.bootstrap <= 100_000:
        raise UsageError(f"--bootstrap {args.bootstrap!r}: the number of bootstrap refits, allowed 100 .. 100000")
    if args.inputs is not None and not args.fisher:
        raise UsageError(f"--inputs {args.inputs!r} applies to --fisher only (it scores candidate inputs, fitting "
                         "nothing): add --fisher, or drop --inputs")
    if args.inputs is not None:
        _candidates(args.inputs)
    if args.noise is not None and not (math.isfinite(args.noise) and 0 < args.noise < 1):
        raise UsageError(f"--noise {args.noise!r}: the noise level as a fraction of each signal's peak, in (0, 1)")
    try:
        ident.check_free(free, args.model or "paper")
        nuisance = ident.check_nuisance(tuple(args.nuisance.split(",")) if args.nuisance is not None else ())
    except ident.IdentifyError as e:
        raise UsageError(str(e)) from None
    check_log_memory(log_path, args.max_memory_gb)
    log, logged, meta = read_log(log_path, args.robot)
    if args.model is None:
        args.model, why = default_model(meta)
        print(f"note: --model {args.model} ({why}; --model chooses another)", file=sys.stderr)
    free = ident.check_free(free, args.model)
    base = logged if logged is not None else analytic.PAPER
    try:
        start = resolve(args.params, args.sets, base=base)
    except (ParameterError, OSError) as e:
        raise UsageError(f"starting values: {e}") from None
    except Exception as e:      # tomllib.TOMLDecodeError
        raise UsageError(f"--params {args.params!r}: {e}") from None
    if logged is None:
        print("note: a CSV carries no parameters; starting from the paper's values (Tables I, II) with "
              "--params/--set on top (set the run's geometry, e.g. --set l_L=0.05 --set l_P=0.05 for fig8-10)",
              file=sys.stderr)
    from .outdir import OutputDir

    # --out is a transaction (diffbot_mj.outdir): the previous complete result or the new one, never a mix
    with OutputDir(args.out, overwrite=args.overwrite) as od:
        od.manifest.update(params=start.as_dict(), log=str(log_path), free=list(free), model=args.model,
                           nuisance=list(nuisance),
                           seeds={"note": "deterministic: no random numbers are drawn"} if args.bootstrap is None
                           else {"bootstrap": 0, "note": "the bootstrap's block starts come from this seed"})
        out = od.path
        if args.fisher:
            return _fisher(args, log, start, free, out, log_path, shown=od.out)
        try:
            res = ident.fit(log, start, free, args.model, nuisance=tuple(args.nuisance.split(","))
                            if args.nuisance is not None else ())
        except ident.IdentifyError as e:
            raise UsageError(str(e)) from None
        except (ident.FitFailed, RuntimeError) as e:     # RuntimeError: the rigid model's ODE solver gave up
            raise CheckFailed(f"fit failed ({', '.join(free)}): {e}") from None
        unc = None
        if args.bootstrap is not None:
            from analytic import uncertainty as U

            try:
                unc = U.uncertainty(log, res, nuisance=_nuisance_kinds(args), refits=args.bootstrap)
            except ident.IdentifyError as e:
                unc = str(e)
        paths = write_outputs(out, res, log, log_path, unc)
        # the terminal gets the tables; the figures are for identify.html
        print((out / "identify.md").read_text().split("\n## Figures\n")[0])
        print("wrote " + ", ".join(str(od.out / p.name) for p in paths))
        if not res.ok:
            raise CheckFailed(f"fit not trustworthy ({res.status}): " + " ".join(res.messages))
    return 0


def fisher_report(log: ident.LogData, start: Params, free, model: str, noise: float) -> dict:
    """Fisher information of the log's inputs at ``start``, noise ``noise`` x the peak of each signal's kind.

    Kinds: the two currents share one peak, the two motor speeds another; v_B and omega_B use at
    least r_G and r_G / (l_L + l_P) times the motor speeds' peak.
    """
    Y0 = _signals(model, [start], log.dt, log.u)[0]
    pk = dict(zip(ident.SIGNALS, np.max(np.abs(Y0), axis=0)))
    # "1 % of the peak" of the signal's kind: a straight run has omega_B = 0 exactly, a spin v_B = 0,
    # and 1 % of a zero peak would be a noiseless sensor. Chassis speeds take the scale the motor
    # speeds give them through (14a,b).
    w = max(pk["omega_L"], pk["omega_P"])
    scale = {"i_L": max(pk["i_L"], pk["i_P"]), "i_P": max(pk["i_L"], pk["i_P"]), "omega_L": w, "omega_P": w,
             "v_B": max(pk["v_B"], start.r_G * w), "omega_B": max(pk["omega_B"], start.r_G / start.track * w)}
    sig = {k: max(noise * v, 1e-300) for k, v in scale.items()}
    F, se_joint = ident.fisher_information(log, start, free, model, noise=sig)
    diag = np.diag(F)
    se_alone = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), np.inf)
    w = np.linalg.eigvalsh(F)
    return {"model": model, "free": list(free), "noise_fraction_of_peak": noise, "noise_sigma": sig,
            "samples": int(log.t.size), "dt": log.dt,
            "fisher_relative": F.tolist(),
            "rel_stderr_alone": dict(zip(free, map(float, se_alone))),
            "rel_stderr_joint": {n: (None if not math.isfinite(v) else float(v)) for n, v in zip(free, se_joint)},
            "condition_number": float(math.sqrt(w[-1] / w[0])) if w[0] > 0 else None,
            "at": {n: getattr(start, n) for n in free}}


def _candidates(text: str) -> tuple[str, ...]:
    """--inputs: ``all`` or a comma-separated subset of analytic.design.CANDIDATES, each once."""
    from analytic.design import CANDIDATES

    names_ = tuple(CANDIDATES) if text == "all" else tuple(n.strip() for n in text.split(","))
    if not names_ or any(n not in CANDIDATES for n in names_) or len(set(names_)) != len(names_):
        raise UsageError(f"--inputs {text!r}: allowed 'all' or a comma-separated subset of "
                         f"{', '.join(CANDIDATES)}, each once")
    return names_


def inputs_markdown(scores, free) -> list[str]:
    """fisher.md's table of candidate inputs: per input the relative Cramer-Rao errors (all free jointly), the
    worst of them, the D-criterion, and how many times smaller its worst error is than the log's own."""
    from analytic.design import CANDIDATES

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


def _fisher(args, log, start, free, out: Path, log_path: Path, shown: Path | None = None) -> int:
    noise = DEFAULT_FISHER_NOISE if args.noise is None else args.noise
    rep = fisher_report(log, start, free, args.model, noise)
    rep["log"] = str(log_path)
    lines = [f"# Fisher information: {log_path} ({args.model} model, noise {noise:g} x each signal's peak, "
             f"{rep['samples']} samples at {1 / log.dt:g} Hz)", "",
             "Relative Cramer-Rao standard errors (the best any unbiased fit of this log can do):", "",
             "| parameter | value | alone (others known) | jointly (all listed free) |", "|---|---|---|---|"]
    for n in free:
        j = rep["rel_stderr_joint"][n]
        lines.append(f"| {n} | {getattr(start, n):.6g} | {rep['rel_stderr_alone'][n]:.3g} | "
                     + ("not identified" if j is None else f"{j:.3g}") + " |")
    if args.inputs is not None:
        from analytic.design import rank_inputs

        scores = rank_inputs(log, start, free, args.model, rep["noise_sigma"], candidates=_candidates(args.inputs))
        lines += inputs_markdown(scores, free)
        rep["inputs"] = [{"input": s.name, "rel_stderr_joint": {n: (v if math.isfinite(v) else None)
                                                                  for n, v in s.rel_stderr.items()},
                          "worst": s.worst if math.isfinite(s.worst) else None,
                          "log_det_F_per_parameter": s.d_criterion if math.isfinite(s.d_criterion) else None}
                         for s in scores]
    text = "\n".join(lines) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    a = write_json(out / "fisher.json", rep)
    b = write_atomic(out / "fisher.md", text)
    print(text)
    shown = out if shown is None else shown
    print(f"wrote {shown / a.name}, {shown / b.name}")
    return 0


def cmd_identify(args) -> int:
    try:
        return run(args)
    except DiffbotError as e:
        print(f"diffbot identify: {'FAIL' if isinstance(e, CheckFailed) else 'error'}: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        # every output file is written through a temporary file and a rename: none is half-written
        print("diffbot identify: interrupted by SIGINT", file=sys.stderr)
        return 128 + 2
