"""Residual checks of a fit that look below the noise: whitening, Ljung-Box, input cross-correlation.

A fit's covariance is honest only if the residual is noise independent of the
inputs. Coloured noise (a sensor filter, AR(1) drift) is allowed: it widens the
intervals but does not bias the estimate. Model error (a sensor offset the
model has no term for, a wrong geometry, the paper model on a MuJoCo log) is
not: it is a deterministic function of the inputs, and it can hide below the
noise, where the residual's lag-1 autocorrelation does not see it.

Per signal, the residual is whitened by an autoregressive model AR(p) fitted to
it (order by BIC, p <= :data:`AR_MAX`), so coloured noise alone leaves white
innovations; then

* **Ljung-Box** over :data:`LB_LAGS` lags of the innovations (an AR(p) cannot
  mimic a correlation that stays flat over many lags, which is what a slowly
  varying misfit gives): Q ~ chi^2(LB_LAGS - p) for noise;
* **input cross-correlation**: the innovations regressed on a constant and on
  the inputs u_L, u_P at lags :data:`XC_LAGS` samples, each filtered by the same
  AR filter (so the regression sees what the noise model cannot explain); n R^2 ~
  chi^2(rank) for noise. An offset shows in the constant, a misfitted gain or
  time constant at the lags after the input's edges.

The family of 6 signals x 2 tests is held to a false-alarm probability of
:data:`FAMILY_ALPHA` (Bonferroni). A fit's own projection makes the residual
slightly smaller than the noise along the Jacobian's columns, so both tests are
conservative for a correct model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["AR_MAX", "LB_LAGS", "XC_LAGS", "FAMILY_ALPHA", "NOISELESS", "ar_fit", "whiten", "ljung_box",
           "input_cross_test", "SignalCheck", "check_signals"]

#: Highest AR order tried for the noise model of a residual.
AR_MAX = 8
#: Lags of the Ljung-Box statistic (many: a misfit that varies slowly correlates the residual far out).
LB_LAGS = 40
#: Lags [samples] of the inputs in the cross-correlation regression (0, then doubling).
XC_LAGS: tuple[int, ...] = (0, 1, 2, 4, 8, 16, 32, 64)
#: False-alarm probability of all checks of one fit together, for noise and a correct model.
FAMILY_ALPHA = 1e-3
#: A residual RMS below this fraction of the signal's peak is no sensor's noise: 16-bit quantisation
#: of the full range alone gives 2^-16 / sqrt(12) = 4.4e-6.
NOISELESS = 1e-6


def ar_fit(x: np.ndarray, pmax: int = AR_MAX) -> np.ndarray:
    """AR coefficients a (p,) of x_t = sum_k a_k x_{t-k} + e_t, order 0..pmax by BIC (Yule-Walker, Levinson).

    Args:
        x: (n,) a residual, mean removed or not (the mean is removed here).
        pmax: highest order tried.

    Returns:
        (p,) coefficients; empty for white noise.
    """
    x = np.asarray(x, float) - np.mean(x)
    n = x.size
    pmax = int(min(pmax, max(n // 10, 0)))
    r = np.array([x[: n - k] @ x[k:] for k in range(pmax + 1)]) / n
    if not r[0] > 0:
        return np.zeros(0)
    best, best_bic = np.zeros(0), n * math.log(r[0])
    a = np.zeros(0)
    err = r[0]
    for p in range(1, pmax + 1):
        k = (r[p] - a @ r[1:p][::-1]) / err if p > 1 else r[1] / err
        a = np.concatenate([a - k * a[::-1], [k]])
        err *= 1.0 - k * k
        if not err > 0:
            break
        bic = n * math.log(err) + p * math.log(n)
        if bic < best_bic:
            best, best_bic = a.copy(), bic
    return best


def whiten(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Innovations e_t = x_t - sum_k a_k x_{t-k} for t >= p (x: (n,) or (n, m) filtered column by column).

    Args:
        x: (n,) or (n, m) the series, time-first.
        a: (p,) the AR coefficients a_1 .. a_p.

    Returns:
        (n - p,) or (n - p, m) the innovations.
    """
    x = np.asarray(x, float)
    p = a.size
    e = x[p:].copy()
    for k in range(1, p + 1):
        e -= a[k - 1] * x[p - k: x.shape[0] - k]
    return e


