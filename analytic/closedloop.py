"""The designed controller in the loop with any plant: the analytic models here, MuJoCo in diffbot_mj.

One :class:`Controller` object (design, inner loop, path follower, odometry) drives
every model, so differences between closed-loop runs are physics, not code. A plant
is anything with the small protocol :class:`Plant` (measure, hold a duty for n steps,
finish into a :class:`~analytic.Trajectory`); :func:`run` alternates the two: at each
sample t_k = k T_s the controller reads the plant's measurements and the duty it
returns is held (zero-order hold) for the next T_s / dt steps of the plant. A second
simulator plugs in by implementing :class:`Plant`.

The analytic plants (:class:`AnalyticPlant`) step at the run's dt, restarted at every
sample (the duty is constant in between). The paper's reduced model (16)-(18) is
propagated exactly (its zero-order-hold flow), the pose (9) by Simpson's rule; the
rigid-body model by classical RK4, whose error at dt = 1 ms is (dt / tau)^4 / 120 ~
1e-8 relative on the fastest mode (tau = L / (R + R_z) = 23 ms): far below the 1e-4
the comparisons resolve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from . import geometry
from .control import Design, check_sample_period, design, zoh
from .controllers import Kanayama, Odometry, VelocityLoop
from .conventions import COLUMNS, EXTRA_COLUMNS, POSE_SOURCES
from .linear import kinematic_rows, reduced_state_space
from .params import Params
from .rigid import RigidModel
from .scenarios import ClosedLoopScenario
from .trajectory import Trajectory


__all__ = ["LOG_COLUMNS", "POSE_SOURCES", "Plant", "Controller", "ClosedLoopRun", "AnalyticPlant", "run",
           "simulate_closed_loop"]


#: The controller's log, one row per sample (time-first): reference, odometry, commands, internals.
LOG_COLUMNS: tuple[str, ...] = (
    "t", "x_ref", "y_ref", "alpha_ref", "v_ref", "omega_ref", "x_odo", "y_odo", "alpha_odo",
    "v_cmd", "omega_cmd", "v_meas", "omega_meas", "u_L_free", "u_P_free", "u_L", "u_P", "z_v", "z_omega",
    "saturated", "e_x", "e_y", "e_alpha")


class Plant(Protocol):
    """What the loop needs of a simulated robot (every dt-step recorded by the plant itself).

    A structural type (``typing.Protocol``): never instantiated, so it takes no arguments of its own.
    """

    def measure(self) -> tuple[float, float, float, float, float, float]:
        """(i_L, i_P, omega_L, omega_P, phi_L, phi_P) now: currents [A], motor speeds [rad/s], motor angles [rad]."""

    def pose(self) -> tuple[float, float, float]:
        """Ground truth (x_B, y_B, alpha) [m, m, rad]: only scores, unless the pose source is 'truth'."""

    def hold(self, u: np.ndarray, n: int) -> bool:
        """Apply duty u (2,) for n steps; False if the run cannot go on (the plant says why in its meta)."""

    def finish(self, u_last: np.ndarray) -> Trajectory:
        """The recorded run on the dt grid (the last sample's u is ``u_last``)."""


class Controller:
    """The controller of a closed-loop scenario, as it runs on a robot (mutable state: integrators, odometry).

    Args:
        sc: the scenario (reference, feedforward).
        p: parameters of the run (the design is made on them: T_s and the reduced model).
        pose_source: ``odometry`` (the wheels' motor angles) or ``truth`` (ground truth fed back).
        encoder_cpr: 0: exact speeds and angles; N > 0: motor angles quantised to 2 pi / N
            and the speeds estimated from them (difference over T_s).
        anti_windup: conditional integration (default) or none.
        follower: the outer path follower (its gains); unused when the scenario is velocity-only.
        design_: a ready design of the inner loop; None: designed here on ``p`` (``design(p)``).

    Raises:
        ValueError: an unknown ``pose_source``, or ``encoder_cpr`` not an integer >= 0.
    """

    def __init__(self, sc: ClosedLoopScenario, p: Params, pose_source: str = "odometry", encoder_cpr: int = 0,
                 anti_windup: bool = True, follower: Kanayama = Kanayama(), design_: Design | None = None):
        if pose_source not in POSE_SOURCES:
            raise ValueError(f"pose source {pose_source!r}; allowed: {', '.join(POSE_SOURCES)}")
        if isinstance(encoder_cpr, bool) or not isinstance(encoder_cpr, int) or encoder_cpr < 0:
            raise ValueError(f"encoder counts per motor revolution = {encoder_cpr!r}: must be an integer >= 0 "
                             "(0: exact speeds)")
        self.sc, self.p = sc, p
        self.design = design_ if design_ is not None else design(p)
        self.loop = VelocityLoop(self.design, feedforward=sc.feedforward, anti_windup=anti_windup)
        self.follower = follower
        self.pose_source, self.cpr = pose_source, encoder_cpr
        self.q = 2.0 * math.pi / encoder_cpr if encoder_cpr else 0.0
        gv, gw = kinematic_rows(p)
        self.gv, self.gw = gv, gw
        self.T = self.design.T_s
        self.odo: Odometry | None = None
        self.phi_prev = None

    def _angles(self, phi0, phi1):
        if not self.q:
            return phi0, phi1
        return math.floor(phi0 / self.q) * self.q, math.floor(phi1 / self.q) * self.q

    def step(self, t: float, meas, truth, row: np.ndarray) -> np.ndarray:
        """The duty for the sample at t from the measurements; fills ``row`` (LOG_COLUMNS).

        ``truth``: the ground-truth pose (x_B, y_B, alpha), used only with pose source ``truth``.
        """
        iL, iP, wL, wP, f0, f1 = meas
        f0, f1 = self._angles(f0, f1)
        if self.odo is None:
            self.odo = Odometry(self.p, 0.0, 0.0, self.sc.alpha0, (f0, f1))
            self.phi_prev = (f0, f1)
            if self.q:
                wL = wP = 0.0              # no difference yet: the robot starts at rest
        elif self.q:
            wL, wP = (f0 - self.phi_prev[0]) / self.T, (f1 - self.phi_prev[1]) / self.T
        self.phi_prev = (f0, f1)
        ox, oy, oa = self.odo.update((f0, f1))
        ref = self.sc.reference.at(t)
        if self.sc.velocity_only:
            v_c, w_c, ex, ey, ea = ref[3], ref[4], 0.0, 0.0, 0.0
        else:
            pose = (ox, oy, oa) if self.pose_source == "odometry" else truth
            v_c, w_c, ex, ey, ea = self.follower.command(ref, pose)
        u, u_free, sat = self.loop.update((iL, iP, wL, wP), (v_c, w_c))
        v_m = self.gv[0] * wL + self.gv[1] * wP
        w_m = self.gw[0] * wL + self.gw[1] * wP
        row[:] = (t, ref[0], ref[1], ref[2], ref[3], ref[4], ox, oy, oa, v_c, w_c, v_m, w_m,
                  u_free[0], u_free[1], u[0], u[1], self.loop.z[0], self.loop.z[1], float(sat), ex, ey, ea)
        return u


@dataclass
class ClosedLoopRun:
    """One closed-loop run: the plant's trajectory (dt grid) and the controller's log (T_s grid).

    Attributes:
        trajectory: :class:`Trajectory` of the plant (analytic.COLUMNS and the plant's extras).
        log: (n_samples, len(LOG_COLUMNS)) the controller's log, time-first.
        design: the controller design that ran.
        meta: the plant's metadata plus the controller's settings.
    """

    trajectory: Trajectory
    log: np.ndarray
    design: Design
    meta: dict = field(default_factory=dict)

    def col(self, name: str) -> np.ndarray:
        return self.log[:, LOG_COLUMNS.index(name)]


def run(plant: Plant, controller: Controller, t_end: float, dt: float) -> ClosedLoopRun:
    """Alternate controller and plant for ``t_end`` seconds (a whole number of samples T_s).

    At each sample the controller reads the plant's measurements and the duty it returns is held
    for the next T_s / dt steps; a plant that cannot go on ends the run early (the log is cut there).

    Args:
        plant: the simulated robot.
        controller: the controller (its T_s sets the sample period).
        t_end: the run's length [s]; a whole number of samples T_s.
        dt: the plant's step [s]; T_s must be a whole multiple of it.

    Returns:
        The run: the plant's trajectory on the dt grid, the controller's log (one row per sample,
        ``LOG_COLUMNS``), the design and the controller's settings (also in the trajectory's meta).

    Raises:
        ValueError: ``t_end`` is not a whole number of samples T_s.
        ControlError: T_s is not a whole multiple of ``dt``.
    """
    sub = check_sample_period(controller.T, dt)
    n_samp = int(round(t_end / controller.T))
    if n_samp < 1 or abs(n_samp * controller.T - t_end) > 1e-9 * controller.T:
        raise ValueError(f"t_end = {t_end!r} s is not a whole number of samples T_s = {controller.T!r} s")
    log = np.full((n_samp + 1, len(LOG_COLUMNS)), np.nan)
    u = np.zeros(2)
    stopped = None
    for k in range(n_samp + 1):
        # ground truth is read only when it is fed back (MuJoCo's needs the chassis kinematics)
        truth = plant.pose() if controller.pose_source == "truth" else None
        u = controller.step(k * controller.T, plant.measure(), truth, log[k])
        if k == n_samp:
            break
        if not plant.hold(u, sub):
            stopped = k
            break
    if stopped is not None:
        log = log[:stopped + 1]
    tr = plant.finish(u)
    meta = {"T_s": controller.T, "steps_per_sample": sub, "pose_source": controller.pose_source,
            "encoder_cpr": controller.cpr, "anti_windup": controller.loop.anti_windup,
            "feedforward": controller.loop.feedforward, "follower": controller.follower.__dict__ | {}}
    tr.meta.update({"controller": meta})
    return ClosedLoopRun(tr, log, controller.design, meta)


class AnalyticPlant:
    """The paper's reduced model (``paper``) or the rigid-body model (``rigid``) as a plant.

    State s = (i_L, i_P, omega_L, omega_P, phi_L, phi_P, alpha, x_B, y_B). ``paper``: the linear part
    (the first seven) is propagated exactly (the ZOH flow e^{A h} at every half step), x_B, y_B by
    Simpson's rule on those half steps (error ~ dt^4 v omega^4 / 2880: 1e-14 m per step at the
    defaults). ``rigid``: classical RK4 at dt on all nine (module doc).

    Args:
        p: the run's parameters.
        model: ``paper`` or ``rigid``.
        dt: the step [s].
        alpha0: the initial heading [rad]; the robot starts at rest at the origin.
        n_steps: the number of dt steps the run takes at most (the recording holds n_steps + 1 rows).

    Raises:
        ValueError: an unknown ``model``.
    """

    def __init__(self, p: Params, model: str, dt: float, alpha0: float, n_steps: int):
        if model not in ("paper", "rigid"):
            raise ValueError(f"closed-loop analytic model {model!r}; allowed: paper, rigid")
        self.p, self.model, self.dt = p, model, dt
        gv, gw = kinematic_rows(p)
        self.gv, self.gw = gv, gw
        self.gvt, self.gwt = (float(gv[0]), float(gv[1])), (float(gw[0]), float(gw[1]))
        self.s = np.zeros(9)
        self.s[6] = alpha0
        self.S = np.empty((n_steps + 1, 9))
        self.U = np.empty((n_steps + 1, 2))
        self.k = 0
        if model == "paper":
            ss = reduced_state_space(p)
            self.A, self.B = ss.A, ss.B
            A7 = np.zeros((7, 7))
            A7[:4, :4] = ss.A
            A7[4, 2] = A7[5, 3] = 1.0
            A7[6, 2:4] = gw
            B7 = np.zeros((7, 2))
            B7[:4] = ss.B
            self.A7, self.B7 = A7, B7
            self._stacks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        else:
            self.rm = RigidModel(p)
            self._scalar = self.rm.scalar_rhs()

    def measure(self):
        s = self.s
        return (float(s[0]), float(s[1]), float(s[2]), float(s[3]), float(s[4]), float(s[5]))

    def pose(self):
        return (float(self.s[7]), float(self.s[8]), float(self.s[6]))

    def _stack(self, n: int):
        """Phi_j, Gamma_j (2n, 7, 7), (2n, 7, 2) for the half steps j = 1 .. 2n."""
        if n not in self._stacks:
            Ph, Gh = zoh(self.A7, self.B7, 0.5 * self.dt)
            P = np.empty((2 * n, 7, 7))
            G = np.empty((2 * n, 7, 2))
            P[0], G[0] = Ph, Gh
            for j in range(1, 2 * n):
                P[j] = Ph @ P[j - 1]
                G[j] = Ph @ G[j - 1] + Gh
            self._stacks[n] = (P, G)
        return self._stacks[n]

    def hold(self, u, n):
        u = np.asarray(u, float)
        k = self.k
        if self.model == "paper":
            P, G = self._stack(n)
            s7 = self.s[:7]
            Z = np.vstack([s7[None], P @ s7 + G @ u])            # (2n + 1, 7): every half step
            v = Z[:, 2:4] @ self.gv
            f = np.stack([v * np.cos(Z[:, 6]), v * np.sin(Z[:, 6])], axis=1)
            inc = (self.dt / 6.0) * (f[0:-1:2] + 4.0 * f[1::2] + f[2::2])
            pos = self.s[7:9] + np.vstack([np.zeros((1, 2)), np.cumsum(inc, axis=0)])
            self.S[k:k + n, :7] = Z[0:-1:2]
            self.S[k:k + n, 7:9] = pos[:-1]
            self.U[k:k + n] = u
            s = np.empty(9)
            s[:7], s[7:9] = Z[-1], pos[-1]
            self.s = s
            self.k = k + n
            return True
        h = self.dt
        h2, h6 = 0.5 * h, h / 6.0
        f = self._scalar
        (g0, g1), (k0, k1) = self.gvt, self.gwt
        uL, uP = float(u[0]), float(u[1])
        cos, sin = math.cos, math.sin
        iL, iP, wL, wP, fL, fP, a, x, y = (float(v) for v in self.s)
        S = self.S
        for j in range(n):
            S[k + j] = (iL, iP, wL, wP, fL, fP, a, x, y)
            # stage 1..4 of classical RK4, unrolled over the nine states (plain floats)
            d1 = f(iL, iP, wL, wP, uL, uP)
            v1, o1, a1 = g0 * wL + g1 * wP, k0 * wL + k1 * wP, a
            iL2, iP2, wL2, wP2 = iL + h2 * d1[0], iP + h2 * d1[1], wL + h2 * d1[2], wP + h2 * d1[3]
            a2 = a + h2 * o1
            d2 = f(iL2, iP2, wL2, wP2, uL, uP)
            v2, o2 = g0 * wL2 + g1 * wP2, k0 * wL2 + k1 * wP2
            iL3, iP3, wL3, wP3 = iL + h2 * d2[0], iP + h2 * d2[1], wL + h2 * d2[2], wP + h2 * d2[3]
            a3 = a + h2 * o2
            d3 = f(iL3, iP3, wL3, wP3, uL, uP)
            v3, o3 = g0 * wL3 + g1 * wP3, k0 * wL3 + k1 * wP3
            iL4, iP4, wL4, wP4 = iL + h * d3[0], iP + h * d3[1], wL + h * d3[2], wP + h * d3[3]
            a4 = a + h * o3
            d4 = f(iL4, iP4, wL4, wP4, uL, uP)
            v4, o4 = g0 * wL4 + g1 * wP4, k0 * wL4 + k1 * wP4
            x += h6 * (v1 * cos(a1) + 2.0 * v2 * cos(a2) + 2.0 * v3 * cos(a3) + v4 * cos(a4))
            y += h6 * (v1 * sin(a1) + 2.0 * v2 * sin(a2) + 2.0 * v3 * sin(a3) + v4 * sin(a4))
            a += h6 * (o1 + 2.0 * o2 + 2.0 * o3 + o4)
            fL += h6 * (wL + 2.0 * wL2 + 2.0 * wL3 + wL4)
            fP += h6 * (wP + 2.0 * wP2 + 2.0 * wP3 + wP4)
            iL += h6 * (d1[0] + 2.0 * d2[0] + 2.0 * d3[0] + d4[0])
            iP += h6 * (d1[1] + 2.0 * d2[1] + 2.0 * d3[1] + d4[1])
            wL += h6 * (d1[2] + 2.0 * d2[2] + 2.0 * d3[2] + d4[2])
            wP += h6 * (d1[3] + 2.0 * d2[3] + 2.0 * d3[3] + d4[3])
        self.U[k:k + n] = u
        self.s = np.array([iL, iP, wL, wP, fL, fP, a, x, y])
        self.k = k + n
        return True

    def finish(self, u_last):
        self.S[self.k] = self.s
        self.U[self.k] = u_last
        n = self.k + 1
        S, U, p = self.S[:n], self.U[:n], self.p
        X = S[:, :4]
        if self.model == "paper":
            dw = (X @ self.A.T + U @ self.B.T)[:, 2:4]
        else:
            dw = np.asarray(self.rm.rhs(X.T, U.T)[2:4], float).T
        M = p.K * X[:, :2] - p.k_r * X[:, 2:4] - p.J * dw
        cp = geometry.contact_points(p, S[:, 7], S[:, 8], S[:, 6])
        cols = {"t": np.arange(n) * self.dt, "u_L": U[:, 0], "u_P": U[:, 1], "i_L": X[:, 0], "i_P": X[:, 1],
                "omega_L": X[:, 2], "omega_P": X[:, 3], "v_B": X[:, 2:4] @ self.gv, "omega_B": X[:, 2:4] @ self.gw,
                "alpha": S[:, 6], "x_B": S[:, 7], "y_B": S[:, 8], "M_L": M[:, 0], "M_P": M[:, 1],
                "x_L": cp["L"][:, 0], "y_L": cp["L"][:, 1], "x_P": cp["P"][:, 0], "y_P": cp["P"][:, 1],
                "x_K": cp["K"][:, 0], "y_K": cp["K"][:, 1], "x_T": cp["T"][:, 0], "y_T": cp["T"][:, 1]}
        names = COLUMNS + EXTRA_COLUMNS
        data = np.column_stack([cols[c] for c in names])
        return Trajectory(data, names, {"model": self.model, "method": "closed-loop " + (
            "exact ZOH" if self.model == "paper" else "RK4"), "dt": self.dt, "params": p.as_dict()})


def simulate_closed_loop(sc: ClosedLoopScenario, params: Params, model: str = "paper", dt: float = 1e-3,
                         t_end: float | None = None, **controller_options) -> ClosedLoopRun:
    """Run the closed-loop scenario ``sc`` on an analytic model (``paper`` | ``rigid``).

    Args:
        sc: the closed-loop scenario.
        params: the base parameters; the scenario's own settings are applied on them (``sc.params``).
        model: ``paper`` (the reduced model) or ``rigid`` (the rigid-body model).
        dt: the plant's step [s]; the sample period T_s must be a whole multiple of it.
        t_end: the run's length [s]; None: the scenario's.
        **controller_options: passed to :class:`Controller` (``pose_source``, ``encoder_cpr``,
            ``anti_windup``, ``follower``, ``design_``).

    Returns:
        The run (trajectory, controller log, design, settings), its trajectory's meta naming the scenario.

    Raises:
        ControlError: T_s is not a whole multiple of ``dt``.
        ValueError: an unknown ``model``, or ``t_end`` not a whole number of samples T_s.
    """
    p = sc.params(params)
    T = sc.t_end if t_end is None else float(t_end)
    check_sample_period(p.T_s, dt)
    n = int(round(T / dt))
    plant = AnalyticPlant(p, model, dt, sc.alpha0, n)
    res = run(plant, Controller(sc, p, **controller_options), T, dt)
    res.trajectory.meta["scenario"] = sc.name
    return res
