"""The paper's linear model in its three printed forms: the 8-state model
(11a,b)(12a,b)(13b,c)(14a,b), its steady state (15), and the reduced
state-space model (16)(17)(18).

Symbols as in the paper; x = i_L, i_P, omega_L, omega_P (motor side),
u = u_L, u_P (duty, motor x gets u_x U_0), y = v_B, omega_B.

The 8-state model, with the printed typo in (13c) corrected (errata E2)::

    L di_L/dt         = u_L U_0 - K w_L - R i_L - R_z (i_L + i_P)        (11a)
    L di_P/dt         = u_P U_0 - K w_P - R i_P - R_z (i_L + i_P)        (11b)
    J dw_L/dt         = K i_L - k_r w_L - M_L                            (12a)
    J dw_P/dt         = K i_P - k_r w_P - M_P                            (12b)
    r_G m dv_B/dt     = M_L + M_P - r_G k_v v_B                          (13b)
    r_G J_B dw_B/dt   = -l_L M_L + l_P M_P - r_G k_w w_B                 (13c)
    0 = r_G (l_P w_L + l_L w_P) - (l_L + l_P) v_B                        (14a)
    0 = r_G (w_P - w_L) - (l_L + l_P) w_B                                (14b)

M_L, M_P appear in no derivative and (14a,b) bind differential variables: a
linear DAE of index 2. It is solved here by index reduction: (14a,b) are
differentiated once, and at every instant the eight linear equations are solved
for the six derivatives and the two torques. The exact flow keeps (14a,b) (their
derivative vanishes identically), and the residual is exposed so tests can
check it stays at roundoff.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conventions import REDUCED_STATES as _REDUCED, SIGNALS, STATES
from .params import Params


__all__ = ["DAE_STATES", "REDUCED_STATES", "INPUTS", "OUTPUTS", "StateSpace", "kinematic_rows",
           "reduced_coefficients", "reduced_state_space", "reduced_rhs_17", "descriptor", "steady_state_matrix",
           "steady_state_15", "IndexReducedDAE", "index_reduced"]


DAE_STATES = STATES
REDUCED_STATES = _REDUCED
INPUTS = ("u_L", "u_P")
OUTPUTS = ("v_B", "omega_B")


@dataclass(frozen=True)
class StateSpace:
    """dx/dt = A x + B u,  y = C x + D u, with named signals.

    Shapes: A (n, n), B (n, 2), C (k, n), D (k, 2).

    Attributes:
        A: the state matrix, (n, n).
        B: the input matrix, (n, 2) (one column per input).
        C: the output matrix, (k, n).
        D: the feedthrough matrix, (k, 2).
        states: the names of the n states, in the order of x.
        inputs: the names of the inputs (default ``u_L``, ``u_P``: duty).
        outputs: the names of the k outputs (default ``v_B`` [m/s], ``omega_B`` [rad/s]).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...] = INPUTS
    outputs: tuple[str, ...] = OUTPUTS

    def __post_init__(self) -> None:
        n = len(self.states)
        if self.A.shape != (n, n) or self.B.shape != (n, len(self.inputs)):
            raise ValueError(f"StateSpace: A {self.A.shape}, B {self.B.shape} do not fit {n} states")
        if self.C.shape != (len(self.outputs), n) or self.D.shape != (len(self.outputs), len(self.inputs)):
            raise ValueError(f"StateSpace: C {self.C.shape}, D {self.D.shape} do not fit the outputs")

    def steady_state(self, u) -> np.ndarray:
        """x with A x + B u = 0, (n,)."""
        return np.linalg.solve(self.A, -self.B @ np.asarray(u, dtype=float))


def kinematic_rows(p: Params) -> tuple[np.ndarray, np.ndarray]:
    """g_v, g_w (2,) with v_B = g_v . (w_L, w_P), w_B = g_w . (w_L, w_P): eq. (14a,b).

    Args:
        p: the parameters (SI).

    Returns:
        ``(g_v, g_w)``, each (2,): the rows that map the motor-side speeds (w_L, w_P) [rad/s] to v_B [m/s]
        and w_B [rad/s].
    """
    s = p.r_G / p.track
    return np.array([p.l_P * s, p.l_L * s]), np.array([-s, s])


