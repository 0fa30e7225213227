"""The designed controller in the loop with the Drake robot (optional extra ``diffbot-mj[drake]``).

:class:`DrakePlant` implements :class:`analytic.closedloop.Plant` on the robot of
:mod:`diffbot_mj.drake`: the same :class:`~analytic.closedloop.Controller` object runs at
every sample t_k = k T_s, and the duty it returns is written into the diagram's ``duty`` input
(the motors (11a,b) with the shared R_z, as :mod:`diffbot_mj.drake._sim` models them) and held for the
next T_s / dt discrete steps of Drake (SAP). Every step is recorded exactly as
:func:`diffbot_mj.drake.simulate_drake` records an open-loop run (MuJoCo's columns; the
contact loads of row k are those of Drake's step from t_k). The controller reads what a real
robot measures: both motor currents (the drive's discrete state), the motor speeds and motor
angles (the wheel joints times p_G).

Drake's step is first order in dt (docs/limits.md section 10): its closed loop against the rigid
model's converges as dt, and the two-level extrapolation 2 y(dt/2) - y(dt) removes that term
(measured in docs/control.md, tested in tests/test_control_drake.py).
"""

from __future__ import annotations

import math
import time

import numpy as np

from analytic.closedloop import ClosedLoopRun, Controller, run, simulate_closed_loop
from analytic.control import check_sample_period
from analytic.conventions import DEFAULT_DT
from analytic.integration_error import richardson
from analytic.params import PAPER, Params
from analytic.scenarios import ClosedLoopScenario
from analytic.trajectory import Trajectory


__all__ = ["DrakePlant", "simulate_closed_loop_drake", "convergence"]


class DrakePlant:
    """The Drake robot as a closed-loop plant (see the module doc).

    Args:
        sc: the closed-loop scenario (its initial heading).
        p: parameters of the run.
        dt: Drake's discrete step [s].
        n_steps: steps of the run (the buffers' size).
        physics: ``paper`` or ``real`` (:func:`diffbot_mj.drake._sim.build`).
        contact: ``solver`` or ``law``; None: that build's default (the law under ``real``).
        settle_time: seconds at rest on the floor before t = 0 [s].
    """

    def __init__(self, sc: ClosedLoopScenario, p: Params, dt: float, n_steps: int, physics: str = "paper",
                 contact: str | None = None, settle_time: float = 0.5):
        from . import _sim as drake_sim
        from ..simulation import ALL_COLUMNS

        self.t_wall = time.perf_counter()
        self._ds = drake_sim
        self.robot = drake_sim.build(p, dt, physics, contact)
        self.s = drake_sim.Session(self.robot)
        drake_sim.settle(self.s, sc.alpha0, settle_time)
        self.p, self.dt, self.n, self.physics, self.contact = p, dt, n_steps, physics, self.robot.contact
        self.col = {c: k for k, c in enumerate(ALL_COLUMNS)}
        self.columns = ALL_COLUMNS
        self.data = np.full((n_steps + 1, len(ALL_COLUMNS)), np.nan)
        self.k = 0
        j = self.robot.joints
        self.wq = (j["left"].position_start(), j["right"].position_start())
        self.diverged_at = None
        self.diverged_why = self.diverged_cause = None

    def measure(self):
        q, v = self.s.state()
        i = self.s.currents()
        g, wv = self.p.p_G, self.s.wheel_v
        return (float(i[0]), float(i[1]), g * float(v[wv[0]]), g * float(v[wv[1]]), g * float(q[self.wq[0]]),
                g * float(q[self.wq[1]]))

    def pose(self):
        q, _ = self.s.state()
        R = self._ds.rotation(q[self.s.q0:self.s.q0 + 4])
        return (float(q[self.s.q0 + 4]), float(q[self.s.q0 + 5]), math.atan2(R[1, 0], R[0, 0]))

    def _step(self, u) -> bool:
        """Record row k (the state at t_k, the duty of the step from t_k), then take Drake's step from t_k."""
        s, col, k = self.s, self.col, self.k
        row = self.data[k]
        q, v = s.state()
        row[col["t"]] = k * self.dt
        row[col["u_L"]], row[col["u_P"]] = u
        self._ds.record_state(s, row, col, q, v, s.currents())
        s.set_duty(u)
        # to the middle of the step, as simulate_drake does (the periodic update at t_k is handled in this call)
        s.advance((k + 0.5) * self.dt)
        self._ds.record_contacts(s, row, col)
        if not np.all(np.isfinite(row[[col["v_B"], col["omega_B"], col["i_L"], col["i_P"]]])):
            self.diverged_at, self.diverged_why, self.diverged_cause = k * self.dt, "non-finite state", "non_finite"
            return False
        self.k = k + 1
        return True

    def hold(self, u, n):
        u = (float(u[0]), float(u[1]))
        for _ in range(min(n, self.n - self.k)):
            if not self._step(u):
                return False
        return True

    def finish(self, u_last):
        if self.diverged_at is None:
            self._step((float(u_last[0]), float(u_last[1])))      # the last row (and its step's contact loads)
            n = self.k
        else:
            n = self.k + 1
        data = self.data[:n].copy()
        col = self.col
        data[:, col["alpha"]] = np.unwrap(data[:, col["alpha"]])
        stalled_at = self._ds.sap_stall(data, col, self.dt)
        notes = list(self.robot.notes)
        if stalled_at is not None:
            notes.append(f"SAP stalled from t = {stalled_at:.6g} s: the wheel speeds and v_B stop changing (bit for "
                         f"bit, {self._ds.STALL_STEPS} steps) while the currents still do (docs/limits.md section 10)")
        from importlib.metadata import version

        return Trajectory(data, self.columns, {
            "model": "drake", "dt": self.dt, "physics": self.physics, "contact": self.contact,
            "outrigger": self.robot.outrigger, "params": self.p.as_dict(), "notes": notes, "drake": version("drake"),
            "diverged_at": self.diverged_at, "diverged_why": self.diverged_why,
            "diverged_cause": self.diverged_cause, "warnings": {},
            "contact_approximation": "sap", "stalled_at": stalled_at, "wall_s": time.perf_counter() - self.t_wall})


