"""The paper's model plus the centre-of-gravity offset terms it drops.

Derivation (docs/rigid-body.md): Newton-Euler for the chassis with T = B + l_T h,
wheels rolling without lateral slip (B has no lateral velocity), forces
F_x = M_x / r_G along h at the wheel contacts, drag -k_v v_B h at B and
-k_omega omega_B about the vertical::

    m (dv_B/dt - l_T w_B^2)             = F_L + F_P - k_v v_B
    J_B dw_B/dt + m l_T v_B w_B         = -l_L F_L + l_P F_P - k_w w_B

(the lateral equation m (v_B w_B + l_T dw_B/dt) = F_lat only gives the side
force the wheels must carry). With (12a,b), (14a,b) and the motor equations
(11a,b) unchanged, the rotor speeds w = (w_L, w_P) obey

    M_q dw/dt = K i - k_r w - (k_v v_B - m l_T w_B^2) g_v - (k_w w_B + m l_T v_B w_B) g_w
    M_q = J I + m g_v g_v^T + J_B g_w g_w^T

where v_B = g_v . w, w_B = g_w . w (eq. 14). At l_T = 0 the two quadratic terms
vanish and this is the paper's (17c,d) exactly. The quadratic terms do no work
(v_B m l_T w_B^2 - w_B m l_T v_B w_B = 0), so the power balance is unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve

from .linear import kinematic_rows, steady_state_15
from .params import Params


__all__ = ["mass_matrix", "RigidModel", "steady_state_rigid"]


def mass_matrix(p: Params) -> np.ndarray:
    """M_q (2, 2) [kg m^2], motor side.

    Args:
        p: the parameters (SI).

    Returns:
        The mass matrix over the motor-side speeds (omega_L, omega_P), (2, 2) [kg m^2].
    """
    gv, gw = kinematic_rows(p)
    return p.J * np.eye(2) + p.m * np.outer(gv, gv) + p.J_B * np.outer(gw, gw)


class RigidModel:
    """Right-hand side of the rigid-body model over x = (i_L, i_P, omega_L, omega_P).

    Args:
        p: the parameters (SI); the CoG offset l_T enters this model (the paper's drops it).
    """

    def __init__(self, p: Params):
        self.p = p
        self.gv, self.gw = kinematic_rows(p)
        self.Minv = np.linalg.inv(mass_matrix(p))

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        p, gv, gw = self.p, self.gv, self.gw
        iL, iP, wL, wP = x[0], x[1], x[2], x[3]
        v = gv[0] * wL + gv[1] * wP
        w = gw[0] * wL + gw[1] * wP
        di_L = (u[0] * p.U_0 - p.K * wL - p.R * iL - p.R_z * (iL + iP)) / p.L
        di_P = (u[1] * p.U_0 - p.K * wP - p.R * iP - p.R_z * (iL + iP)) / p.L
        fv = p.k_v * v - p.m * p.l_T * w * w
        fw = p.k_omega * w + p.m * p.l_T * v * w
        q0 = p.K * iL - p.k_r * wL - fv * gv[0] - fw * gw[0]
        q1 = p.K * iP - p.k_r * wP - fv * gv[1] - fw * gw[1]
        Mi = self.Minv
        return np.array([di_L, di_P, Mi[0, 0] * q0 + Mi[0, 1] * q1, Mi[1, 0] * q0 + Mi[1, 1] * q1])

    def float_rhs(self):
        """:meth:`rhs` on plain floats, ``f(i_L, i_P, w_L, w_P, u_L, u_P) -> 4-tuple``, bit for bit.

        The same operations in the same order as :meth:`rhs` (IEEE doubles either way), without numpy's
        per-call overhead: the ODE solver's path (tests/test_analytic.py checks the bits).
        """
        p = self.p
        g0, g1 = float(self.gv[0]), float(self.gv[1])
        h0, h1 = float(self.gw[0]), float(self.gw[1])
        (m00, m01), (m10, m11) = ((float(v) for v in row) for row in self.Minv)
        U_0, K, R, R_z, L = p.U_0, p.K, p.R, p.R_z, p.L
        k_v, m, l_T, k_omega, k_r = p.k_v, p.m, p.l_T, p.k_omega, p.k_r

        def f(iL, iP, wL, wP, uL, uP):
            v = g0 * wL + g1 * wP
            w = h0 * wL + h1 * wP
            di_L = (uL * U_0 - K * wL - R * iL - R_z * (iL + iP)) / L
            di_P = (uP * U_0 - K * wP - R * iP - R_z * (iL + iP)) / L
            fv = k_v * v - m * l_T * w * w
            fw = k_omega * w + m * l_T * v * w
            q0 = K * iL - k_r * wL - fv * g0 - fw * h0
            q1 = K * iP - k_r * wP - fv * g1 - fw * h1
            return (di_L, di_P, m00 * q0 + m01 * q1, m10 * q0 + m11 * q1)

        return f

    def scalar_rhs(self):
        """:meth:`rhs` as a function of plain floats, ``f(i_L, i_P, w_L, w_P, u_L, u_P) -> 4-tuple``.

        The same equations with every constant bound once: ~10x cheaper per call than :meth:`rhs`
        for the closed loop's step-by-step integration (equal to it to roundoff, tested).
        """
        p = self.p
        g0, g1 = float(self.gv[0]), float(self.gv[1])
        h0, h1 = float(self.gw[0]), float(self.gw[1])
        (m00, m01), (m10, m11) = ((float(v) for v in row) for row in self.Minv)
        U0L, KL, RL, RzL = p.U_0 / p.L, p.K / p.L, p.R / p.L, p.R_z / p.L
        K, kr, kv, kw, mlT = p.K, p.k_r, p.k_v, p.k_omega, p.m * p.l_T

        def f(iL, iP, wL, wP, uL, uP):
            v = g0 * wL + g1 * wP
            w = h0 * wL + h1 * wP
            s = RzL * (iL + iP)
            fv = kv * v - mlT * w * w
            fw = kw * w + mlT * v * w
            q0 = K * iL - kr * wL - fv * g0 - fw * h0
            q1 = K * iP - kr * wP - fv * g1 - fw * h1
            return (uL * U0L - KL * wL - RL * iL - s, uP * U0L - KL * wP - RL * iP - s,
                    m00 * q0 + m01 * q1, m10 * q0 + m11 * q1)

        return f

    def torques(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(M_L, M_P) from (12a,b): M = K i - k_r w - J dw/dt, (2,) or (n, 2) [N m]."""
        x = np.atleast_2d(x)
        u = np.broadcast_to(np.atleast_2d(u), (x.shape[0], 2))
        # rhs is elementwise: on the (4, n) transposes it computes every sample at once, bit for bit the
        # numbers a per-sample loop gives (the same IEEE operations in the same order)
        d = self.rhs(x.T, u.T).T
        return self.p.K * x[:, :2] - self.p.k_r * x[:, 2:4] - self.p.J * d[:, 2:4]


def steady_state_rigid(p: Params, u_L: float, u_P: float) -> dict[str, float]:
    """Steady state of the rigid-body model (nonlinear: solved from (15)'s solution by MINPACK's hybrid method).

    Returns the same 8 keys as :func:`analytic.steady_state`.

    Args:
        p: the parameters (SI).
        u_L, u_P: the constant inputs (duty, motor gets u * U_0 volts).

    Returns:
        ``{name: value}``: i_L, i_P [A], omega_L, omega_P [rad/s] motor side, M_L, M_P [N m], v_B [m/s],
        omega_B [rad/s].

    Raises:
        RuntimeError: the solver (scipy's ``fsolve``, from eq. (15)'s solution) did not converge.
    """
    model = RigidModel(p)
    u = np.array([u_L, u_P], dtype=float)
    guess = steady_state_15(p, u_L, u_P)
    x0 = np.array([guess["i_L"], guess["i_P"], guess["omega_L"], guess["omega_P"]])
    scale = np.maximum(np.abs(x0), 1.0)

    def f(z):
        return model.rhs(z * scale, u) * scale / np.maximum(np.abs(x0), 1.0)

    z, info, ier, msg = fsolve(f, x0 / scale, full_output=True, xtol=1e-14)
    x = z * scale
    res = model.rhs(x, u)
    if ier != 1 and np.max(np.abs(res)) > 1e-9 * max(1.0, np.max(np.abs(x))):
        raise RuntimeError(f"rigid-body steady state did not converge: {msg} (residual {res})")
    M = model.torques(x, u)[0]
    gv, gw = model.gv, model.gw
    return {"i_L": float(x[0]), "i_P": float(x[1]), "omega_L": float(x[2]), "omega_P": float(x[3]),
            "M_L": float(M[0]), "M_P": float(M[1]),
            "v_B": float(gv @ x[2:4]), "omega_B": float(gw @ x[2:4])}
