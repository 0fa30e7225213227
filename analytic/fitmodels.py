"""Forward models for identification: the six fitted signals only, on a log's own grid.

:func:`analytic.simulate` also integrates the position and the contact points
and evaluates the inputs as functions of time; a fit calls the model ~100
times, so this module computes only what the residual needs, from the logged
input samples (piecewise constant: sample k holds on [t_k, t_k+1)):

* ``paper`` (linear, eqs. 16-18): exact zero-order hold. One matrix exponential
  per parameter set gives the one-step map z_k+1 = Phi z_k + Gamma u_k; each run
  of equal input samples is advanced by repeated squaring
  (:func:`analytic.solvers.uniform_sequence`). Exact up to roundoff.
* ``rigid`` (nonlinear, the CoG terms): DOP853 on the four states, restarted at
  every input change, with several parameter sets integrated as one batch so the
  finite-difference Jacobian shares one step sequence (its columns then differ
  only by the parameter change, not by different step choices) and one solver's
  Python overhead. Tolerances and the step cap as analytic.simulate (rtol = atol
  = 1e-12, steps <= 50 ms: dense-output error ~1e-9, measured there).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from .conventions import SIGNALS as _SIGNALS
from .linear import kinematic_rows, reduced_state_space
from .rigid import mass_matrix
from .solvers import uniform_sequence
from .params import Params


__all__ = ["SIGNALS", "FIT_MODELS", "input_runs", "paper_signals", "rigid_signals", "signals"]


#: The signals a fit compares, in this order (columns of the arrays returned here).
SIGNALS: tuple[str, ...] = _SIGNALS
FIT_MODELS: tuple[str, ...] = ("paper", "rigid")

_RTOL = 1e-12
_ATOL = 1e-12
_MAX_STEP = 0.05


def input_runs(u: np.ndarray) -> list[tuple[int, int]]:
    """(k0, k1) index pairs: samples k0 .. k1-1 share one input value; k1 is where the next starts.

    Args:
        u: (n, 2) logged inputs.

    Returns:
        The runs in time order, covering samples 0 .. n-1.
    """
    change = np.nonzero(np.any(np.diff(u, axis=0) != 0, axis=1))[0] + 1
    edges = np.concatenate([[0], change, [u.shape[0] - 1]]).astype(int)
    edges = np.unique(edges)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _output_matrix(p: Params) -> np.ndarray:
    """C (6, 4): SIGNALS = C (i_L, i_P, omega_L, omega_P)."""
    gv, gw = kinematic_rows(p)
    C = np.zeros((6, 4))
    C[:4] = np.eye(4)
    C[4, 2:4] = gv
    C[5, 2:4] = gw
    return C


def _delay_split(delay: float, dt: float) -> tuple[int, float]:
    """delay = (d + f) dt with integer d >= 0 and 0 <= f < 1 (f below 1e-12 counts as 0)."""
    if not (np.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay = {delay!r} s: a transport delay is finite and >= 0")
    q = delay / dt
    d = int(np.floor(q))
    f = q - d
    if f > 1 - 1e-12:
        d, f = d + 1, 0.0
    return d, (0.0 if f < 1e-12 else float(f))


def _zoh(ss, dt: float) -> tuple[np.ndarray, np.ndarray]:
    M = np.zeros((6, 6))
    M[:4, :4] = ss.A * dt
    M[:4, 4:] = ss.B * dt
    E = expm(M)
    return E[:4, :4], E[:4, 4:]


def paper_signals(p: Params, dt: float, u: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """The reduced model from rest, exact for inputs held between samples.

    Args:
        p: parameters.
        dt: sample interval [s].
        u: (n, 2) inputs u_L, u_P at t_k = k dt.
        delay: transport delay [s] between the inputs and the signals: the robot sees the input of
            sample k from t_k + delay on (at rest before). Exact for any delay, not only whole samples:
            the signals at t_k are the undelayed states at t_k - delay = t_j + s, j = k - d - 1,
            s = (1 - f) dt, advanced from the sample j by a second zero-order hold of length s.

    Returns:
        (n, 6) SIGNALS at the samples.
    """
    ss = reduced_state_space(p)
    Phi, Gam = _zoh(ss, dt)
    n = u.shape[0]
    X = np.empty((n, 4))
    z = np.zeros(4)
    X[0] = z
    for k0, k1 in input_runs(u):
        seq = uniform_sequence(Phi, Gam @ u[k0], z, k1 - k0)
        X[k0:k1 + 1] = seq
        z = seq[-1]
    d, f = _delay_split(delay, dt)
    if d or f:
        Xd = np.zeros_like(X)
        if f == 0.0:
            Xd[d:] = X[:n - d]
        elif n - d - 1 > 0:
            Phs, Gas = _zoh(ss, (1.0 - f) * dt)
            Xd[d + 1:] = X[:n - d - 1] @ Phs.T + u[:n - d - 1] @ Gas.T
        X = Xd
    return X @ _output_matrix(p).T


class _RigidBatch:
    """Right-hand side of the rigid-body model for nb parameter sets at once, state (nb * 4,).

    Written as one block-diagonal linear map plus the CoG terms, so a call is a
    handful of numpy operations whatever nb is (the ODE solver calls it ~3e4
    times per 80 s run):

        dx/dt = A x + B u + N_v (m l_T w_B^2) - N_w (m l_T v_B w_B)

    with A, B the linear part (the paper model with the rigid mass matrix),
    N_v = [0; M_q^-1 g_v], N_w = [0; M_q^-1 g_w].
    """

    def __init__(self, ps: list[Params]):
        nb = len(ps)
        self.nb = nb
        self.A = np.zeros((4 * nb, 4 * nb))
        self.B = np.zeros((4 * nb, 2))
        self.Gv = np.zeros((nb, 4 * nb))
        self.Gw = np.zeros((nb, 4 * nb))
        self.Nv = np.zeros((4 * nb, nb))
        self.Nw = np.zeros((4 * nb, nb))
        self.mlT = np.array([p.m * p.l_T for p in ps])
        for b, p in enumerate(ps):
            gv, gw = kinematic_rows(p)
            Mi = np.linalg.inv(mass_matrix(p))
            o = 4 * b
            A = np.zeros((4, 4))
            A[0, :] = [-(p.R + p.R_z), -p.R_z, -p.K, 0.0]
            A[1, :] = [-p.R_z, -(p.R + p.R_z), 0.0, -p.K]
            A[:2] /= p.L
            damp = p.k_r * np.eye(2) + p.k_v * np.outer(gv, gv) + p.k_omega * np.outer(gw, gw)
            A[2:, :2] = Mi * p.K
            A[2:, 2:] = -Mi @ damp
            self.A[o:o + 4, o:o + 4] = A
            self.B[o, 0] = self.B[o + 1, 1] = p.U_0 / p.L
            self.Gv[b, o + 2:o + 4] = gv
            self.Gw[b, o + 2:o + 4] = gw
            self.Nv[o + 2:o + 4, b] = Mi @ gv
            self.Nw[o + 2:o + 4, b] = Mi @ gw
        self.nonlinear = bool(np.any(self.mlT != 0))
        self.bu = np.zeros(4 * nb)

    def set_input(self, u: np.ndarray) -> None:
        self.bu = self.B @ u

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        out = self.A @ s + self.bu
        if self.nonlinear:
            v = self.Gv @ s
            w = self.Gw @ s
            c = self.mlT * w
            out += self.Nv @ (c * w) - self.Nw @ (c * v)
        return out


def rigid_signals(ps: list[Params], dt: float, u: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """The rigid-body model from rest for several parameter sets in one integration.

    Args:
        ps: nb parameter sets.
        dt: sample interval [s].
        u: (n, 2) inputs at t_k = k dt, each held until the next sample.
        delay: transport delay [s] (as :func:`paper_signals`): the signals at t_k are the undelayed
            states at t_k - delay, taken from the same integration (the ODE's t_eval), 0 before the start.

    Returns:
        (nb, n, 6) SIGNALS at the samples.
    """
    f = _RigidBatch(ps)
    n = u.shape[0]
    t = np.arange(n) * dt
    _delay_split(delay, dt)                                    # validates it
    te = t - delay                                             # where each sample looks into the run
    X = np.zeros((n, f.nb * 4))
    s = np.zeros(f.nb * 4)
    for k0, k1 in input_runs(u):
        f.set_input(u[k0])
        # the samples whose delayed time falls in (t_k0, t_k1], plus the run's end for the next start
        idx = np.nonzero((te > t[k0]) & (te <= t[k1]))[0] if delay else np.arange(k0 + 1, k1 + 1)
        ev = np.unique(np.concatenate([te[idx], [t[k1]]]))
        sol = solve_ivp(f, (t[k0], t[k1]), s, method="DOP853", rtol=_RTOL, atol=_ATOL, max_step=_MAX_STEP,
                        t_eval=ev)
        if not sol.success:
            raise RuntimeError(f"rigid model: ODE solver failed on [{t[k0]}, {t[k1]}] s: {sol.message}")
        X[idx] = sol.y.T[np.searchsorted(ev, te[idx])]
        s = sol.y[:, -1]
    X = X.reshape(n, f.nb, 4).transpose(1, 0, 2)            # (nb, n, 4)
    C = np.array([_output_matrix(p) for p in ps])           # (nb, 6, 4)
    return np.einsum("bnk,bsk->bns", X, C)


def signals(model: str, ps: list[Params], dt: float, u: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """(nb, n, 6) SIGNALS of ``model`` (``paper`` | ``rigid``) for every parameter set in ``ps``.

    ``delay`` [s]: transport delay from the inputs to the signals (:func:`paper_signals`).

    Args:
        model: ``paper`` or ``rigid``.
        ps: the nb parameter sets.
        dt: the log's sample period [s].
        u: (n, 2) the logged duties u_L, u_P [1], sample k held on [t_k, t_k+1).
        delay: the transport delay [s].

    Returns:
        (nb, n, 6) the model's signals [A, A, rad/s, rad/s, m/s, rad/s] on the log's grid.

    Raises:
        ValueError: an unknown model.
    """
    if model == "paper":
        return np.stack([paper_signals(p, dt, u, delay) for p in ps])
    if model == "rigid":
        return rigid_signals(ps, dt, u, delay)
    raise ValueError(f"model {model!r}: a fit uses one of {', '.join(FIT_MODELS)}")