# ---------------------------------------------------------------------------
# (16)-(18): the reduced model
# ---------------------------------------------------------------------------

def reduced_coefficients(p: Params) -> dict[str, float]:
    """a_L ... d_P of eq. (16a-d).

    Args:
        p: the parameters (SI).

    Returns:
        ``{"a_L", "a_P", "b_L", "b_P", "c_L", "c_P", "d_L", "d_P"}``: the coefficients, SI.
    """
    l, rG2 = p.track, p.r_G**2
    return {
        "a_L": p.k_r + p.k_v * p.l_P * rG2 / l,
        "a_P": p.k_r + p.k_v * p.l_L * rG2 / l,
        "b_L": p.J + p.m * p.l_P * rG2 / l,
        "b_P": p.J + p.m * p.l_L * rG2 / l,
        "c_L": p.k_r * p.l_L + p.k_omega * rG2 / l,
        "c_P": p.k_r * p.l_P + p.k_omega * rG2 / l,
        "d_L": p.J * p.l_L + p.J_B * rG2 / l,
        "d_P": p.J * p.l_P + p.J_B * rG2 / l,
    }


def reduced_state_space(p: Params, as_printed: bool = False) -> StateSpace:
    """The matrices A, B, C of eq. (18), entry by entry as the paper writes them.

    ``as_printed=True`` keeps the printed sign of A[1, 0] (+R_z/L), which
    contradicts (17b) and the energy balance (errata E3).

    Args:
        p: the parameters (SI).
        as_printed: keep the printed sign of A[1, 0] (default: the corrected one).

    Returns:
        The :class:`StateSpace` over x = :data:`REDUCED_STATES` (i_L, i_P [A], omega_L, omega_P [rad/s]
        motor side): A (4, 4), B (4, 2), C (2, 4) to y = (v_B, omega_B), D = 0 (2, 2).
    """
    c = reduced_coefficients(p)
    aL, aP, bL, bP, cL, cP, dL, dP = (c[k] for k in ("a_L", "a_P", "b_L", "b_P", "c_L", "c_P", "d_L", "d_P"))
    R, Rz, L, K = p.R, p.R_z, p.L, p.K
    lL, lP = p.l_L, p.l_P
    den = bL * dP + bP * dL
    A = np.array([
        [-(R + Rz) / L, -Rz / L, -K / L, 0.0],
        [(Rz if as_printed else -Rz) / L, -(R + Rz) / L, 0.0, -K / L],
        [K * (dP + bP * lL) / den, K * (dP - bP * lP) / den, -(dP * aL + bP * cL) / den, -(dP * aP - bP * cP) / den],
        [K * (dL - bL * lL) / den, K * (dL + bL * lP) / den, -(dL * aL - bL * cL) / den, -(dL * aP + bL * cP) / den],
    ])
    B = np.array([[p.U_0 / L, 0.0], [0.0, p.U_0 / L], [0.0, 0.0], [0.0, 0.0]])
    gv, gw = kinematic_rows(p)
    C = np.array([[0.0, 0.0, gv[0], gv[1]], [0.0, 0.0, gw[0], gw[1]]])
    return StateSpace(A, B, C, np.zeros((2, 2)), REDUCED_STATES)


