"""The integrator's share of an agreement budget: RK4's truncation error on the paper's model at a step dt.

MuJoCo's RK4 integrates the motors' currents (the plugin's activations) and the chassis together, with the
duties held over each step. Against a model integrated to 1e-12, its error has two parts with different
orders in dt:

* the soft contacts' residual (their time constant is 2 dt), first order: 2.2e-6 of i_L's peak on fig9 at
  dt = 1 ms, 4.4e-6 at 2 ms;
* RK4's own truncation error on the linear dynamics, fourth order: 3.9e-8 of i_L's peak on fig9 at 1 ms,
  but the electrical mode is fast (L / (R + 2 R_z) = 21 ms, h |lambda| = 0.48 at dt = 10 ms), so there it is
  5.93e-4, thirty times
  the contact part: MuJoCo measured 5.93e-4 (and i_P 1.71e-4 against 1.71e-4 computed here; at 5 ms,
  2.91e-5 and 8.82e-6, both equal to three digits).

This module computes the second part exactly for the paper's reduced model (16)-(18): the RK4 step of the
linear system x' = A x + B u with u held, Phi = sum_k (hA)^k / k! for k <= 4 and
Gamma = h sum_k (hA)^k / (k+1)! B for k <= 3, against its exact zero-order hold (one matrix exponential),
over the experiment's own inputs. The rigid model differs from it only by the centre-of-gravity terms,
which move its eigenvalues by parts in 1e3, so its truncation error is the same to that order.

:func:`richardson` measures the order in dt the other way round, from runs: it extrapolates runs at dt, dt/2
(and dt/4) to dt -> 0 against a reference, which separates an error first order in dt from one quadratic in it.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.linalg as sla

from .linear import reduced_state_space
from .params import Params
from .trajectory import Trajectory

__all__ = ["SIGNALS", "rk4_error", "richardson"]

#: the condition number of a step matrix's eigenvectors above which the modal recursion's rounding
#: (about 1e-16 times it) could reach the 1e-10 errors this module resolves: then the plain loop runs
_MODAL_COND = 1e5

#: the signals the error is given for, in the order of the comparison's table
SIGNALS = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")


def _first_order(lam: complex, w: np.ndarray, block: int = 64) -> np.ndarray:
    """y[k] = lam y[k-1] + w[k] from y[-1] = 0, for all k: (n,) complex.

    In blocks of ``block`` samples: within a block a product with the lower-triangular matrix of powers
    lam^(i-j), then one scalar recursion over the blocks' ends carries each block into the next. Every
    power has a non-negative exponent, so for |lam| <= 1 (the only step matrices this module runs) nothing
    grows; the rounding is a few ulp of the block's sum (about 1e-14 relative, against the 1e-10 errors
    resolved here). The same numbers as ``scipy.signal.lfilter`` to that rounding, without importing
    scipy.signal (and with it scipy.stats), which cost every ``diffbot compare`` 0.5 s at start."""
    n = len(w)
    nb = -(-n // block)
    wb = np.zeros(nb * block, dtype=complex)
    wb[:n] = w
    wb = wb.reshape(nb, block)
    pw = np.cumprod(np.full(block, lam, dtype=complex))                      # lam^1 .. lam^block
    p0 = np.concatenate([[1.0 + 0j], pw[:-1]])                               # lam^0 .. lam^(block-1)
    i = np.arange(block)
    T = np.where(i[:, None] >= i[None, :], p0[np.abs(i[:, None] - i[None, :])], 0)
    loc = wb @ T.T                                                           # (nb, block) from a zero start
    carry = np.empty(nb, dtype=complex)                                      # y at each block's end
    c = 0j
    lam_b = pw[-1]
    for b in range(nb):
        c = loc[b, -1] + lam_b * c
        carry[b] = c
    start = np.concatenate([[0j], carry[:-1]])                               # y before each block
    return (loc + start[:, None] * pw[None, :]).reshape(-1)[:n]


def _run(phi: np.ndarray, gam: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States after each step of x <- phi x + gam u[k] from x = 0: (n, n_states).

    Decoupled into the step matrix's modes, each a first-order recursion run in blocks
    (:func:`_first_order`; fig9 at 1 ms: 20,000 steps in a few ms, against 0.18 s for the loop)."""
    lam, vec = np.linalg.eig(phi)
    if np.linalg.cond(vec) < _MODAL_COND:
        w = np.linalg.solve(vec, (u @ gam.T).T.astype(complex))            # (n_states, n) modal inputs
        z = np.stack([_first_order(lk, wk) for lk, wk in zip(lam, w)])
        return (vec @ z).real.T
    x = np.zeros(phi.shape[0])
    out = np.empty((len(u), phi.shape[0]))
    for k in range(len(u)):
        x = phi @ x + gam @ u[k]
        out[k] = x
    return out


def rk4_error(p: Params, u_L, u_P, t_end: float, dt: float) -> dict[str, float]:
    """RK4's truncation error at step ``dt`` on the paper's reduced model, per signal: its largest excursion.

    Args:
        p: the run's parameters (its geometry applied).
        u_L, u_P: the inputs (duty; callables of t [s], held over each step as MuJoCo holds ``ctrl``).
        t_end: the run's length [s].
        dt: the step [s].

    Returns:
        ``{signal: max_t |x_rk4(t) - x(t)|}`` for :data:`SIGNALS`, in the signal's unit (A, rad/s, m/s):
        the caller divides by the scale its own comparison uses (a signal that is zero by symmetry, such as
        omega_B in fig8, has no peak of its own). ``inf`` for every signal where a mode of the model lies
        outside RK4's stability region at this dt (RK4 itself diverges there).
    """
    ss = reduced_state_space(p)
    # from rest the errors are linear in the supply voltage (B = U_0 / L): computed per volt and scaled, so
    # a grid over U_0 or over what the model ignores (mu, the contact law) computes it once
    key = (ss.A.tobytes(), (ss.B / p.U_0).tobytes(), ss.C.tobytes(), float(t_end), float(dt))
    try:
        per_volt = _per_volt(key, u_L, u_P)
    except TypeError:                                   # inputs that cannot be hashed (sampled arrays)
        per_volt = _per_volt.__wrapped__(key, u_L, u_P)
    return {s: w * p.U_0 for s, w in per_volt.items()}


