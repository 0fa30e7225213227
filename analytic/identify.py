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

Error budget of the rank decision: the Jacobian for the covariance is a central
difference with relative step 1e-4, so its columns carry a truncation error
~(1e-4)^2 = 1e-8 of their size, and roundoff of the exact (paper) or 1e-12
tolerance (rigid) model over the step, <= 1e-12 / 1e-4 = 1e-8. A structurally
unidentified direction thus shows up at s / s_max ~ 1e-8 (measured: r, p_G give
~1e-10, tests/test_identify.py); RANK_TOL = 1e-6 leaves a factor 100 to that and
still flags a direction 1e6 times weaker than the best one, which a log with
noise at 1 % of each signal's peak could only pin to ~1e4 times its noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.signal import lfilter

from scipy import stats

from .fitmodels import FIT_MODELS, SIGNALS, signals
from .residuals import FAMILY_ALPHA, NOISELESS, SignalCheck, ar_fit, check_signals
from .params import ParameterError, Params, names

#: Singular values below RANK_TOL * s_max count as zero (see the module's error budget).
RANK_TOL = 1e-6
#: Relative step of the finite differences: forward during the iterations, central for the covariance.
FD_STEP = 1e-6
COV_STEP = 1e-4
#: Parameters that cannot be free: they do not enter either analytic model.
NOT_IN_MODEL: dict[str, str] = {
    "g": "gravity only loads the MuJoCo contacts; the planar analytic models have no g",
    "mu": "wheel-ground friction exists only in MuJoCo; the analytic models roll without slip",
    "l_K": "the caster position only places the caster contact; it enters no equation of motion",
    "rotor_mass": "a parameter of the MuJoCo robot of real parts (--physics real) only",
    "rotor_radius": "a parameter of the MuJoCo robot of real parts (--physics real) only",
    "T_s": "the controller's sample period: no open-loop log depends on it",
    "gear_sense": "a parameter of the MuJoCo robot of real parts (--physics real) only",
    "h_T": "the CoG height enters the contact loads (analytic.limits), not the planar motion the models fit",
    "k_wheel": "a parameter of the contact law of the robot of real parts (--physics real) only",
    "c_wheel": "a parameter of the contact law of the robot of real parts (--physics real) only",
    "k_caster": "a parameter of the contact law of the robot of real parts (--physics real) only",
    "c_caster": "a parameter of the contact law of the robot of real parts (--physics real) only",
    "mu_caster": "a parameter of the contact law of the robot of real parts (--physics real) only",
}
#: z for a two-sided 95 % interval (the residual count is ~1e4, so the t quantile equals it to 1e-4).
Z95 = 1.959963984540054


def _coverage_at_bias(b: float) -> float:
    """Coverage of a +-Z95 standard-error interval whose centre is b standard errors off the truth."""
    return float(stats.norm.cdf(Z95 - b) - stats.norm.cdf(-Z95 - b))


#: Coverage a 95 % interval must keep under a known model simplification (the low end of the 90-98 % band
#: the intervals are held to over replicates).
MIN_COVERAGE = 0.90
#: The largest shift of an estimate [standard errors] that keeps its 95 % interval's coverage at
#: MIN_COVERAGE: 0.652 (solved here, not written in). A paper-model fit whose omitted centre-of-gravity
#: terms move an estimate by more is ``model_error``.
MAX_BIAS_SE = float(brentq(lambda b: _coverage_at_bias(b) - MIN_COVERAGE, 0.0, Z95))


class IdentifyError(ValueError):
    """Bad input to a fit: unknown, duplicate or non-free parameter, bad log arrays."""


class FitFailed(RuntimeError):
    """The fit could not go on: an iterate left the parameters' valid region, or the model failed there."""


