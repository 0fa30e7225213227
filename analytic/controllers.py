"""The controllers of :mod:`analytic.control` as they run, one sample at a time.

* :class:`VelocityLoop`: the inner loop of a :class:`~analytic.control.Design`, u_k = -K_x x_k - K_z z_k (or with
  the model's steady state fed forward), each duty clipped to |u| <= 1 and both integrators stopped while any
  channel saturates (the anti-windup);
* :class:`Kanayama`: the outer, path-following law on the pose kinematics (9), its heading term independent of
  the reference speed so that turning on the spot is still corrected;
* :class:`Odometry`: the pose the path follower steers by, from the wheels' motor angles, as a real robot has it.

Each is mutable (integrators, the last pose), so a closed loop makes its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .control import ControlError, Design
from .linear import kinematic_rows
from .params import Params

__all__ = ["VelocityLoop", "Kanayama", "Odometry"]


class VelocityLoop:
    """The inner loop as it runs: one :meth:`update` per sample (mutable: its integrators).

    Args:
        d: the design.
        feedforward: feed the model's steady state u_ss(r), x_ss(r) forward (path following);
            off for the step experiments (the servo's own response).
        anti_windup: stop the integrators while a duty saturates.
    """

    def __init__(self, d: Design, feedforward: bool = False, anti_windup: bool = True):
        self.d = d
        self.feedforward = feedforward
        self.anti_windup = anti_windup
        self.Kx, self.Kz, self.C, self.T = d.K_x.copy(), d.K_z.copy(), d.C.copy(), d.T_s
        # steady state per unit reference, so the feedforward is one product per sample
        Gi = np.linalg.inv(d.G)
        self.U_r = Gi                                            # u_ss = U_r r
        self.X_r = np.linalg.solve(-d.A, d.B @ Gi)               # x_ss = X_r r
        self.F_r = self.U_r + self.Kx @ self.X_r                 # u = F_r r - Kx x - Kz z
        self.z = np.zeros(2)
        # the per-sample arithmetic in Python floats: 2x6 products cost less than numpy's call overhead
        self._kx = tuple(tuple(float(v) for v in row) for row in self.Kx)
        self._kz = tuple(tuple(float(v) for v in row) for row in self.Kz)
        self._fr = tuple(tuple(float(v) for v in row) for row in self.F_r)
        self._c = tuple(tuple(float(v) for v in row) for row in self.C)

    def reset(self) -> None:
        self.z = np.zeros(2)

    def update(self, x, r) -> tuple[np.ndarray, np.ndarray, bool]:
        """Duty for the next sample from the measured state x (4,) and the reference r (2,).

        Returns (u clipped to [-1, 1], u before clipping, saturated).
        """
        x0, x1, x2, x3 = (float(v) for v in x)
        r0, r1 = float(r[0]), float(r[1])
        z0, z1 = float(self.z[0]), float(self.z[1])
        uf = []
        for i in (0, 1):
            k, kz = self._kx[i], self._kz[i]
            v = -(k[0] * x0 + k[1] * x1 + k[2] * x2 + k[3] * x3) - (kz[0] * z0 + kz[1] * z1)
            if self.feedforward:
                v += self._fr[i][0] * r0 + self._fr[i][1] * r1
            uf.append(v)
        sat = abs(uf[0]) > 1.0 or abs(uf[1]) > 1.0
        u = np.array([min(1.0, max(-1.0, uf[0])), min(1.0, max(-1.0, uf[1]))])
        if not (sat and self.anti_windup):
            c0, c1 = self._c
            self.z = np.array([z0 + self.T * (r0 - (c0[0] * x0 + c0[1] * x1 + c0[2] * x2 + c0[3] * x3)),
                               z1 + self.T * (r1 - (c1[0] * x0 + c1[1] * x1 + c1[2] * x2 + c1[3] * x3))])
        return u, np.array(uf), sat


@dataclass(frozen=True)
class Kanayama:
    """The outer path follower on (9) (see the module doc); gains k_x [1/s], k_y [1/m^2], k_a [1/s].

    Defaults: about 3x slower than the inner loop (k_x = 0.3 /s; the lateral error's
    s^2 + k_a s + k_y v_r^2 has omega_n = 0.30 rad/s and damping 1.0 at v_r = 0.08 m/s).

    Attributes:
        k_x: gain on the along-heading error e_x [1/s].
        k_y: gain on the lateral error e_y (times v_r) [1/m^2].
        k_a: gain on sin of the heading error e_a [1/s].

    Raises:
        ControlError: a gain that is not a finite number >= 0.
    """

    k_x: float = 0.3
    k_y: float = 14.0
    k_a: float = 0.6

    def __post_init__(self) -> None:
        for name in ("k_x", "k_y", "k_a"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ControlError(f"path-follower gain {name} = {v!r} must be a finite number >= 0")

    def command(self, ref: tuple, pose: tuple) -> tuple[float, float, float, float, float]:
        """(v, omega, e_x, e_y, e_a) from ref = (x_r, y_r, a_r, v_r, w_r) and pose = (x, y, a)."""
        xr, yr, ar, vr, wr = ref
        x, y, a = pose
        c, s = math.cos(a), math.sin(a)
        dx, dy = xr - x, yr - y
        ex, ey = c * dx + s * dy, -s * dx + c * dy
        ea = math.remainder(ar - a, 2.0 * math.pi)
        v = vr * math.cos(ea) + self.k_x * ex
        w = wr + self.k_y * vr * ey + self.k_a * math.sin(ea)
        return v, w, ex, ey, ea


class Odometry:
    """Dead reckoning of point B from the motor angles (motor side, rad) of both wheels.

    Each sample's increments give the arc length ds = g_v . dphi and the heading change
    da = g_w . dphi (eq. 14a,b integrated); the chord is taken at the mid-heading
    (exact for a constant-curvature arc up to the chord factor sinc(da/2), applied).

    Args:
        p: the parameters (the kinematic rows g_v, g_w come from them).
        x0: the initial x_B [m].
        y0: the initial y_B [m].
        a0: the initial heading alpha [rad].
        phi0: the initial motor angles (phi_L, phi_P) [rad].
    """

    def __init__(self, p: Params, x0: float, y0: float, a0: float, phi0):
        gv, gw = kinematic_rows(p)
        self.gv, self.gw = (float(gv[0]), float(gv[1])), (float(gw[0]), float(gw[1]))
        self.x, self.y, self.a = float(x0), float(y0), float(a0)
        self.phi = (float(phi0[0]), float(phi0[1]))

    def update(self, phi) -> tuple[float, float, float]:
        d0, d1 = float(phi[0]) - self.phi[0], float(phi[1]) - self.phi[1]
        self.phi = (float(phi[0]), float(phi[1]))
        ds = self.gv[0] * d0 + self.gv[1] * d1
        da = self.gw[0] * d0 + self.gw[1] * d1
        h = 0.5 * da
        chord = ds * (math.sin(h) / h if abs(h) > 1e-9 else 1.0 - h * h / 6.0)
        am = self.a + h
        self.x += chord * math.cos(am)
        self.y += chord * math.sin(am)
        self.a += da
        return self.x, self.y, self.a
