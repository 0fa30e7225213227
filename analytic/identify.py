"""Fit the analytic model's parameters to a logged run, with honest confidence intervals.

Weighted nonlinear least squares (:func:`scipy.optimize.least_squares`, trust
region reflective, the parameter object's ranges as bounds) of the six signals
:data:`SIGNALS` of a log against the ``paper`` (16-18) or ``rigid`` model driven
by the logged inputs (held between samples). Each signal is weighted by
1 / sigma_s, its noise level, estimated as the RMS of its own residual and
re-estimated after every fit until it changes by less than 1 %.

Identifiability comes from the SVD of the weighted Jacobian with columns scaled
to relative changes (d r / d ln p). Directions whose singular value is below
:data:`RANK_TOL` times the largest are not identified: the log constrains only
the products of powers of the free parameters orthogonal to them (for example
r and p_G enter the model only as r_G = r / p_G; U_0, R, R_z, L, K, J, k_r, m,
J_B, k_v, k_omega only up to one common factor, since no voltage is logged).
Such parameters get no standard error; the identified combinations do.

The problem a fit solves (the log, the free parameters, the residual and its Jacobian, the rank
decision's error budget) is :mod:`analytic.fitproblem`; what a fit's estimates are checked with beyond
the residual tests is :mod:`analytic.fitchecks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from .fitchecks import MAX_BIAS_SE, MIN_COVERAGE, Z95, correlation_inflation, coverage_at_bias, omitted_cog
from .fitmodels import FIT_MODELS, SIGNALS
from .fitproblem import (COV_STEP, NOT_IN_MODEL, NUISANCE_KINDS, RANK_TOL, FitFailed, FitProblem,
                         IdentifyError, LogData, check_free, check_nuisance, fisher_information, param_ranges)
from .residuals import FAMILY_ALPHA, NOISELESS, SignalCheck, ar_fit, check_signals
from .params import Params, describe_range


@dataclass(frozen=True)
class Combination:
    """prod_j p_j ** exponents[j]: a product of powers of free parameters.

    Attributes:
        exponents: {name: exponent}.
        value: its value at the estimate (None for an unidentified direction).
        rel_stderr: standard error of its logarithm = relative standard error (None if unidentified).
    """

    exponents: dict[str, float]
    value: float | None = None
    rel_stderr: float | None = None

    @property
    def text(self) -> str:
        num, den = [], []
        for n, e in self.exponents.items():
            a = abs(e)
            term = n if abs(a - 1) < 1e-9 else f"{n}^{_fmt_exp(a)}"
            (num if e > 0 else den).append(term)
        s = "*".join(num) if num else "1"
        return s + ("/" + ("*".join(den) if len(den) == 1 else "(" + "*".join(den) + ")") if den else "")


def _fmt_exp(a: float) -> str:
    for q in (1, 2, 3, 4):
        if abs(a * q - round(a * q)) < 1e-9:
            return f"{round(a * q)}" if q == 1 else f"({round(a * q)}/{q})"
    return f"{a:.4g}"


@dataclass(frozen=True)
class FitResult:
    """What a fit found, and how far to trust it.

    Attributes:
        model: ``paper`` | ``rigid``.
        free: the free parameter names, in the order of every array here.
        start, params: the parameters before and after the fit.
        stderr: {name: standard error [SI]} (None: not identified alone).
        interval95: {name: (low, high)} (None: not identified alone).
        correlation: (p, p) correlation of the estimates (NaN where not identified).
        sigma: {signal: the noise level used as its weight [SI]}.
        residual_rms: {signal: RMS of model - log [SI]}.
        singular_values: (p,) of the weighted, relatively scaled Jacobian, descending.
        condition_number: s_max / s_min (inf if s_min is 0).
        identified: combinations the log determines (one per free parameter if the fit has full rank).
        unidentified: directions the log cannot see (exponents of the null-space vectors).
        status: ``ok`` or the failed checks joined by ``+``: ``not-converged``, ``at-bound``,
            ``rank-deficient``, ``interval-outside-range``, ``model_error`` (the residual is not noise
            independent of the inputs), ``noiseless`` (no noise in the log: the intervals mean nothing).
        messages: one sentence per failed check, naming the parameters.
        n_residuals, nfev, reweights: sizes and effort.
        fitted: (n, 6) model signals at the estimate (nuisance terms applied).
        nuisance: names of the fitted sensor nuisance parameters (``offset_<signal>`` [SI],
            ``gain_<signal>`` [1], relative gain error; ``delay`` [s], the transport delay from the
            inputs to the signals, >= 0), reported apart from the physical ones.
        nuisance_estimates, nuisance_stderr, nuisance_interval95: as for the physical parameters.
        checks: the residual checks per signal (:mod:`analytic.residuals`).
        holdout: the fit of the first part of the log predicting the rest (empty if not made):
            ``signals``: {signal: {fit_percent, rms_ratio}}; ``stat``, ``dof``, ``p``, ``failed``: the
            test that the two fits' estimates differ by no more than their covariances allow.
        noiseless: the residual is below :data:`analytic.residuals.NOISELESS` of every signal's peak.
        covariance: (q, q) of the free then the nuisance parameters [SI] (NaN where not identified).
        omitted: a paper-model fit with m l_T != 0: how far the centre-of-gravity terms the model drops
            move each estimate on this log, in standard errors (``shift_se``), and the most powerful
            residual test's chance to see them (``detect_power``); empty otherwise (:func:`omitted_cog`).
        noise_ar: per signal, the AR coefficients of the noise model the weights used (empty: white).
        variance_factor: s^2, the weighted residual's variance per degree of freedom times the
            lag-1 widening: the covariance is s^2 (J^T J)^-1 (and a profile's deviance is over it).
    """

    model: str
    free: tuple[str, ...]
    start: Params
    params: Params
    stderr: dict[str, float | None]
    interval95: dict[str, tuple[float, float] | None]
    correlation: np.ndarray
    sigma: dict[str, float]
    residual_rms: dict[str, float]
    singular_values: np.ndarray
    condition_number: float
    identified: tuple[Combination, ...]
    unidentified: tuple[Combination, ...]
    status: str
    messages: tuple[str, ...]
    n_residuals: int
    nfev: int
    reweights: int
    fitted: np.ndarray = field(repr=False)
    nuisance: tuple[str, ...] = ()
    nuisance_estimates: dict[str, float] = field(default_factory=dict)
    nuisance_stderr: dict[str, float | None] = field(default_factory=dict)
    nuisance_interval95: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    checks: tuple[SignalCheck, ...] = ()
    holdout: dict = field(default_factory=dict)
    noiseless: bool = False
    covariance: np.ndarray | None = field(default=None, repr=False)
    omitted: dict = field(default_factory=dict)
    noise_ar: tuple[tuple[float, ...], ...] = ()
    variance_factor: float = 1.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def estimates(self) -> dict[str, float]:
        return {n: getattr(self.params, n) for n in self.free}


def _rref_null(N: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Reduced row echelon form of the null-space basis N^T (k, p), with complete pivoting.

    The pivot of each row is the parameter that moves most along the remaining
    null directions, so the identified combinations built from the other
    parameters carry exponents of magnitude <= 1 on the pivots (J * m^1e-4, not J^1252 * m).
    """
    A = N.T.copy()
    k, p = A.shape
    piv: list[int] = []
    free_rows = list(range(k))
    for _ in range(k):
        sub = np.abs(A[np.ix_(free_rows, [c for c in range(p) if c not in piv])])
        i, jj = np.unravel_index(int(np.argmax(sub)), sub.shape)
        row = free_rows[i]
        col = [c for c in range(p) if c not in piv][jj]
        A[row] /= A[row, col]
        for o in range(k):
            if o != row:
                A[o] -= A[o, col] * A[row]
        piv.append(col)
        free_rows.remove(row)
    order = np.argsort(piv)
    rows = [int(np.nonzero(np.abs(A[:, c]) > 0.5)[0][0]) for c in np.array(piv)[order]]
    return A[rows], list(np.array(piv)[order])


def _snap(e: np.ndarray) -> np.ndarray:
    """Exponents within 1e-6 of a multiple of 1/4 become that multiple (r/p_G, not r^1.0000003/p_G)."""
    q = np.round(e * 4) / 4
    return np.where(np.abs(e - q) < 1e-6, q, e)


#: Fraction of the log kept back by the holdout check (fitted on the rest, predicted).
HOLDOUT = 0.3


def fit(log: LogData, start: Params, free, model: str = "paper", *, nuisance=(), max_reweights: int = 6,
        max_nfev: int = 60, holdout: float = HOLDOUT, checks: bool = True, noise_model: bool = True) -> FitResult:
    """Fit ``free`` parameters of ``model`` to ``log``, starting from ``start``.

    Args:
        log: the run.
        start: starting values of the free parameters, and the fixed values of all others.
        free: names of the free parameters (see :func:`check_free`).
        model: ``paper`` or ``rigid``.
        nuisance: kinds of sensor nuisance parameters fitted jointly (:data:`NUISANCE_KINDS`).
        max_reweights: noise re-estimations at most (each followed by a refit).
        max_nfev: least-squares iterations per fit at most.
        holdout: fraction of the log at its end predicted by a fit of the rest (0: no holdout check).
        checks: run the residual checks (whitened Ljung-Box, input correlation, holdout).
        noise_model: weigh each signal's residual by a fitted AR(p) noise model (else white noise).

    Returns:
        :class:`FitResult`; its ``status`` says whether the fit can be trusted.
    """
    free = check_free(free, model)
    nz = check_nuisance(nuisance)
    if not (math.isfinite(holdout) and 0.0 <= holdout < 1.0):
        raise IdentifyError(f"holdout = {holdout!r}: a fraction of the log in [0, 1)")
    prob = FitProblem(log, start, free, model, nz)
    allnames = prob.names
    rng = param_ranges(free)
    lo = prob.lo
    hi = np.full(len(allnames), np.inf)
    theta = np.concatenate([np.array([getattr(start, n) for n in free]), np.zeros(len(nz))]) / prob.scale
    for j, r in enumerate(rng):
        if r == ">0" and not theta[j] > 0:
            raise IdentifyError(f"start value {free[j]} = {getattr(start, free[j])!r} must be > 0")
    # TRF keeps iterates strictly inside; a start on a ">= 0" bound (R_z = 0) is nudged in by 1e-3 of its scale
    theta = np.where(theta <= lo, lo + 1e-3, theta)

    N = log.y.size
    # initial weights: 1 % of each signal's peak (any positive guess works; the reweighting sets them)
    # floor: 1e-10 of the peak, above the models' own error (roundoff; the rigid ODE's 1e-12 tolerance)
    floor = 1e-10 * np.maximum(prob.peak, 1e-300)
    prob.sigma = np.maximum(1e-2 * prob.peak, floor)
    messages: list[str] = []
    codes: list[str] = []
    res = None
    reweights = 0
    converged_weights = False
    prev = None
    for reweights in range(1, max_reweights + 1):
        res = least_squares(prob.fun, theta, jac=lambda th: prob.jac(th), bounds=(lo, hi), method="trf",
                            x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev)
        theta = res.x
        Y = prob.signals_at(theta)
        raw = Y - log.y
        # the noise model: per signal an AR(p) fitted to its residual (prediction-error weighting, so
        # coloured noise is weighed as what it is); none for a residual at roundoff or model-error level
        # (a noiseless log), whose "noise model" would be a fit to the misfit
        if noise_model:
            quiet = np.sqrt(np.mean(raw**2, axis=0)) < NOISELESS * np.maximum(prob.peak, 1e-300)
            prob.ar = [np.zeros(0) if quiet[s] else ar_fit(raw[:, s]) for s in range(len(SIGNALS))]
        rms = np.sqrt(np.mean(prob.whiten(raw) ** 2, axis=0))
        new_sigma = np.maximum(rms, floor)
        change = float(np.max(np.abs(new_sigma / prob.sigma - 1.0)))
        # The weights matter only through the estimate: stop when a refit moved it by < 10 % of its
        # standard error (this fit's Jacobian, widened for correlated residuals), or the noise levels
        # changed by < 1 %.
        moved = rel_moved = math.inf
        if prev is not None:
            infl = correlation_inflation(prob.whiten(raw) / prob.sigma)[0]
            s2 = 2 * res.cost / max(N - theta.size, 1) * infl
            se = np.sqrt(np.abs(np.diag(np.linalg.pinv(res.jac.T @ res.jac))) * s2)
            moved = float(np.max(np.abs(theta - prev) / np.maximum(se, 1e-300)))
            rel_moved = float(np.max(np.abs(theta - prev) / np.maximum(np.abs(prev), 1e-3)))
        prob.sigma = new_sigma
        prev = theta.copy()
        if res.status == 0:
            break
        # (or by < 1e-6 relative, far below any claim made of it: a noiseless log's residual is
        # roundoff or model error, whose level jumps from refit to refit while the estimate stays put)
        if change < 1e-2 or moved < 0.1 or rel_moved < 1e-6:
            converged_weights = True
            break
    if res.status == 0:
        codes.append("not-converged")
        messages.append(f"not-converged: least squares stopped after {max_nfev} evaluations without meeting "
                        f"its tolerances (parameters {', '.join(free)}): {res.message}")
    elif not converged_weights:
        codes.append("not-converged")
        messages.append(f"not-converged: after {max_reweights} refits the noise levels still changed by "
                        f"{change:.2%} and the estimate by {moved:.2g} standard errors")
    p_hat = prob.params(theta)
    Y = prob.signals_at(theta)
    rms = np.sqrt(np.mean((Y - log.y) ** 2, axis=0))

    # --- covariance from the central-difference Jacobian at the estimate
    J = prob.jac(theta, step=COV_STEP, central=True)                      # d r / d theta
    est = theta * prob.scale
    # relative columns d r / d ln p (absolute scale for a parameter at ~0, e.g. l_T, and every nuisance term)
    d = np.where(np.abs(est) > 1e-3 * prob.scale, np.abs(est), prob.scale)
    d[prob.n_phys:] = prob.scale[prob.n_phys:]
    Jd = J * (d / prob.scale)
    U, S, Vt = np.linalg.svd(Jd, full_matrices=False)
    smax = S[0] if S.size and S[0] > 0 else 0.0
    rank = int(np.sum(S > RANK_TOL * smax)) if smax > 0 else 0
    cond = float(S[0] / S[-1]) if S[-1] > 0 else math.inf
    r = prob.weighted(Y)
    dof = max(N - rank, 1)
    infl, rho = correlation_inflation(r.reshape(Y.shape))
    s2 = float(r @ r) / dof * infl
    if infl > 1.0:
        messages.append(f"residuals are correlated in time (lag-1 autocorrelation up to {rho:.6f}, "
                        f"signal noise is not white): standard errors widened by sqrt((1 + rho)/(1 - rho)) = "
                        f"{math.sqrt(infl):.3g}")
    V = Vt.T
    Vr, Sr = V[:, :rank], S[:rank]
    cov_rel = (Vr / Sr**2) @ Vr.T * s2                                  # covariance of dp / d
    cov = cov_rel * np.outer(d, d)
    Vn = V[:, rank:]
    touched = np.any(np.abs(Vn) > 1e-6, axis=1) if Vn.size else np.zeros(len(allnames), dtype=bool)

    stderr: dict[str, float | None] = {}
    interval: dict[str, tuple[float, float] | None] = {}
    for j, n in enumerate(allnames):
        if touched[j]:
            stderr[n] = None
            interval[n] = None
        else:
            se = math.sqrt(max(cov[j, j], 0.0))
            stderr[n] = se
            interval[n] = (est[j] - Z95 * se, est[j] + Z95 * se)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    corr[touched, :] = np.nan
    corr[:, touched] = np.nan
    cov_nan = cov.copy()
    cov_nan[touched, :] = np.nan
    cov_nan[:, touched] = np.nan

    identified: list[Combination] = []
    unidentified: list[Combination] = []
    if rank < len(allnames):
        codes.append("rank-deficient")
        A, piv = _rref_null(Vn)
        for row in A:
            e = _snap(row / np.max(np.abs(row)))
            unidentified.append(Combination({allnames[j]: float(e[j]) for j in range(len(allnames))
                                             if abs(e[j]) > 1e-9}))
        for j in range(len(allnames)):
            if j in piv:
                continue
            w = np.zeros(len(allnames))
            w[j] = 1.0
            for i, pc in enumerate(piv):
                w[pc] = -A[i, j]
            w = _snap(w)
            identified.append(_combination(allnames, w, est, cov_rel))
        desc = "; ".join(f"{c.text} is not seen by the log" for c in unidentified)
        messages.append(f"rank-deficient: {len(allnames) - rank} of {len(allnames)} directions not identified "
                        f"(singular value < {RANK_TOL:g} x largest): {desc}; identified instead: "
                        + ", ".join(c.text for c in identified))
    else:
        for j in range(len(allnames)):
            w = np.zeros(len(allnames))
            w[j] = 1.0
            identified.append(_combination(allnames, w, est, cov_rel))

    at_bound = [n for j, n in enumerate(free) if theta[j] <= lo[j] + 1e-9 or (res is not None and res.active_mask[j])]
    if at_bound:
        codes.append("at-bound")
        messages.append("at a bound of its range: " + ", ".join(
            f"{n} = {getattr(p_hat, n):.6g} (allowed {_range_text(n)})" for n in at_bound))
    # a linearised interval that leaves the parameter's range says the log does not determine it to
    # +-51 % (1.96 standard errors reach 0): the interval is meaningless there, not a finding
    outside = [n for j, n in enumerate(free) if rng[j] in (">0", ">=0") and n not in at_bound
               and interval[n] is not None and interval[n][0] < 0]
    if outside:
        codes.append("interval-outside-range")
        messages.append("interval-outside-range: the 95 % interval reaches below 0 for " + ", ".join(
            f"{n} [{interval[n][0]:.4g}, {interval[n][1]:.4g}] (allowed {_range_text(n)})" for n in outside)
            + ": the log does not determine it; fix it from another measurement or use an input that excites it")

    sig_checks: tuple[SignalCheck, ...] = ()
    hold: dict[str, dict[str, float]] = {}
    resid = Y - log.y
    noiseless = bool(np.all(np.sqrt(np.mean(resid**2, axis=0)) < NOISELESS * np.maximum(prob.peak, 1e-300)))
    if checks:
        sig_checks = tuple(check_signals(resid, log.u, SIGNALS, prob.peak))
        if noiseless:
            codes.append("noiseless")
            worst = max(c.rel_rms for c in sig_checks)
            messages.append(f"noiseless: the residual is at most {worst:.2g} of each signal's peak (below "
                            f"{NOISELESS:g}, no sensor's noise): it is roundoff or model error, not noise, so the "
                            "intervals and the residual checks mean nothing; the estimates are only as good as the "
                            "model")
        else:
            alpha = FAMILY_ALPHA / (3 * len(SIGNALS))
            failing = [(c, c.failed(alpha)) for c in sig_checks]
            if holdout > 0:
                hold = _holdout(log, prob, theta, cov_nan, free, model, nuisance, holdout, alpha)
                if hold.get("failed"):
                    # the test is on the estimates; name the signal the part's prediction misses most
                    worst = max(hold["signals"], key=lambda s_: hold["signals"][s_]["rms_ratio"] or 0.0)
                    next(f for c, f in failing if c.signal == worst).append("holdout")
            bad = [(c, f) for c, f in failing if f]
            if bad:
                codes.append("model_error")
                messages.append(
                    "model_error: the residual is not noise independent of the inputs (per-test level "
                    f"{alpha:.2g}, {FAMILY_ALPHA:g} for all together): " + "; ".join(
                        f"{c.signal} fails {', '.join(f)} (Ljung-Box p = {c.ljung_box_p:.2g} over the "
                        f"AR({len(c.ar)})-whitened residual, input correlation p = {c.cross_p:.2g}"
                        + (f"; holdout: the first {1 - holdout:.0%} of the log gives estimates that differ from "
                           f"the whole log's by up to {math.sqrt(hold['stat']):.3g} standard errors of the difference "
                           f"(p = {hold['p']:.2g} over {hold['dof']} parameters), "
                           f"predicting the rest with {hold['signals'][c.signal]['rms_ratio']:.3g} x the fit's "
                           "residual RMS" if "holdout" in f else "") + ")"
                        for c, f in bad)
                    + "; the intervals assume the model is right, so they are not to be trusted: "
                    "check sensor offsets and gains (--nuisance), the geometry and the model")
    omitted: dict = {}
    if checks and not noiseless:
        omitted = omitted_cog(prob, theta, p_hat, U, S, Vt, rank, d, stderr)
        if omitted.get("failed"):
            if "model_error" not in codes:
                codes.append("model_error")
            worst = max(omitted["shift_se"], key=lambda n_: abs(omitted["shift_se"][n_]))
            messages.append(
                f"model_error: the paper model leaves out the centre-of-gravity terms of m*l_T = "
                f"{omitted['m_l_T']:.4g} kg m (m = {p_hat.m:.4g} kg, l_T = {p_hat.l_T:.4g} m in the parameters); on "
                "this log they move " + ", ".join(
                    f"{n_} by {z:+.3g}" for n_, z in omitted["shift_se"].items() if abs(z) > MAX_BIAS_SE)
                + f" standard errors (allowed {MAX_BIAS_SE:.3g}, where a 95 % interval still covers the truth "
                f"{MIN_COVERAGE:.0%} of the time; at {abs(omitted['shift_se'][worst]):.3g} it covers "
                f"{coverage_at_bias(abs(omitted['shift_se'][worst])):.1%}). The residual cannot show it: the part "
                f"of it no parameter absorbs is {math.sqrt(omitted['noncentrality']):.3g} noise standard "
                f"deviations over the whole log, which the most powerful test at level {FAMILY_ALPHA:g} detects "
                f"with probability {omitted['detect_power']:.2g}. Fit with --model rigid (or set l_T = 0 if "
                "the centre of gravity is on the wheel axle)")
    nuis_est = {n: float(est[prob.n_phys + j]) for j, n in enumerate(nz)}
    keep = np.arange(prob.n_phys)
    return FitResult(
        model=model, free=free, start=start, params=p_hat, stderr={n: stderr[n] for n in free},
        interval95={n: interval[n] for n in free},
        correlation=corr[np.ix_(keep, keep)], sigma=dict(zip(SIGNALS, map(float, prob.sigma))),
        residual_rms=dict(zip(SIGNALS, map(float, rms))), singular_values=S, condition_number=cond,
        identified=tuple(identified), unidentified=tuple(unidentified),
        status="+".join(codes) if codes else "ok", messages=tuple(messages), n_residuals=N,
        nfev=prob.nfev, reweights=reweights, fitted=Y, nuisance=nz, nuisance_estimates=nuis_est,
        nuisance_stderr={n: stderr[n] for n in nz}, nuisance_interval95={n: interval[n] for n in nz},
        checks=sig_checks, holdout=hold, noiseless=noiseless, covariance=cov_nan, omitted=omitted,
        noise_ar=tuple(tuple(map(float, a)) for a in prob.ar), variance_factor=s2)


def _holdout(log: LogData, prob: FitProblem, theta: np.ndarray, cov: np.ndarray, free, model: str, nuisance,
             frac: float, alpha: float) -> dict:
    """Fit the first 1 - frac of the log (warm start at the estimate), predict the rest.

    Per signal, ``fit_percent`` = 100 (1 - |y - y_model| / |y - mean y|) over the held-out part
    (NRMSE fit) and ``rms_ratio``, the prediction's residual RMS there over the full fit's on the
    same samples (the same noise enters both, coloured or not). The test: for a right model the
    part's estimate differs from the full log's by a vector whose covariance is the difference of
    the two covariances (the full fit contains the part): each parameter's d_j^2 / (C_part - C_full)_jj
    is chi^2(1); ``stat`` is the largest, ``p`` its Bonferroni p-value over the ``dof`` parameters (the
    full matrix difference is too noisy in its small directions to invert). A model that fits the first
    part with other parameters than the whole fails it (``failed``: p < alpha).
    """
    n = log.t.size
    k = int(round(n * (1.0 - frac)))
    if k < 10 or n - k < 10:
        return {}
    sub = LogData(log.t[:k], log.u[:k], log.y[:k], log.source)
    try:
        part = fit(sub, prob.params(theta), free, model, nuisance=nuisance, holdout=0.0, checks=False,
                   max_reweights=3)
    except (FitFailed, RuntimeError):
        return {}
    est_p = np.concatenate([[getattr(part.params, n_) for n_ in free],
                            [part.nuisance_estimates[n_] for n_ in prob.nuisance]])
    th = est_p / prob.scale
    e = prob.sims([th])[0][k:] - log.y[k:]
    full = prob.signals_at(theta)[k:] - log.y[k:]
    sig: dict[str, dict[str, float | None]] = {}
    for j, s in enumerate(SIGNALS):
        ref = float(np.sqrt(np.mean(full[:, j] ** 2)))
        yt = log.y[k:, j] - log.y[k:, j].mean()
        nrm = float(np.linalg.norm(yt))
        sig[s] = {"fit_percent": float(100.0 * (1.0 - np.linalg.norm(e[:, j]) / nrm)) if nrm > 0 else None,
                  "rms_ratio": float(np.sqrt(np.mean(e[:, j] ** 2)) / ref) if ref > 0 else None}
    out: dict = {"signals": sig, "fraction": frac}
    D = part.covariance - cov if part.covariance is not None else None
    if D is None or not np.all(np.isfinite(D)):
        return out                                # not identified: no test of the estimates
    d = est_p - theta * prob.scale
    var = np.diag(D)
    use = var > 1e-12 * np.maximum(np.abs(np.diag(cov)), 1e-300)
    if not use.any():
        return out
    z2 = d[use] ** 2 / var[use]
    stat = float(z2.max())
    dof = int(use.sum())
    # the largest of the per-parameter chi^2(1) statistics, Bonferroni over the parameters
    p = float(min(1.0, dof * stats.chi2.sf(stat, 1)))
    out.update(stat=stat, dof=dof, p=p, failed=bool(p < alpha))
    return out


def _range_text(name: str) -> str:
    return describe_range(next(f for f in fields(Params) if f.name == name))


def _combination(free, w: np.ndarray, est: np.ndarray, cov_rel: np.ndarray) -> Combination:
    """prod p^w with its value and the standard error of its logarithm."""
    if np.all(est[w != 0] > 0):
        value = float(np.prod(est[w != 0] ** w[w != 0]))
    else:
        value = None
    var = float(w @ cov_rel @ w)
    return Combination({free[j]: float(w[j]) for j in range(len(free)) if w[j] != 0}, value,
                       math.sqrt(max(var, 0.0)))


__all__ = ["SIGNALS", "FIT_MODELS", "RANK_TOL", "NOT_IN_MODEL", "IdentifyError", "LogData", "Combination",
           "FitResult", "FitFailed", "MAX_BIAS_SE", "MIN_COVERAGE", "check_free", "check_nuisance", "NUISANCE_KINDS", "HOLDOUT", "fit", "fisher_information", "FitProblem",
           "Z95", "COV_STEP"]