@dataclass(frozen=True)
class LogData:
    """A run to fit: uniform samples from rest.

    Attributes:
        t: (n,) sample times [s], uniform, t[0] = 0.
        u: (n, 2) inputs u_L, u_P [1]; sample k holds on [t_k, t_k+1).
        y: (n, 6) the logged :data:`SIGNALS` [A, A, rad/s, rad/s, m/s, rad/s].
        source: where it came from (for provenance).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).reshape(-1)
        u = np.asarray(self.u, dtype=float)
        y = np.asarray(self.y, dtype=float)
        n = t.size
        if n < 3:
            raise IdentifyError(f"log {self.source}: {n} sample(s); a fit needs at least 3")
        if u.shape != (n, 2) or y.shape != (n, len(SIGNALS)):
            raise IdentifyError(f"log {self.source}: u {u.shape} and y {y.shape} must be ({n}, 2) and "
                                f"({n}, {len(SIGNALS)}) for {n} samples")
        for name, arr in (("t", t), ("u", u), ("y", y)):
            bad = ~np.isfinite(arr)
            if bad.any():
                k = int(np.argwhere(bad)[0][0])
                raise IdentifyError(f"log {self.source}: {name} is not finite at sample {k}")
        dt = (t[-1] - t[0]) / (n - 1)
        if not dt > 0:
            raise IdentifyError(f"log {self.source}: times must increase (t = {t[0]!r} .. {t[-1]!r} s)")
        # MCAP stores integer nanoseconds: 0.5 ns off a 1 ms grid is 5e-7 of a step
        dev = np.abs(t - t[0] - np.arange(n) * dt)
        if dev.max() > 1e-3 * dt:
            k = int(np.argmax(dev))
            raise IdentifyError(f"log {self.source}: samples are not uniform: t[{k}] = {t[k]!r} s is "
                                f"{dev[k]:.3g} s off the grid of step {dt:.6g} s (allowed 1e-3 of a step)")
        object.__setattr__(self, "t", t - t[0])
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.t[-1] / (self.t.size - 1))

    @classmethod
    def from_trajectory(cls, tr, source: str = "") -> "LogData":
        """From an :class:`analytic.Trajectory` (or anything indexable by column name)."""
        return cls(tr["t"], np.stack([tr["u_L"], tr["u_P"]], axis=1), np.stack([tr[s] for s in SIGNALS], axis=1),
                   source)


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
            residual test's chance to see them (``detect_power``); empty otherwise (:func:`_omitted_cog`).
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


def check_free(free, model: str) -> tuple[str, ...]:
    """Validate the free parameter list; return it as a tuple.

    Raises:
        IdentifyError: empty, duplicate, unknown or not in the model; unknown model.
    """
    if model not in FIT_MODELS:
        raise IdentifyError(f"--model {model!r}: allowed {', '.join(FIT_MODELS)}")
    free = tuple(n.strip() for n in free)
    if not free or any(not n for n in free):
        raise IdentifyError(f"--free {','.join(free)!r}: give one or more parameter names separated by commas, "
                            f"e.g. --free R,L,K; known: {', '.join(names())}")
    dup = sorted({n for n in free if free.count(n) > 1})
    if dup:
        raise IdentifyError(f"--free: parameter(s) {', '.join(dup)} given more than once")
    unknown = [n for n in free if n not in names()]
    if unknown:
        raise IdentifyError(f"--free: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(names())}")
    for n in free:
        if n in NOT_IN_MODEL:
            raise IdentifyError(f"--free: parameter {n} cannot be free: {NOT_IN_MODEL[n]}; free-able: "
                                f"{', '.join(x for x in names() if x not in NOT_IN_MODEL)}")
    return free


def _ranges(free) -> list[str]:
    meta = {f.name: f.metadata["range"] for f in fields(Params)}
    return [meta[n] for n in free]


def _scales(start: Params, free) -> np.ndarray:
    """One unit of the fit's variable per parameter: its start value, or the paper's value if that is 0."""
    default = Params()
    out = []
    for n in free:
        v = abs(getattr(start, n))
        out.append(v if v > 0 else (abs(getattr(default, n)) or 1.0))
    return np.array(out)


class FitProblem:
    """The residual and its Jacobian over theta = p / scale."""

    def __init__(self, log: LogData, start: Params, free, model: str, nuisance=()):
        self.log, self.start, self.free, self.model = log, start, tuple(free), model
        self.nuisance = tuple(nuisance)
        self.names = self.free + self.nuisance
        self.n_phys = len(self.free)
        peak = np.max(np.abs(log.y), axis=0)
        # a signal that never moves (omega_B of fig8) carries no information but its noise; drop none:
        # its residual is still a check, so it keeps a floor weight of its own noise.
        self.peak = peak
        # one unit of a nuisance variable: 1 % of the signal's peak (offset), a 1 % gain error
        # and of the transport delay: one sample
        nscale = [0.01 * (peak[SIGNALS.index(n[7:])] or 1.0) if n.startswith("offset_")
                  else log.dt if n == "delay" else 0.01 for n in self.nuisance]
        self.scale = np.concatenate([_scales(start, free), nscale])
        self.lo = np.array([0.0 if r in (">0", ">=0") else -np.inf for r in _ranges(free)]
                           + [0.0 if n == "delay" else -np.inf for n in self.nuisance])
        self._delay = self.n_phys + self.nuisance.index("delay") if "delay" in self.nuisance else -1
        self._off = np.array([SIGNALS.index(n[7:]) if n.startswith("offset_") else -1 for n in self.nuisance])
        self._gain = np.array([SIGNALS.index(n[5:]) if n.startswith("gain_") else -1 for n in self.nuisance])
        self.sigma = np.ones(len(SIGNALS))
        #: per signal, the AR coefficients of its noise model (empty: white), set by the fit
        self.ar: list[np.ndarray] = [np.zeros(0) for _ in SIGNALS]
        self.nfev = 0
        self.cache: tuple | None = None
        self.fused = model == "rigid"

    def params(self, theta: np.ndarray) -> Params:
        try:
            return self.start.replace(**{n: float(v) for n, v in zip(self.free, theta[:self.n_phys]
                                                                       * self.scale[:self.n_phys])})
        except ParameterError as e:
            # the bounds keep each parameter in its own range; this is a joint condition
            # (l_L + l_P > 0, or J and J_B both 0)
            raise FitFailed(f"the fit left the valid parameter region: {e}") from None

    def sensor(self, theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """The nuisance terms on model signals Y (n, 6): (1 + gain) Y + offset."""
        if not self.nuisance:
            return Y
        v = theta[self.n_phys:] * self.scale[self.n_phys:]
        g = np.ones(len(SIGNALS))
        b = np.zeros(len(SIGNALS))
        for j in range(len(v)):
            if self._gain[j] >= 0:
                g[self._gain[j]] += v[j]
            if self._off[j] >= 0:
                b[self._off[j]] += v[j]
        return Y * g + b

    def delay_of(self, theta: np.ndarray) -> float:
        """The transport delay [s] at theta (0 unless ``delay`` is a nuisance parameter)."""
        return max(float(theta[self._delay] * self.scale[self._delay]), 0.0) if self._delay >= 0 else 0.0

    def _sims(self, thetas: list[np.ndarray]) -> np.ndarray:
        # an offset or a gain changes no integration: simulate each distinct physical point (and delay,
        # which moves where the model is sampled) once, one batch per delay
        keys: dict[tuple[bytes, float], tuple[float, int]] = {}
        groups: dict[float, list[Params]] = {}
        for th in thetas:
            tau = self.delay_of(th)
            k = (th[:self.n_phys].tobytes(), tau)
            if k not in keys:
                g = groups.setdefault(tau, [])
                keys[k] = (tau, len(g))
                g.append(self.params(th))
        self.nfev += len(keys)
        Yp = {tau: signals(self.model, ps, self.log.dt, self.log.u, tau) for tau, ps in groups.items()}
        out = []
        for th in thetas:
            tau, i = keys[(th[:self.n_phys].tobytes(), self.delay_of(th))]
            out.append(self.sensor(th, Yp[tau][i]))
        return np.stack(out)

    def whiten(self, X: np.ndarray) -> np.ndarray:
        """X (n, 6, ...) filtered along time by each signal's noise model, e_t = x_t - sum_k a_k x_(t-k).

        Samples before the log count as 0: the run starts from rest, so the model part is exact there.
        """
        if not any(a.size for a in self.ar):
            return X
        X = np.array(X, dtype=float, copy=True)
        for s, a in enumerate(self.ar):
            if a.size:
                X[:, s] = lfilter(np.concatenate([[1.0], -a]), [1.0], X[:, s], axis=0)
        return X

    def weighted(self, Y: np.ndarray) -> np.ndarray:
        return (self.whiten(Y - self.log.y) / self.sigma).reshape(-1)

    def signals_at(self, theta: np.ndarray) -> np.ndarray:
        """(n, 6) model signals at theta (cached: least_squares asks for the same point twice)."""
        key = theta.tobytes()
        if self.cache is None or self.cache[0] != key:
            if self.fused:
                # the rigid model integrates the forward-difference points with the nominal one for
                # ~10 % more than the nominal alone, so compute the Jacobian least_squares will ask
                # for next (after an accepted step) in the same integration
                J, Y0 = self._jac(theta, FD_STEP, False)
                self.cache = (key, Y0, J)
            else:
                self.cache = (key, self._sims([theta])[0], None)
        return self.cache[1]

    def fun(self, theta: np.ndarray) -> np.ndarray:
        return self.weighted(self.signals_at(theta))

    def jac(self, theta: np.ndarray, step: float = FD_STEP, central: bool = False) -> np.ndarray:
        if (not central and step == FD_STEP and self.cache is not None and self.cache[2] is not None
                and self.cache[0] == theta.tobytes()):
            J = self.cache[2]
            if J.shape[0] == self.log.y.size:
                return self._weigh_jac(J)
        return self._weigh_jac(self._jac(theta, step, central)[0])

    def _weigh_jac(self, J: np.ndarray) -> np.ndarray:
        n, k = self.log.y.shape
        Jw = self.whiten(J.reshape(n, k, -1)) / self.sigma[None, :, None]
        return Jw.reshape(n * k, -1)

    def _jac(self, theta: np.ndarray, step: float, central: bool) -> tuple[np.ndarray, np.ndarray]:
        """(N, p) d signals / d theta (unweighted) and the signals at theta, by finite differences.

        Batched: one integration for the rigid model.

        ``central``: second order, (f(+h) - f(-h)) / 2h, or (-3 f(0) + 4 f(h) - f(2h)) / 2h where -h would
        leave the parameter's range (a parameter at its bound 0).
        """
        p = theta.size
        h = step * np.maximum(np.abs(theta), 1e-3)
        pts = [theta]
        plan = []
        for j in range(p):
            e = np.zeros(p)
            e[j] = h[j]
            if not central:
                plan.append(("fwd", len(pts)))
                pts.append(theta + e)
            elif theta[j] - h[j] > self.lo[j]:
                plan.append(("cen", len(pts)))
                pts += [theta + e, theta - e]
            else:
                plan.append(("one", len(pts)))
                pts += [theta + e, theta + 2 * e]
        Y = self._sims(pts)
        J = np.empty((Y.shape[1] * Y.shape[2], p))
        for j, (kind, k) in enumerate(plan):
            if kind == "fwd":
                d = (Y[k] - Y[0]) / h[j]
            elif kind == "cen":
                d = (Y[k] - Y[k + 1]) / (2 * h[j])
            else:
                d = (-3 * Y[0] + 4 * Y[k] - Y[k + 1]) / (2 * h[j])
            J[:, j] = d.reshape(-1)
        return J, Y[0]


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


#: Kinds of sensor nuisance parameters a fit can add (``nuisance=``): per-signal offsets and gain
#: errors, and one transport delay between the inputs and all the signals.
NUISANCE_KINDS: tuple[str, ...] = ("offsets", "gains", "delay")
#: Fraction of the log kept back by the holdout check (fitted on the rest, predicted).
HOLDOUT = 0.3


def check_nuisance(kinds) -> tuple[str, ...]:
    """Nuisance parameter names for the kinds asked: ``offset_<signal>``, ``gain_<signal>``, ``delay``.

    Raises:
        IdentifyError: unknown or repeated kind.
    """
    kinds = tuple(k.strip() for k in kinds)
    bad = [k for k in kinds if k not in NUISANCE_KINDS]
    if bad or any(kinds.count(k) > 1 for k in kinds):
        raise IdentifyError(f"--nuisance {','.join(kinds)!r}: allowed a comma-separated subset of "
                            f"{', '.join(NUISANCE_KINDS)}, each once"
                            + (f" ({', '.join(repr(b) for b in bad)} unknown)" if bad else ""))
    out: list[str] = []
    for k in NUISANCE_KINDS:
        if k == "delay" and k in kinds:
            out.append("delay")
        elif k in kinds:
            out += [f"{k[:-1]}_{s}" for s in SIGNALS]
    return tuple(out)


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
    rng = _ranges(free)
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
            infl = _correlation_inflation(prob.whiten(raw) / prob.sigma)[0]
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
    infl, rho = _correlation_inflation(r.reshape(Y.shape))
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
        omitted = _omitted_cog(prob, theta, p_hat, U, S, Vt, rank, d, stderr)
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
                f"{_coverage_at_bias(abs(omitted['shift_se'][worst])):.1%}). The residual cannot show it: the part "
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


def _omitted_cog(prob: FitProblem, theta: np.ndarray, p_hat: Params, U: np.ndarray,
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

    Returns:
        {} for the rigid model or m l_T = 0; else ``m_l_T`` [kg m], ``shift`` {name: [SI]},
        ``shift_se`` {name: shift / stderr} (identified parameters only), ``max_bias_se``,
        ``noncentrality``, ``detect_power``, ``failed`` (a shift above :data:`MAX_BIAS_SE`).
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
    e = prob._sims([th])[0][k:] - log.y[k:]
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


def _correlation_inflation(r: np.ndarray) -> tuple[float, float]:
    """Variance factor (1 + rho) / (1 - rho) for residuals (n, k) with lag-1 autocorrelation rho.

    White noise gives |rho| ~ 1/sqrt(n); a residual made of model error (a noiseless log) gives
    rho ~ 1, and then the white-noise covariance would claim a precision the log does not have.
    The factor is the AR(1) variance of a mean (effective sample size n (1 - rho)/(1 + rho)),
    applied with the largest rho of any signal, and only when rho exceeds 4.5 / sqrt(n): white
    noise's rho has a standard deviation of 1 / sqrt(n), so six signals pass that by chance with
    probability 6 * 3.4e-6 = 2e-5, while model error gives rho > 0.9.
    """
    num = np.sum(r[1:] * r[:-1], axis=0)
    den = np.sum(r * r, axis=0)
    rho_s = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    rho = float(np.clip(np.max(rho_s), 0.0, 1.0 - 1e-12))
    if rho < 4.5 / math.sqrt(r.shape[0]):
        return 1.0, rho
    return (1.0 + rho) / (1.0 - rho), rho


def _range_text(name: str) -> str:
    from .params import describe_range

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


def fisher_information(log: LogData, p: Params, free, model: str = "paper",
                       noise: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fisher information of a log's inputs about ``free`` at ``p`` (no fit).

    Args:
        log: supplies the inputs and the grid (its y only sets the default noise).
        p: parameters where the sensitivities are taken.
        free: parameter names.
        model: ``paper`` | ``rigid``.
        noise: {signal: sigma [SI]}; default 1 % of each signal's peak in the model's own output.

    Returns:
        F (p, p) in relative units (d/d ln p), and the relative Cramer-Rao standard
        errors (p,) sqrt(diag F^-1) (inf where F is singular).
    """
    free = check_free(free, model)
    prob = FitProblem(log, p, free, model)
    theta = np.ones(len(free))
    Y0 = prob._sims([theta])[0]
    if noise is None:
        sig = np.maximum(1e-2 * np.max(np.abs(Y0), axis=0), 1e-300)
    else:
        sig = np.array([noise[s] for s in SIGNALS])
    prob.sigma = sig
    J = prob.jac(theta, step=COV_STEP, central=True)
    # theta = p / p0 at p0: d/d theta = d/d ln p
    F = J.T @ J
    w, V = np.linalg.eigh(F)
    good = w > RANK_TOL**2 * max(w.max(), 1e-300)
    inv = (V[:, good] / w[good]) @ V[:, good].T
    null = V[:, ~good]
    se = np.sqrt(np.maximum(np.diag(inv), 0.0))
    if null.size:
        se = np.where(np.any(np.abs(null) > 1e-6, axis=1), np.inf, se)
    return F, se


__all__ = ["SIGNALS", "FIT_MODELS", "RANK_TOL", "NOT_IN_MODEL", "IdentifyError", "LogData", "Combination",
           "FitResult", "FitFailed", "MAX_BIAS_SE", "MIN_COVERAGE", "check_free", "check_nuisance", "NUISANCE_KINDS", "HOLDOUT", "fit", "fisher_information", "FitProblem"]


