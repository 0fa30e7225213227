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
  (:mod:`diffbot_mj.identify._figures`);
* ``identify.html``: identify.md with every figure, for a browser.

``--fisher`` fits nothing: it writes the Fisher information (relative
Cramer-Rao errors) of the log's inputs at the starting values instead.

Exit 0: the fit is trustworthy; 1: it is not (named: not-converged, at-bound,
rank-deficient), the files are written all the same; 2: bad input.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import analytic
from analytic import identify as ident, uncertainty as U
from analytic.fitmodels import signals as _signals
from analytic.overrides import resolve
from analytic.params import ParameterError, Params
from analytic.design import CANDIDATES, rank_inputs

from ..errors import CheckFailed, DiffbotError, UsageError
from ._options import DEFAULT_FISHER_NOISE
from ._logs import check_log_memory, default_model, read_log
from ._report import inputs_markdown, write_outputs
from ..outdir import write_atomic, write_json, OutputDir


__all__ = ["DEFAULT_FISHER_NOISE", "run", "fisher_report", "cmd_identify"]






def _nuisance_kinds(args) -> tuple[str, ...]:
    return tuple(args.nuisance.split(",")) if args.nuisance is not None else ()


# ----------------------------------------------------------------------------- the command

def run(args) -> int:
    """The command's work; raises UsageError (2) or CheckFailed (1).

    Args:
        args: the parsed command line of ``diffbot identify``.

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad option, value or log (exit 2).
        CheckFailed: the fit or a check of it failed (exit 1).
    """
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

    Args:
        log: the log, supplying the inputs and the time grid.
        start: the parameters where the sensitivities are taken.
        free: the names of the free parameters.
        model: the forward model, ``paper`` | ``rigid``.
        noise: the assumed noise, a fraction of each signal kind's peak (e.g. 0.01 for 1 %).

    Returns:
        ``fisher.json``'s content: the model, the free names, the noise (fraction and each signal's sigma in the
        signal's SI unit), the samples and ``dt`` [s], the Fisher matrix ``(n_free, n_free)`` in relative units
        (d/d ln p), each parameter's relative standard error alone and jointly (None where singular), the
        condition number (None where singular) and the starting values.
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
    names_ = tuple(CANDIDATES) if text == "all" else tuple(n.strip() for n in text.split(","))
    if not names_ or any(n not in CANDIDATES for n in names_) or len(set(names_)) != len(names_):
        raise UsageError(f"--inputs {text!r}: allowed 'all' or a comma-separated subset of "
                         f"{', '.join(CANDIDATES)}, each once")
    return names_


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
    """``diffbot identify``: a fit of a log (or its Fisher report), its files written, every error an exit code.

    Args:
        args: the parsed options of :func:`add_parser`'s parser.

    Returns:
        The exit code: 0 the fit was made and is trustworthy (or the Fisher report was written), 1 the fit
        failed or is not trustworthy (``CheckFailed``, named on stderr),
        2 bad input or environment (``UsageError``), 130 on SIGINT (no output file is half-written).
    """
    try:
        return run(args)
    except DiffbotError as e:
        print(f"diffbot identify: {'FAIL' if isinstance(e, CheckFailed) else 'error'}: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        # every output file is written through a temporary file and a rename: none is half-written
        print("diffbot identify: interrupted by SIGINT", file=sys.stderr)
        return 128 + 2
