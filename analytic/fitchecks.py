"""What a fit's estimates are checked with beyond the residual tests: how far a known simplification (the
centre-of-gravity terms the paper model drops) moves them against their standard errors, the coverage an
interval keeps at such a shift, and the variance inflation of correlated residuals.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats
from scipy.optimize import brentq

from .fitmodels import signals
from .fitproblem import FitProblem
from .residuals import FAMILY_ALPHA
from .params import ParameterError, Params

__all__ = ["Z95", "coverage_at_bias", "MIN_COVERAGE", "MAX_BIAS_SE", "omitted_cog", "correlation_inflation"]


#: z for a two-sided 95 % interval (the residual count is ~1e4, so the t quantile equals it to 1e-4).
Z95 = 1.959963984540054


def coverage_at_bias(b: float) -> float:
    """Coverage of a +-Z95 standard-error interval whose centre is b standard errors off the truth.

    Args:
        b: the interval centre's offset from the truth, in standard errors [1].

    Returns:
        The probability [1] that the interval holds the truth (0.95 at b = 0).
    """
    return float(stats.norm.cdf(Z95 - b) - stats.norm.cdf(-Z95 - b))


#: Coverage a 95 % interval must keep under a known model simplification (the low end of the 90-98 % band
#: the intervals are held to over replicates).
MIN_COVERAGE = 0.90


#: The largest shift of an estimate [standard errors] that keeps its 95 % interval's coverage at
#: MIN_COVERAGE: 0.652 (solved here, not written in). A paper-model fit whose omitted centre-of-gravity
#: terms move an estimate by more is ``model_error``.
MAX_BIAS_SE = float(brentq(lambda b: coverage_at_bias(b) - MIN_COVERAGE, 0.0, Z95))


def omitted_cog(prob: FitProblem, theta: np.ndarray, p_hat: Params, U: np.ndarray,
                 S: np.ndarray, Vt: np.ndarray, rank: int, d: np.ndarray, stderr: dict) -> dict:
    """How far the centre-of-gravity terms the paper model drops move a paper-model estimate on this log.

    The paper model is the rigid one at l_T = 0 (analytic.rigid): with m l_T != 0 in the parameters it is
    a known simplification. If the log follows the rigid model, the paper fit's data carry, on top of
    the paper signals, the difference D = rigid - paper at the estimate; linearised, the estimate
    moves by J^+ D (J: the weighted Jacobian of the covariance, D weighted and whitened the same way),
    which here is compared with each standard error. What no parameter can absorb,
    lambda = |(I - J J^+) D|^2, is the noncentrality any residual test of the log has against this
    alternative: by Neyman-Pearson no test at level alpha detects it with probability above
    Phi(sqrt(lambda) - z_(1 - alpha)). The shift, not lambda, decides: a simplification the parameters
    absorb is invisible in the residual but still biases the intervals.

    Args:
        prob: the fit problem (log, model, noise model and weights).
        theta: the estimate in the fit's variables (p / scale).
        p_hat: the estimate as parameters.
        U, S, Vt: the thin SVD of the weighted Jacobian of the covariance, its columns scaled by ``d``.
        rank: the Jacobian's numerical rank (the singular values used).
        d: (p,) the columns' scales [SI] (the shift is J^+ D times them, in each parameter's unit).
        stderr: {name: standard error [SI]} of the estimate; a zero one gets no ``shift_se``.

    Returns:
        {} for the rigid model or m l_T = 0; else ``m_l_T`` [kg m], ``shift`` {name: [SI]},
        ``shift_se`` {name: shift / stderr} (identified parameters only), ``max_bias_se``,
        ``noncentrality``, ``detect_power``, ``failed`` (a shift above :data:`MAX_BIAS_SE`).
        When the rigid model cannot be integrated there: ``m_l_T``, ``error`` (why) and ``failed`` False.
    """
    mlt = p_hat.m * p_hat.l_T
    if prob.model != "paper" or mlt == 0:
        return {}
    # D from one batched integration of the rigid model with and without the CoG terms (l_T = 0 with J_T
    # set to keep J_B, so the mass matrix is the paper's): the two share every ODE step, so D holds the
    # dropped terms alone, not the ODE's 1e-12 tolerance against the paper model's exact ZOH (which, divided
    # by the noise of a signal that never moves, omega_B of a straight run, would be a huge false shift)
    try:
        Yr, Y0 = signals("rigid", [p_hat, p_hat.replace(l_T=0.0, J_T=p_hat.J_B)], prob.log.dt, prob.log.u,
                         prob.delay_of(theta))
    except (RuntimeError, ParameterError) as e:
        return {"m_l_T": mlt, "error": str(e), "failed": False}
    Dw = (prob.whiten(prob.sensor(theta, Yr) - prob.sensor(theta, Y0)) / prob.sigma).reshape(-1)
    coef = U[:, :rank].T @ Dw
    shift = (Vt[:rank].T @ (coef / S[:rank])) * d
    lam = max(float(Dw @ Dw - coef @ coef), 0.0)
    names_ = prob.names
    z = {n: float(shift[j] / stderr[n]) for j, n in enumerate(names_) if stderr[n]}
    power = float(stats.norm.cdf(math.sqrt(lam) - stats.norm.isf(FAMILY_ALPHA)))
    return {"m_l_T": mlt, "shift": {n: float(shift[j]) for j, n in enumerate(names_)}, "shift_se": z,
            "max_bias_se": MAX_BIAS_SE, "noncentrality": lam, "detect_power": power,
            "failed": bool(any(abs(v) > MAX_BIAS_SE for v in z.values()))}


def correlation_inflation(r: np.ndarray) -> tuple[float, float]:
    """Variance factor (1 + rho) / (1 - rho) for residuals (n, k) with lag-1 autocorrelation rho.

    White noise gives |rho| ~ 1/sqrt(n); a residual made of model error (a noiseless log) gives
    rho ~ 1, and then the white-noise covariance would claim a precision the log does not have.
    The factor is the AR(1) variance of a mean (effective sample size n (1 - rho)/(1 + rho)),
    applied with the largest rho of any signal, and only when rho exceeds 4.5 / sqrt(n): white
    noise's rho has a standard deviation of 1 / sqrt(n), so six signals pass that by chance with
    probability 6 * 3.4e-6 = 2e-5, while model error gives rho > 0.9.

    Args:
        r: (n, k) residuals, time-first, one column per signal.

    Returns:
        (factor, rho): the variance factor (1.0 below the threshold) and the largest lag-1
        autocorrelation, clipped to [0, 1).
    """
    num = np.sum(r[1:] * r[:-1], axis=0)
    den = np.sum(r * r, axis=0)
    rho_s = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    rho = float(np.clip(np.max(rho_s), 0.0, 1.0 - 1e-12))
    if rho < 4.5 / math.sqrt(r.shape[0]):
        return 1.0, rho
    return (1.0 + rho) / (1.0 - rho), rho