def simulate_closed_loop_drake(sc: ClosedLoopScenario, params: Params = PAPER, dt: float = DEFAULT_DT,
                               physics: str = "paper", contact: str | None = None, t_end: float | None = None,
                               **controller_options) -> ClosedLoopRun:
    """Run the closed-loop scenario ``sc`` on the Drake robot.

    Args:
        sc: the closed-loop scenario.
        params: the physical parameters (the scenario's replace theirs).
        dt: the time step [s]; the controller's sample period T_s must be a whole multiple of it.
        physics: ``paper`` | ``real``.
        contact: as :func:`diffbot_mj.drake.build`.
        t_end: the run's length [s]; None: the scenario's.
        **controller_options: passed to the controller (``analytic.closedloop.Controller``).

    Returns:
        The run: the robot's trajectory and the controller's log.

    Raises:
        DrakeMissing: without pydrake.
        ControlError: ``T_s`` not a whole multiple of ``dt``.
    """
    p = sc.params(params)
    T = sc.t_end if t_end is None else float(t_end)
    check_sample_period(p.T_s, dt)
    n = int(round(T / dt))
    plant = DrakePlant(sc, p, dt, n, physics, contact)
    res = run(plant, Controller(sc, p, **controller_options), T, dt)
    res.trajectory.meta["scenario"] = sc.name
    return res


def convergence(sc: ClosedLoopScenario, params: Params = PAPER, dt: float = DEFAULT_DT, t_end: float = 3.0,
                **controller_options) -> dict:
    """Drake's closed loop at dt and dt/2 against the rigid model's closed loop at dt (its RK4 error ~1e-8).

    T_s must be a whole multiple of dt / 2.

    Args:
        sc: the closed-loop scenario.
        params: the parameters.
        dt: the coarse step [s] (the fine one is dt / 2).
        t_end: the runs' length [s].
        **controller_options: passed to both simulators' closed loops (pose source, encoder counts, anti-windup).

    Returns:
        Per signal (and contact point) :func:`analytic.integration_error.richardson`'s ``coarse``,
        ``fine`` and ``extrapolated`` (2 y(dt/2) - y(dt)) errors, relative to the signal's peak (points in m;
        omega_B of a straight line, zero by symmetry, relative to r_G max|omega_L| / track), with the
        observed ``order`` log2(coarse / fine) (1 for a first-order step); and ``path`` the same for B's
        position [m].
    """
    coarse = simulate_closed_loop_drake(sc, params, dt=dt, t_end=t_end, **controller_options).trajectory
    fine = simulate_closed_loop_drake(sc, params, dt=0.5 * dt, t_end=t_end, **controller_options).trajectory
    ref = simulate_closed_loop(sc, params, model="rigid", dt=dt, t_end=t_end, **controller_options).trajectory
    out = richardson(coarse, fine, ref)
    n = min(len(coarse.t), (len(fine.t) + 1) // 2, len(ref.t))
    p = sc.params(params)
    floor = p.r_G * float(np.max(np.abs(ref["omega_L"][:n]))) / p.track
    if float(np.max(np.abs(ref["omega_B"][:n]))) < 1e-6 * floor:
        # omega_B zero by symmetry (a straight line): measured against what the wheel speeds would give it
        # (comparison.signal_errors' scale), not its own peak of rounding errors
        c, f, r = coarse["omega_B"][:n], fine["omega_B"][:2 * n - 1:2], ref["omega_B"][:n]
        out["omega_B"] = {k: float(np.max(np.abs(y - r))) / floor for k, y in
                          (("coarse", c), ("fine", f), ("extrapolated", 2.0 * f - c))}
    xy = {k: np.column_stack([tr["x_B"], tr["y_B"]]) for k, tr in (("c", coarse), ("r", ref))}
    f = np.column_stack([fine["x_B"], fine["y_B"]])[:2 * n - 1:2]
    c, r = xy["c"][:n], xy["r"][:n]
    out["path"] = {k: float(np.max(np.hypot(*(y - r).T))) for k, y in
                   (("coarse", c), ("fine", f), ("extrapolated", 2.0 * f - c))}
    for v in out.values():
        v["order"] = math.log2(v["coarse"] / v["fine"]) if v["fine"] > 0 and v["coarse"] > 0 else float("nan")
    return out
