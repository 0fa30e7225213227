"""Intervals beyond the covariance: profile likelihood and a moving-block bootstrap of a fit.

:func:`analytic.identify.fit` gives 95 % intervals from the linearised covariance
s^2 (J^T J)^-1. Two checks of it that do not linearise, both with the fit's own
noise model held fixed (its weights 1/sigma and AR whitening, so every refit
minimises the same criterion):

* **Profile likelihood**: each free parameter fixed at :data:`PROFILE_POINTS` (>= 11)
  values across +-:data:`PROFILE_SPAN` standard errors, the others refitted (warm start
  at the estimate); the deviance D = (SSR - SSR_min) / s^2, and the interval where
  D <= chi^2_1(0.95) = 3.84, its ends interpolated linearly between grid points. For a
  model linear in the parameter it equals the covariance interval exactly.
* **Moving-block bootstrap**: the residual, centred per signal, resampled in circular blocks (all six
  signals with the same blocks, so their cross-correlation stays) added to the fitted
  signals, refitted :data:`BOOTSTRAP_REFITS` (>= 100) times from the estimate; the
  interval is the 2.5-97.5 % percentiles. The block length is
  max(n^(1/3), 3 x the residuals' correlation length), the correlation length being the
  first lag at which the largest autocorrelation over the signals drops below 1/e, so a
  block holds the noise's memory.

Where the widths of the three intervals differ by more than :data:`DISAGREE_FACTOR`
the report says so. The factor's budget: a 2.5 % percentile of 100 draws has a
standard error of sqrt(0.025 * 0.975 / 100) / phi(1.96) = 0.27 standard deviations, so
a bootstrap width carries ~10 % relative noise; 1.5 is five of those, and a profile of
a linear model equals the covariance interval to the grid's interpolation error
(< 1 % at 11 points over +-3 standard errors).

The refits run in ``workers`` processes (one per core), each with one BLAS thread.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from .identify import FitFailed, FitProblem, FitResult, IdentifyError, LogData, check_nuisance
from .params import Params

__all__ = ["PROFILE_POINTS", "PROFILE_SPAN", "BOOTSTRAP_REFITS", "DISAGREE_FACTOR", "Uncertainty",
           "block_length", "uncertainty"]

#: Grid points of each profile (a question of resolution: 11 over +-3 standard errors is 0.6 apart).
PROFILE_POINTS = 11
#: Half-width of a profile's grid [standard errors]: the 95 % level is at 1.96 for a linear model.
PROFILE_SPAN = 3.0
#: Bootstrap refits by default (at least 100).
BOOTSTRAP_REFITS = 100
#: Intervals whose widths differ by more than this factor are reported as disagreeing (module budget).
DISAGREE_FACTOR = 1.5
_CHI2_95 = float(stats.chi2.ppf(0.95, 1))


@dataclass(frozen=True)
class Uncertainty:
    """The three kinds of 95 % interval of a fit, side by side.

    Attributes:
        free: the free parameter names.
        covariance: {name: (low, high)} from the fit (None: not identified alone).
        profile: {name: (low, high)}; an end is None where the deviance stays below 3.84 on the grid.
        profile_grid: {name: ((n,) values [SI], (n,) deviance)}.
        bootstrap: {name: (low, high)}, percentiles 2.5 and 97.5 of the refits.
        bootstrap_estimates: (B, p) the refits' estimates [SI].
        block: the bootstrap's block length [samples].
        disagree: {name: width ratio max / min} for the parameters whose intervals disagree.
        messages: one sentence per disagreement.
        refits: how many refits were made.
        seconds: the wall time [s].
        points: profile points per parameter.
        factor: :data:`DISAGREE_FACTOR`.
    """

    free: tuple[str, ...]
    covariance: dict
    profile: dict
    profile_grid: dict
    bootstrap: dict
    bootstrap_estimates: np.ndarray
    block: int
    disagree: dict
    messages: tuple[str, ...]
    refits: int
    seconds: float
    points: int = PROFILE_POINTS
    factor: float = DISAGREE_FACTOR

    def as_dict(self) -> dict:
        """Strict-JSON content (uncertainty.json)."""
        def pair(v):
            return None if v is None else [None if x is None else float(x) for x in v]

        return {"free": list(self.free), "block_length": self.block, "refits": self.refits,
                "seconds": self.seconds, "disagree_factor": self.factor,
                "intervals95": {n: {"covariance": pair(self.covariance[n]), "profile": pair(self.profile[n]),
                                    "bootstrap": pair(self.bootstrap[n])} for n in self.free},
                "profile_grid": {n: {"values": [float(x) for x in v], "deviance": [float(x) for x in d]}
                                 for n, (v, d) in self.profile_grid.items()},
                "disagree": self.disagree, "messages": list(self.messages)}


def block_length(resid: np.ndarray) -> int:
    """The bootstrap's block length [samples] for a residual (n, k) (see the module docstring).

    Args:
        resid: (n, k) the residual, time-first, one column per signal.

    Returns:
        The block length [samples]: at least n^(1/3) and three correlation lengths, at most n / 2.
    """
    n = resid.shape[0]
    x = resid - resid.mean(axis=0)
    den = np.sum(x * x, axis=0)
    den = np.where(den > 0, den, 1.0)
    corr_len = 1
    for lag in range(1, n // 4):
        rho = np.max(np.sum(x[lag:] * x[:-lag], axis=0) / den)
        if rho < 1.0 / math.e:
            corr_len = lag
            break
    else:
        corr_len = n // 4
    return int(min(max(math.ceil(n ** (1 / 3)), 3 * corr_len), n // 2))


def _problem(log: LogData, start: Params, free, model: str, nuisance, sigma, ar) -> FitProblem:
    prob = FitProblem(log, start, free, model, nuisance)
    prob.sigma = np.asarray(sigma, float)
    prob.ar = [np.asarray(a, float) for a in ar]
    return prob


def _refit(job: tuple) -> tuple[np.ndarray, float]:
    """One refit with the noise model fixed: (estimates of the free then nuisance parameters [SI], SSR)."""
    t, u, y, start, free, model, nuisance, sigma, ar, x0 = job
    prob = _problem(LogData(t, u, y), start, free, model, nuisance, sigma, ar)
    th0 = np.maximum(np.asarray(x0, float) / prob.scale, prob.lo + 1e-9)
    try:
        res = least_squares(prob.fun, th0, jac=lambda th: prob.jac(th), bounds=(prob.lo, np.inf), method="trf",
                            x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=40)
    except (FitFailed, RuntimeError):
        return np.full(len(x0), np.nan), math.nan
    return res.x * prob.scale, float(2.0 * res.cost)


def _one_blas_thread() -> None:
    """A worker's initialiser: one OpenBLAS thread (numpy's and scipy's own copies), where they are found.

    The matrices are 6 x 6 to 12 x 12 and the workers are the parallelism; OpenBLAS's threads on an
    oversubscribed machine made one 6 x 6 expm take 80 ms instead of ~0.02 ms and a refit 1.5 s instead
    of 0.16 s (measured with both cores oversubscribed). Linux only (/proc/self/maps); elsewhere a no-op.
    """
    import ctypes

    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split()[-1] for line in fh if "openblas" in line.lower() and "/" in line})
    except OSError:
        return
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in ("openblas_set_num_threads", "openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                    "scipy_openblas_set_num_threads64_"):
            f = getattr(lib, sym, None)
            if f is not None:
                f(1)


def _run(jobs: list, workers: int) -> list:
    if workers <= 1 or len(jobs) < 2:
        return [_refit(j) for j in jobs]
    with ProcessPoolExecutor(min(workers, len(jobs)), initializer=_one_blas_thread) as ex:
        return list(ex.map(_refit, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def uncertainty(log: LogData, res: FitResult, *, nuisance=(), refits: int = BOOTSTRAP_REFITS,
                points: int = PROFILE_POINTS, workers: int | None = None, seed: int = 0) -> Uncertainty:
    """Profile-likelihood and moving-block-bootstrap intervals of a fit, beside its covariance intervals.

    Args:
        log: the log the fit was made on.
        res: the fit (:func:`analytic.identify.fit` of ``log``), every free parameter identified.
        nuisance: the nuisance kinds the fit used.
        refits: bootstrap refits, >= 100.
        points: profile points per parameter, >= 11.
        workers: processes (default: the cores).
        seed: the bootstrap's random seed.

    Returns:
        The covariance, profile and bootstrap intervals, the profiles' grids and where they disagree.

    Raises:
        IdentifyError: too few refits or points, or a free parameter not identified alone.
    """
    import time

    t0 = time.perf_counter()
    if not (isinstance(refits, int) and refits >= 100):
        raise IdentifyError(f"refits = {refits!r}: the bootstrap needs at least 100")
    if not (isinstance(points, int) and points >= 11):
        raise IdentifyError(f"points = {points!r}: a profile needs at least 11")
    free = res.free
    missing = [n for n in free if res.stderr[n] is None]
    if missing:
        raise IdentifyError(f"parameter(s) {', '.join(missing)} not identified alone (rank-deficient fit): "
                            "no interval of any kind; fix them or fit the identified combinations")
    nz = check_nuisance(nuisance)
    workers = workers or os.cpu_count() or 1
    est = np.array([res.estimates[n] for n in free] + [res.nuisance_estimates[n] for n in nz])
    base = (log.t, log.u)
    common = (res.model, nz, [res.sigma[s] for s in res.sigma], res.noise_ar)
    # the minimum with the noise model fixed (the fit's last weights were set after its last refit); the
    # deviance is over the covariance's own s^2
    x_hat, ssr_hat = _refit((*base, log.y, res.params, free, *common, est))
    s2 = res.variance_factor

    # profiles: parameter j fixed on a grid, the others (and the nuisance terms) refitted
    jobs, where = [], []
    for j, n in enumerate(free):
        se = res.stderr[n]
        grid = x_hat[j] + se * np.linspace(-PROFILE_SPAN, PROFILE_SPAN, points)
        others = [m for m in free if m != n]
        x0 = np.delete(x_hat, j)
        for v in grid:
            try:
                start = res.params.replace(**{n: float(v)}, **{m: float(x_hat[i]) for i, m in enumerate(free)
                                                               if m != n})
            except ValueError:
                continue                                    # off the parameter's range
            jobs.append((*base, log.y, start, others, *common, x0))
            where.append((n, float(v)))
    # bootstrap: circular blocks of the residual on the fitted signals
    fitted_prob = _problem(log, res.params, free, res.model, nz, common[2], common[3])
    Y = fitted_prob.sims([x_hat / fitted_prob.scale])[0]
    # centred per signal, as residual bootstraps are: a resampled residual keeps the mean but not the
    # orthogonality to the Jacobian that the fit gave the original, so an uncentred mean would shift
    # every refit the same way
    resid = log.y - Y
    resid = resid - resid.mean(axis=0)
    b = block_length(resid)
    n_s = log.t.size
    rng = np.random.default_rng(seed)
    for _ in range(refits):
        starts = rng.integers(0, n_s, size=math.ceil(n_s / b))
        idx = ((starts[:, None] + np.arange(b)[None, :]) % n_s).reshape(-1)[:n_s]
        jobs.append((*base, Y + resid[idx], res.params, free, *common, x_hat))
    out = _run(jobs, workers)
    prof_out, boot_out = out[:len(where)], out[len(where):]

    profile, grid_out = {}, {}
    for n in free:
        pts = [(v, (ssr - ssr_hat) / s2) for (m, v), (_, ssr) in zip(where, prof_out) if m == n and math.isfinite(ssr)]
        vals = np.array([p[0] for p in pts])
        dev = np.array([p[1] for p in pts])
        grid_out[n] = (vals, dev)
        profile[n] = (_crossing(vals, dev, x_hat[free.index(n)], -1), _crossing(vals, dev, x_hat[free.index(n)], 1))
    B = np.array([x[:len(free)] for x, _ in boot_out])
    B = B[np.all(np.isfinite(B), axis=1)]
    boot = {n: (tuple(np.percentile(B[:, j], [2.5, 97.5])) if B.shape[0] >= 100 else None)
            for j, n in enumerate(free)}
    disagree, messages = {}, []
    for n in free:
        widths = {"covariance": res.interval95[n][1] - res.interval95[n][0]}
        if None not in profile[n]:
            widths["profile"] = profile[n][1] - profile[n][0]
        if boot[n] is not None:
            widths["bootstrap"] = boot[n][1] - boot[n][0]
        ratio = max(widths.values()) / max(min(widths.values()), 1e-300)
        if ratio > DISAGREE_FACTOR or len(widths) < 3:
            disagree[n] = float(ratio)
            messages.append(f"{n}: the 95 % intervals disagree: widths " + ", ".join(
                f"{k} {w:.3g}" for k, w in widths.items()) + (f" (ratio {ratio:.3g} > {DISAGREE_FACTOR:g})"
                if ratio > DISAGREE_FACTOR else "; the profile does not close on its grid")
                + ": the linearised interval is not to be trusted alone")
    return Uncertainty(free=free, covariance={n: res.interval95[n] for n in free}, profile=profile,
                       profile_grid=grid_out, bootstrap=boot, bootstrap_estimates=B, block=b, disagree=disagree,
                       messages=tuple(messages), refits=len(jobs) + 1, seconds=time.perf_counter() - t0,
                       points=points)


def _crossing(vals: np.ndarray, dev: np.ndarray, centre: float, side: int) -> float | None:
    """Where the deviance first reaches 3.84 going from the estimate to one side (linear interpolation)."""
    order = np.argsort(vals)
    v, d = vals[order], dev[order]
    sel = (v >= centre) if side > 0 else (v <= centre)
    v, d = v[sel], d[sel]
    if side < 0:
        v, d = v[::-1], d[::-1]
    prev_v, prev_d = centre, 0.0
    for vi, di in zip(v, d):
        if di >= _CHI2_95:
            return float(prev_v + (vi - prev_v) * (_CHI2_95 - prev_d) / max(di - prev_d, 1e-300))
        prev_v, prev_d = vi, di
    return None