@functools.lru_cache(maxsize=64)
def _per_volt(key: tuple, u_L, u_P) -> dict[str, float]:
    A_bytes, B_bytes, C_bytes, t_end, dt = key
    A = np.frombuffer(A_bytes).reshape(4, 4)
    B = np.frombuffer(B_bytes).reshape(4, 2)
    C = np.frombuffer(C_bytes).reshape(2, 4)
    n = int(round(t_end / dt))
    M = dt * A
    eye = np.eye(A.shape[0])
    M2 = M @ M
    M3 = M2 @ M
    phi_rk4 = eye + M + M2 / 2 + M3 / 6 + M3 @ M / 24
    gam_rk4 = dt * (eye + M / 2 + M2 / 6 + M3 / 24) @ B
    aug = np.zeros((A.shape[0] + B.shape[1],) * 2)
    aug[:A.shape[0], :A.shape[0]], aug[:A.shape[0], A.shape[0]:] = A, B
    if np.max(np.abs(np.linalg.eigvals(phi_rk4))) > 1.0:
        # a mode outside RK4's stability region (h |lambda| beyond 2.79 on the real axis, e.g. k_r = 2000 at
        # 1 ms): RK4's recursion grows without bound, so its error has no finite budget
        return {s: math.inf for s in SIGNALS}
    e = sla.expm(dt * aug)
    phi, gam = e[:A.shape[0], :A.shape[0]], e[:A.shape[0], A.shape[0]:]
    t = np.arange(n) * dt
    u = np.column_stack([np.broadcast_to(u_L(t), t.shape), np.broadcast_to(u_P(t), t.shape)])
    exact, approx = _run(phi, gam, u), _run(phi_rk4, gam_rk4, u)
    err = approx - exact
    err = np.column_stack([err, err @ C.T])           # (n, 6): i_L, i_P, omega_L, omega_P, v_B, omega_B
    return {s: float(w) for s, w in zip(SIGNALS, np.max(np.abs(err), axis=0))}


def richardson(coarse: Trajectory, fine: Trajectory, reference: Trajectory,
               signals: tuple = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"),
               finest: Trajectory | None = None) -> dict:
    """Richardson extrapolation of runs at dt, dt/2 (and dt/4) against a reference.

    The extrapolation 2 y(dt/2) - y(dt) is formed on the coarse grid (every other
    fine sample). With ``finest`` (a run at dt/4) also the second-order one,
    (y(dt) - 6 y(dt/2) + 8 y(dt/4)) / 3, which removes an error a dt + b dt^2.

    With the paper world's tc = 2 dt the residual against the rigid model is the soft
    contact's (docs/limits.md section 7): a sideslip linear in tc on every signal, plus
    on v_B a creep (tc/2)^2 omega_B^2 v_B quadratic in tc, of which the linear
    extrapolation leaves (dt omega_B)^2 v_B / 2 (7.8e-7 over fig9); the three-level one
    meets the rigid model to <= 8.6e-9 on every signal.

    Args:
        coarse: the run at dt.
        fine: the run at dt/2, on the same time axis.
        reference: the run compared with, sampled on the coarse grid.
        signals: the signal columns compared (relative errors); the contact points x_L ... y_K
            present in both runs are compared as well.
        finest: the run at dt/4, on the same time axis; None: no second-order extrapolation.

    Returns:
        per signal ``{"coarse", "fine", "extrapolated"[, "finest", "extrapolated2"]}``:
        max|y - ref| / peak|ref| for the signals, the absolute error [m] for the
        contact points x_L ... y_K. A column missing from ``coarse`` or ``reference`` is left out.

    Raises:
        ValueError: ``fine`` (or ``finest``) is not on the coarse run's time axis at half (a quarter) its step.
    """
    n = min(len(coarse.t), (len(fine.t) + 1) // 2, len(reference.t))
    if finest is not None:
        n = min(n, (len(finest.t) + 3) // 4)
    if not np.allclose(fine.t[:2 * n - 1:2], coarse.t[:n], atol=1e-12):
        raise ValueError("fine run must have half the coarse step on the same time axis")
    if finest is not None and not np.allclose(finest.t[:4 * n - 3:4], coarse.t[:n], atol=1e-12):
        raise ValueError("finest run must have a quarter of the coarse step on the same time axis")
    out = {}
    for s in signals + ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        if s not in coarse or s not in reference:
            continue
        c = np.asarray(coarse[s][:n])
        f = np.asarray(fine[s][:2 * n - 1:2])
        r = np.asarray(reference[s][:n])
        series = [("coarse", c), ("fine", f), ("extrapolated", 2.0 * f - c)]
        if finest is not None:
            q = np.asarray(finest[s][:4 * n - 3:4])
            series += [("finest", q), ("extrapolated2", (c - 6.0 * f + 8.0 * q) / 3.0)]
        ok = np.isfinite(r)
        for _, y in series:
            ok &= np.isfinite(y)
        scale = 1.0 if s.startswith(("x_", "y_")) else float(np.max(np.abs(r[ok])))
        out[s] = {k: float(np.max(np.abs(y[ok] - r[ok])) / scale) for k, y in series}
    return out
