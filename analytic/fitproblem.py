"""The problem a fit solves: the log, the free parameters and their ranges, the sensor nuisance terms, and
the weighted residual with its Jacobian over theta = p / scale; the Fisher information of a log's inputs.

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

from dataclasses import dataclass, fields

import numpy as np
from scipy.signal import lfilter

from .fitmodels import FIT_MODELS, SIGNALS, signals
from .params import ParameterError, Params, names

__all__ = ["SIGNALS", "FIT_MODELS", "RANK_TOL", "FD_STEP", "COV_STEP", "NOT_IN_MODEL", "IdentifyError", "FitFailed",
           "LogData", "check_free", "param_ranges", "FitProblem", "NUISANCE_KINDS", "check_nuisance",
           "fisher_information"]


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


def check_free(free, model: str) -> tuple[str, ...]:
    """Validate the free parameter list; return it as a tuple.

    Args:
        free: the names of the parameters to fit (an iterable of strings; surrounding blanks are dropped).
        model: the fit's model, one of ``FIT_MODELS``.

    Returns:
        The names, stripped, in the order given.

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


def param_ranges(free) -> list[str]:
    """The allowed range of each free parameter, as :class:`Params` states it (e.g. ``>0``).

    Args:
        free: the parameter names.

    Returns:
        One range string per name, in the same order.
    """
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
    """The residual and its Jacobian over theta = p / scale.

    Args:
        log: the run to fit.
        start: the parameters the fit starts from (and the values of those not fitted).
        free: the names of the physical parameters to fit.
        model: ``paper`` or ``rigid``.
        nuisance: nuisance parameter names (:func:`check_nuisance`) fitted beside them; default none.
    """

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
        self.lo = np.array([0.0 if r in (">0", ">=0") else -np.inf for r in param_ranges(free)]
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

    def sims(self, thetas: list[np.ndarray]) -> np.ndarray:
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
                self.cache = (key, self.sims([theta])[0], None)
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
        Y = self.sims(pts)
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


#: Kinds of sensor nuisance parameters a fit can add (``nuisance=``): per-signal offsets and gain
#: errors, and one transport delay between the inputs and all the signals.
NUISANCE_KINDS: tuple[str, ...] = ("offsets", "gains", "delay")


def check_nuisance(kinds) -> tuple[str, ...]:
    """Nuisance parameter names for the kinds asked: ``offset_<signal>``, ``gain_<signal>``, ``delay``.

    Args:
        kinds: a subset of :data:`NUISANCE_KINDS` (``offsets``, ``gains``, ``delay``), each at most once.

    Returns:
        The names, kinds in the order of :data:`NUISANCE_KINDS`, one per signal for offsets and gains.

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
    Y0 = prob.sims([theta])[0]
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