def ljung_box(e: np.ndarray, lags: int = LB_LAGS, dof_used: int = 0) -> tuple[float, float]:
    """Ljung-Box Q over ``lags`` lags and its p-value, chi^2 with lags - dof_used degrees of freedom.

    Args:
        e: (n,) the innovations (their mean is removed here).
        lags: the number of autocorrelation lags (at most n - 1 are used).
        dof_used: degrees of freedom the model took (the AR order); at least one is left.

    Returns:
        (Q, p-value); (0.0, 1.0) for a series with no variance.
    """
    e = np.asarray(e, float) - np.mean(e)
    n = e.size
    lags = int(min(lags, n - 1))
    den = e @ e
    if not den > 0:
        return 0.0, 1.0
    rho = np.array([e[: n - k] @ e[k:] for k in range(1, lags + 1)]) / den
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    return q, float(stats.chi2.sf(q, max(lags - dof_used, 1)))


def input_cross_test(e: np.ndarray, u: np.ndarray, a: np.ndarray, lags=XC_LAGS) -> tuple[float, float, int]:
    """n R^2 of the innovations on a constant and the AR-filtered inputs at ``lags``; its p-value and dof.

    Args:
        e: (n - p,) innovations (the output of :func:`whiten` with ``a``).
        u: (n, m) inputs.
        a: (p,) the AR filter.
        lags: the input lags [samples]; those at or beyond a quarter of the series are dropped.

    Returns:
        (statistic, p-value of chi^2 with rank degrees of freedom, rank of the regressors);
        (0.0, 1.0, rank) when the innovations are all zero.
    """
    uf = whiten(u, a)                                # (n - p, m)
    n = e.size
    lags = [k for k in lags if k < n // 4]
    cols = [np.ones(n)]
    for k in lags:
        sh = np.zeros_like(uf)
        sh[k:] = uf[: n - k]
        cols += [sh[:, j] for j in range(uf.shape[1])]
    X = np.stack(cols, axis=1)
    X = X / np.maximum(np.linalg.norm(X, axis=0), 1e-300)
    U, S, _ = np.linalg.svd(X, full_matrices=False)
    rank = int(np.sum(S > 1e-8 * S[0]))
    proj = U[:, :rank].T @ e
    ee = float(e @ e)
    if not ee > 0:
        return 0.0, 1.0, rank
    stat = float(n * (proj @ proj) / ee)
    return stat, float(stats.chi2.sf(stat, rank)), rank


@dataclass(frozen=True)
class SignalCheck:
    """The residual checks of one signal.

    Attributes:
        signal: its name.
        ar: AR coefficients of its noise model (empty: white).
        ljung_box: Q over :data:`LB_LAGS` lags of the innovations.
        ljung_box_p: its p-value.
        cross: n R^2 of the innovations on the filtered inputs.
        cross_p: its p-value.
        cross_dof: its degrees of freedom.
        rel_rms: residual RMS / the signal's peak.
    """

    signal: str
    ar: tuple[float, ...]
    ljung_box: float
    ljung_box_p: float
    cross: float
    cross_p: float
    cross_dof: int
    rel_rms: float

    def failed(self, alpha: float) -> list[str]:
        """The tests this signal fails at per-test level ``alpha``: ``ljung-box``, ``input-correlation``."""
        out = []
        if self.ljung_box_p < alpha:
            out.append("ljung-box")
        if self.cross_p < alpha:
            out.append("input-correlation")
        return out


def check_signals(res: np.ndarray, u: np.ndarray, names, peak: np.ndarray) -> list[SignalCheck]:
    """The checks of every column of a residual.

    Args:
        res: (n, k) model - log (any scale per column).
        u: (n, m) the inputs.
        names: k signal names.
        peak: (k,) each signal's peak |value| in the log (for rel_rms).

    Returns:
        One check per column, in order: its AR noise model, Ljung-Box and input cross test, rel_rms.
    """
    out = []
    for j, name in enumerate(names):
        x = res[:, j]
        a = ar_fit(x)
        e = whiten(x - np.mean(x), a) if a.size else x - 0.0
        # the mean belongs to the cross test (its constant column), so Ljung-Box sees e minus its mean
        e_raw = whiten(x, a)
        q, qp = ljung_box(e, dof_used=a.size)
        c, cp, dof = input_cross_test(e_raw, u, a)
        rms = float(np.sqrt(np.mean(x**2)))
        out.append(SignalCheck(name, tuple(map(float, a)), q, qp, c, cp, dof,
                               rms / peak[j] if peak[j] > 0 else (0.0 if rms == 0 else math.inf)))
    return out
