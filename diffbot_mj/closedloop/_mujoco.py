"""The designed controller in the loop with the MuJoCo robot (the native plugin motor).

:class:`MujocoPlant` implements :class:`analytic.closedloop.Plant`: between two
samples of the controller the robot runs T_s / dt steps in one ``mujoco.rollout``
call (no Python per step; the duty written into the plugin's control input is
held), the states and sensors of every step go into preallocated buffers, and
the recording (:class:`diffbot_mj.simulation.Recorder`) and the divergence checks
run on those buffers every :data:`diffbot_mj.simulation.CHUNK_STEPS` steps and at
the end, exactly as the open-loop runner does. The controller reads what a real
robot measures from the state after the block: both motor currents (the plugin's
activations), the motor speeds and motor angles (the wheel joints times the gear).
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from analytic.closedloop import LOG_COLUMNS, ClosedLoopRun, Controller, run
from analytic.control import check_sample_period, step_metrics
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR
from analytic.params import PAPER, Params
from analytic.scenarios import ClosedLoopScenario
from analytic import Trajectory

from .. import simulation
from ..robot import build_model
from ..simulation import ALL_COLUMNS, mujoco_warnings, settle, warnings_of


__all__ = ["MujocoPlant", "simulate_closed_loop", "STEP_SIGNAL", "scores"]


class MujocoPlant:
    """The MuJoCo robot as a closed-loop plant (see the module doc).

    Args:
        sc: the closed-loop scenario (its initial heading).
        p: the parameters (the scenario's geometry applied).
        dt: the physics step [s].
        n_steps: the run's steps (the buffers hold n_steps + 1 rows).
        integrator: the MuJoCo integrator.
        physics: the physics variant of the robot, ``paper`` | ``real``.
        settle_time: the rest settling before the run [s].
        model_kwargs: more keyword arguments of :func:`diffbot_mj.build_model`; None: none.

    Raises:
        ValueError: the model's site B is not on the free-floating chassis body.
    """

    def __init__(self, sc: ClosedLoopScenario, p: Params, dt: float, n_steps: int, integrator: str, physics: str,
                 settle_time: float = 0.5, model_kwargs: dict | None = None):
        self.bm = build_model(p, dt=dt, integrator=integrator, motor="plugin", physics=physics,
                              spec_hook=simulation.add_sensors, **(model_kwargs or {}))
        self.p, self.dt, self.n = p, dt, n_steps
        m = self.m = self.bm.model
        self.d = mujoco.MjData(m)
        settle(self.bm, self.d, sc.alpha0, settle_time)
        self.settle_warnings = warnings_of(self.d)
        for w in range(len(self.d.warning)):
            self.d.warning[w].number = 0
        self.rec = simulation.Recorder(self.bm, self.d, ALL_COLUMNS)
        self.state = self.rec.initial_state()
        self.warm = self.d.qacc_warmstart.copy()
        nst, nsd = self.state.size, m.nsensordata
        # row j: the state AT step j's start and the sensors of step j (recording's convention)
        self.ST = np.empty((n_steps + 1, nst))
        self.SD = np.empty((n_steps + 1, nsd))
        self.OUT = np.empty((n_steps + 1, nst))          # the state after step j
        self.U = np.zeros((n_steps + 1, 2))
        self.k = 0
        self.checked = 0
        ids = self.bm.ids
        self.aL, self.aP = ids["act_L"], ids["act_P"]
        o_q, o_v, o_a = self.rec.o_qpos, self.rec.o_qvel, self.rec.o_act
        self.i_idx = (o_a + self.rec.act_adr[0], o_a + self.rec.act_adr[1])
        self.w_idx = (o_v + self.rec.dof[0], o_v + self.rec.dof[1])
        self.f_idx = (o_q + int(m.jnt_qposadr[ids["jnt_L"]]), o_q + int(m.jnt_qposadr[ids["jnt_P"]]))
        self.gear = self.rec.gear
        site = ids["site_B"]
        if int(m.site_bodyid[site]) != int(m.jnt_bodyid[0]):
            raise ValueError("site B is not on the free-floating chassis body")
        self.site_local = m.site_pos[site].copy()
        self.ctrl = np.zeros((1, n_steps + 1, m.nu))
        # one persistent rollout object: the module function builds and closes one per call
        self.roller = rollout.Rollout(nthread=0)
        self.models, self.datas = [m], [self.d]
        self.vmax = simulation.RUNAWAY_MARGIN * simulation.speed_bound(p)
        self.diverged_at = None
        self.diverged_why = self.diverged_cause = None
        self.warn_total = 0

    def measure(self):
        s, g = self.state, self.gear
        return (float(s[self.i_idx[0]]), float(s[self.i_idx[1]]), g[0] * float(s[self.w_idx[0]]),
                g[1] * float(s[self.w_idx[1]]), g[0] * float(s[self.f_idx[0]]), g[1] * float(s[self.f_idx[1]]))

    def pose(self):
        o = self.rec.o_qpos
        w, x, y, z = self.state[o + 3:o + 7]
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]])
        B = self.state[o:o + 2] + R @ self.site_local          # site B on the chassis (the free joint's body)
        return (float(B[0]), float(B[1]), float(np.arctan2(R[1, 0], R[0, 0])))

    def hold(self, u, n):
        k = self.k
        if k + n > self.n:
            n = self.n - k
        if n <= 0:
            return True
        ctrl = self.ctrl[:, k:k + n]
        ctrl[0, :, self.aL] = u[0]
        ctrl[0, :, self.aP] = u[1]
        st = self.OUT[k:k + n][None]
        sd = self.SD[k:k + n][None]
        # skip_checks: the shapes are this plant's own buffers (sized in __init__)
        self.roller.rollout(self.models, self.datas, self.state[None], ctrl, initial_warmstart=self.warm[None],
                            state=st, sensordata=sd, skip_checks=True, nstep=n)
        self.ST[k] = self.state
        self.ST[k + 1:k + n] = self.OUT[k:k + n - 1]
        self.U[k:k + n] = u
        self.state = self.OUT[k + n - 1].copy()
        self.warm = self.d.qacc_warmstart.copy()
        self.k = k + n
        if self.k - self.checked >= simulation.CHUNK_STEPS or self.k == self.n:
            return self._check()
        return True

    def _check(self) -> bool:
        k0, k1 = self.checked, self.k
        texp = (np.arange(k0, k1) + 1) * self.dt
        j, cause, why = simulation.first_anomaly(self.OUT[k0:k1], texp, self.rec.o_qvel, self.vmax, self.m.nq,
                                                self.m.nv, self.m.na)
        wt = sum(int(w.number) for w in self.d.warning)
        if wt != self.warn_total and j is None:
            j, cause = k1 - k0 - 1, simulation.warning_cause(warnings_of(self.d))
            why = "MuJoCo warning " + ", ".join(f"{a} (x{b})" for a, b in warnings_of(self.d).items())
        self.warn_total = wt
        self.checked = k1
        if j is not None:
            self.diverged_at = (k0 + j + 1) * self.dt
            self.diverged_why, self.diverged_cause = why, cause
            self.k = k0 + j + 1
            return False
        return True

    def finish(self, u_last):
        if self.diverged_at is None:
            # the last sample's sensors need one more step (its result is not recorded)
            k = self.k
            ctrl = np.zeros((1, 1, self.m.nu))
            ctrl[0, 0, self.aL], ctrl[0, 0, self.aP] = u_last
            st, sd = self.roller.rollout(self.m, self.d, self.state[None], ctrl, initial_warmstart=self.warm[None])
            self.ST[k], self.SD[k], self.U[k] = self.state, sd[0, 0], u_last
            n = k + 1
        else:
            n = self.k
        self.roller.close()
        data = np.full((n, len(ALL_COLUMNS)), np.nan)
        self.rec.fill(data, self.ST[:n], self.SD[:n])
        c = {name: i for i, name in enumerate(ALL_COLUMNS)}
        data[:, c["t"]] = np.arange(n) * self.dt
        data[:, c["u_L"]], data[:, c["u_P"]] = self.U[:n, 0], self.U[:n, 1]
        a = data[:, c["alpha"]]
        data[:, c["alpha"]] = np.unwrap(a)

        return Trajectory(data, ALL_COLUMNS, {
            "model": "mujoco", "dt": self.dt, "motor": "plugin", "physics": self.bm.physics,
            "params": self.p.as_dict(), "warnings": warnings_of(self.d), "settle_warnings": self.settle_warnings,
            "diverged_at": self.diverged_at, "diverged_why": self.diverged_why,
            "diverged_cause": self.diverged_cause, "notes": list(self.bm.notes),
            "mujoco": mujoco.__version__, "contact_timeconst": self.bm.contact_timeconst,
            "contact": self.bm.contact, "integrator": str(self.m.opt.integrator)})


def simulate_closed_loop(sc: ClosedLoopScenario, params: Params = PAPER, dt: float = DEFAULT_DT,
                         integrator: str = DEFAULT_INTEGRATOR, physics: str = "paper", t_end: float | None = None,
                         model_kwargs: dict | None = None, **controller_options) -> ClosedLoopRun:
    """Run the closed-loop scenario ``sc`` on the MuJoCo robot (native plugin motor).

    The controller runs at its sample period T_s; MuJoCo rolls out T_s between samples.

    Args:
        sc: the closed-loop scenario.
        params: the physical parameters (the scenario's replace theirs).
        dt: the time step [s]; the controller's sample period T_s must be a whole multiple of it.
        integrator: MuJoCo's integrator.
        physics: ``paper`` | ``real``.
        t_end: the run's length [s]; None: the scenario's.
        model_kwargs: more keyword arguments of the robot's build (``robot.build_model``); None: none.
        **controller_options: passed to the controller (``analytic.closedloop.Controller``).

    Returns:
        The run: the robot's trajectory (its ``meta`` with the scenario and integrator) and the controller's log.

    Raises:
        ControlError: ``T_s`` not a whole multiple of ``dt``.
    """
    p = sc.params(params)
    T = sc.t_end if t_end is None else float(t_end)
    check_sample_period(p.T_s, dt)
    n = int(round(T / dt))
    with mujoco_warnings():
        plant = MujocoPlant(sc, p, dt, n, integrator, physics, model_kwargs=model_kwargs)
        res = run(plant, Controller(sc, p, **controller_options), T, dt)
    res.trajectory.meta["scenario"] = sc.name
    res.trajectory.meta["integrator"] = integrator
    return res


#: The signal each step scenario is about, and its index in (v_B, omega_B).
STEP_SIGNAL = {"step_v": ("v_B", 0), "step_w": ("omega_B", 1)}


def _f(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def scores(res: ClosedLoopRun, sc: ClosedLoopScenario, p: Params) -> dict:
    """Tracking, effort, saturation and odometry of one closed-loop run (JSON-ready).

    Tracking error of B (ground truth) against the reference at the controller's samples: position
    (Euclidean, RMS and max [m]) and heading (wrapped, RMS and max [rad]), except for a velocity-only
    scenario; for a step, the stepped signal's rise, overshoot and settling and the other signal's peak.
    Effort: RMS duty and the integral of
    |u_L| + |u_P| [s]; time in saturation [s]; odometry drift: the odometry pose against ground truth.

    Args:
        res: the closed-loop run (its trajectory, controller log and design).
        sc: its scenario (whether it is a velocity step, its reference).
        p: its physical parameters.

    Returns:
        ``{"samples", "t_end" [s], "tracking", "odometry_drift"`` (not for a velocity-only scenario)
        ``, "effort", "saturation"}``, and ``"step"`` (the step metrics) for a step scenario.
    """
    tr, L = res.trajectory, res.log
    n = len(L)
    sub = int(round(res.design.T_s / tr.meta["dt"]))
    idx = np.arange(n) * sub
    idx = idx[idx < len(tr.t)]
    n = len(idx)
    col = res.col
    out: dict = {"samples": int(n), "t_end": float(L[n - 1, 0]) if n else 0.0}
    if not sc.velocity_only:
        ex = tr["x_B"][idx] - col("x_ref")[:n]
        ey = tr["y_B"][idx] - col("y_ref")[:n]
        e = np.hypot(ex, ey)
        ea = np.remainder(tr["alpha"][idx] - col("alpha_ref")[:n] + np.pi, 2 * np.pi) - np.pi
        out["tracking"] = {"position_rms": _f(np.sqrt(np.mean(e ** 2))), "position_max": _f(np.max(e)),
                           "t_position_max": float(L[int(np.argmax(e)), 0]),
                           "heading_rms": _f(np.sqrt(np.mean(ea ** 2))), "heading_max": _f(np.max(np.abs(ea))),
                           "final_position": _f(e[-1])}
        do = np.hypot(tr["x_B"][idx] - col("x_odo")[:n], tr["y_B"][idx] - col("y_odo")[:n])
        da = np.abs(tr["alpha"][idx] - col("alpha_odo")[:n])
        out["odometry_drift"] = {"position_max": _f(np.max(do)), "position_final": _f(do[-1]),
                                 "heading_max": _f(np.max(da)), "heading_final": _f(da[-1])}
    u = L[:n, [LOG_COLUMNS.index("u_L"), LOG_COLUMNS.index("u_P")]]
    T = res.design.T_s
    out["effort"] = {"u_rms": _f(np.sqrt(np.mean(u ** 2))), "u_abs_integral": _f(np.sum(np.abs(u)) * T),
                     "u_peak_free": _f(np.max(np.abs(L[:n, [LOG_COLUMNS.index("u_L_free"),
                                                            LOG_COLUMNS.index("u_P_free")]])))}
    out["saturation"] = {"time": float(np.sum(col("saturated")[:n]) * T), "fraction": _f(np.mean(col("saturated")[:n]))}
    if sc.name in STEP_SIGNAL:
        name, j = STEP_SIGNAL[sc.name]
        r = sc.reference.at(0.0)[3 + j]
        out["step"] = {"signal": name, "step": r, **step_metrics(tr.t, tr[name], r).as_dict(),
                       "other_peak": _f(np.max(np.abs(tr["omega_B" if j == 0 else "v_B"])))}
    return out