def reduced_rhs_17(p: Params, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eqs. (17a-d) written out as printed (independent of the matrix form (18)).

    Args:
        p: the parameters (SI).
        x: the reduced state (i_L, i_P [A], omega_L, omega_P [rad/s] motor side), (4,).
        u: the inputs (u_L, u_P), duty, (2,).

    Returns:
        dx/dt, (4,) [A/s, rad/s^2].
    """
    c = reduced_coefficients(p)
    iL, iP, wL, wP = x
    den = c["b_L"] * c["d_P"] + c["b_P"] * c["d_L"]
    e1 = p.K * (iL + iP) - c["a_L"] * wL - c["a_P"] * wP
    e2 = p.K * (-p.l_L * iL + p.l_P * iP) + c["c_L"] * wL - c["c_P"] * wP
    return np.array([
        (u[0] * p.U_0 - p.K * wL - (p.R + p.R_z) * iL - p.R_z * iP) / p.L,
        (u[1] * p.U_0 - p.K * wP - (p.R + p.R_z) * iP - p.R_z * iL) / p.L,
        (c["d_P"] * e1 - c["b_P"] * e2) / den,
        (c["d_L"] * e1 + c["b_L"] * e2) / den,
    ])


# ---------------------------------------------------------------------------
# (11)-(14): the 8-state model as a descriptor system, and (15)
# ---------------------------------------------------------------------------

def descriptor(p: Params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E, F, G (8x8, 8x8, 8x2) with E dx/dt = F x + G u over x = :data:`DAE_STATES`.

    Args:
        p: the parameters (SI).

    Returns:
        ``(E, F, G)``: (8, 8), (8, 8), (8, 2); rows 6, 7 (the constraints (14a,b)) have no E entry.
    """
    R, Rz, L, K, J, kr, rG = p.R, p.R_z, p.L, p.K, p.J, p.k_r, p.r_G
    lL, lP, l = p.l_L, p.l_P, p.track
    E = np.zeros((8, 8))
    E[0, 0] = E[1, 1] = L
    E[2, 2] = E[3, 3] = J
    E[4, 6] = rG * p.m          # (13b) differentiates v_B
    E[5, 7] = rG * p.J_B        # (13c) differentiates omega_B
    F = np.array([
        [-(R + Rz), -Rz, -K, 0, 0, 0, 0, 0],
        [-Rz, -(R + Rz), 0, -K, 0, 0, 0, 0],
        [K, 0, -kr, 0, -1, 0, 0, 0],
        [0, K, 0, -kr, 0, -1, 0, 0],
        [0, 0, 0, 0, 1, 1, -rG * p.k_v, 0],
        [0, 0, 0, 0, -lL, lP, 0, -rG * p.k_omega],
        [0, 0, lP, lL, 0, 0, -l / rG, 0],
        [0, 0, -1, 1, 0, 0, 0, -l / rG],
    ], dtype=float)
    G = np.zeros((8, 2))
    G[0, 0] = G[1, 1] = p.U_0
    return E, F, G


def steady_state_matrix(p: Params, as_printed: bool = False) -> np.ndarray:
    """The 8x8 matrix of eq. (15), row by row as printed.

    ``as_printed=True`` keeps row 6 entry -k_omega (errata E2: it must be
    -r_G k_omega, as (16c) and Tables IV-VI themselves imply).

    ``p`` may also be read like a Params whose fields are arrays of one shape ``S`` (a parameter scan,
    :func:`analytic.reproduction.single_parameter_search`): the result is then ``S + (8, 8)``, each matrix
    entry for entry the one of the scalar call (the same floating-point operations, element-wise).

    Args:
        p: the parameters (SI), scalar fields or arrays of one shape ``S``.
        as_printed: keep row 6's printed entry -k_omega (default: the corrected -r_G k_omega).

    Returns:
        The matrix, (8, 8), or ``S + (8, 8)`` for array fields.
    """
    R, Rz, K, kr, rG = p.R, p.R_z, p.K, p.k_r, p.r_G
    lL, lP, l = p.l_L, p.l_P, p.track
    kw = p.k_omega if as_printed else rG * p.k_omega
    rows = [
        [R + Rz, Rz, K, 0, 0, 0, 0, 0],
        [Rz, R + Rz, 0, K, 0, 0, 0, 0],
        [K, 0, -kr, 0, -1, 0, 0, 0],
        [0, K, 0, -kr, 0, -1, 0, 0],
        [0, 0, 0, 0, 1, 1, -rG * p.k_v, 0],
        [0, 0, 0, 0, -lL, lP, 0, -kw],
        [0, 0, lP, lL, 0, 0, -l / rG, 0],
        [0, 0, -1, 1, 0, 0, 0, -l / rG],
    ]
    shape = np.broadcast_shapes(*(np.shape(e) for row in rows for e in row))
    if not shape:
        return np.array(rows, dtype=float)
    out = np.empty(shape + (8, 8))
    for i, row in enumerate(rows):
        for j, e in enumerate(row):
            out[..., i, j] = e
    return out


def steady_state_15(p: Params, u_L: float, u_P: float, as_printed: bool = False) -> dict[str, float]:
    """Solve eq. (15): the 8 steady-state values, SI, motor-side speeds.

    Args:
        p: the parameters (SI).
        u_L, u_P: the constant inputs (duty, motor gets u * U_0 volts).
        as_printed: solve the matrix as printed (:func:`steady_state_matrix`).

    Returns:
        ``{name: value}`` over :data:`DAE_STATES`: i_L, i_P [A], omega_L, omega_P [rad/s], M_L, M_P [N m],
        v_B [m/s], omega_B [rad/s].
    """
    rhs = np.array([u_L * p.U_0, u_P * p.U_0, 0, 0, 0, 0, 0, 0], dtype=float)
    x = np.linalg.solve(steady_state_matrix(p, as_printed), rhs)
    return dict(zip(DAE_STATES, (float(v) for v in x)))


@dataclass(frozen=True)
class IndexReducedDAE:
    """The 8-state model after index reduction, as linear maps of y and u.

    y = (i_L, i_P, omega_L, omega_P, v_B, omega_B) are the differential states;
    dy/dt = A y + B u and (M_L, M_P) = CM y + DM u. ``constraint(y)`` is the
    residual of (14a,b) [m/s, rad/s].

    Attributes:
        A: (6, 6), dy/dt from y.
        B: (6, 2), dy/dt from u.
        CM: (2, 6), the torques (M_L, M_P) from y.
        DM: (2, 2), the torques from u.
        gv, gw: the kinematic rows of (14a,b), each (2,) (:func:`kinematic_rows`).
        states: the names of y, in its order.
    """

    A: np.ndarray
    B: np.ndarray
    CM: np.ndarray
    DM: np.ndarray
    gv: np.ndarray
    gw: np.ndarray
    states: tuple[str, ...] = SIGNALS

    def constraint(self, y: np.ndarray) -> np.ndarray:
        y = np.atleast_2d(y)
        w = y[:, 2:4]
        return np.stack([y[:, 4] - w @ self.gv, y[:, 5] - w @ self.gw], axis=1)


def index_reduced(p: Params) -> IndexReducedDAE:
    """Build :class:`IndexReducedDAE` from :func:`descriptor`.

    Unknowns z = (dy/dt (6), M_L, M_P). Rows 0-5 of the descriptor system hold
    as they are; rows 6, 7 (the constraints F_c x = 0, with no E entry) are
    replaced by their time derivative F_c dx/dt = 0, which involves only dy/dt.

    Args:
        p: the parameters (SI).

    Returns:
        The :class:`IndexReducedDAE` of ``p``.
    """
    E, F, G = descriptor(p)
    iy = [0, 1, 2, 3, 6, 7]  # positions of y in the 8-vector
    iM = [4, 5]
    N = np.zeros((8, 8))
    H = np.zeros((8, 6))
    Gz = np.zeros((8, 2))
    for row in range(6):
        N[row, :6] = E[row, iy]            # E dy/dt ...
        N[row, 6:] = -F[row, iM]           # ... - F_M M  = F_y y + G u
        H[row] = F[row, iy]
        Gz[row] = G[row]
    for row in (6, 7):
        N[row, :6] = F[row, iy]            # d/dt (F_c y) = F_c dy/dt = 0
    Z_y = np.linalg.solve(N, H)
    Z_u = np.linalg.solve(N, Gz)
    gv, gw = kinematic_rows(p)
    return IndexReducedDAE(Z_y[:6], Z_u[:6], Z_y[6:], Z_u[6:], gv, gw)
