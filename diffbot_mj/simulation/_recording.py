"""Recording a run through MuJoCo's own C paths: ``mujoco.rollout`` plus sensors.

The Python-per-step recorder (``mj_forward`` and a contact loop every step) cost
about 40 us per step, most of a run's time. Here the robot is rolled out in
chunks by ``mujoco.rollout`` (no Python per step) and every recorded quantity
comes from the returned state or from sensors added to the model:

* state (time, qpos, qvel, act): the currents, motor speeds, pose, v_B, omega_B;
* one ``contact`` sensor per wheel/caster-floor pair (found, force in the contact
  frame, position) and one over all contacts (found: to count the others);
* ``framepos`` of site B and ``framepos``/``framelinvel``/``frameangvel`` of each
  wheel and the caster body (its inertial frame), for the slip speed at the contact.

Timing: rollout returns the state AFTER each step and the sensordata computed
at the START of that step (inside its mj_forward, with that step's control).
Sample k (time t_k) therefore takes the state from the initial state (k = 0) or
the previous step's output, and the sensors from step k itself; n samples need
n + 1 steps (the last step's state is discarded). This is exactly what the
per-step recorder saw after ``mj_forward`` at t_k with the control of step k.

Chunks carry the solver's warmstart across (``initial_warmstart``), so a
chunked rollout is bit-identical to stepping: tested against the per-step path.
"""

from __future__ import annotations

import math


import mujoco
import numpy as np
from mujoco import rollout

from ..stageclock import stage


__all__ = ["add_sensors", "Recorder", "first_anomaly", "speed_bound", "RUNAWAY_MARGIN",
           "runaway_text", "RESETTING_WARNINGS", "warning_cause"]


_CONTACT_DATA = 1 | 2 | 16          # mjtConDataField bits: found, force, pos
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: simulated steps per rollout call: the streaming log and the divergence checks see results per chunk
CHUNK_STEPS = 2000

_CONTACT_GEOMS = {"L": "left_wheel_collision", "P": "right_wheel_collision", "K": "caster_collision",
                  "K2": "outrigger_collision"}
_BODIES = {"L": "left_wheel", "P": "right_wheel", "K": "caster"}


def add_sensors(spec: mujoco.MjSpec) -> None:
    """Add the recording sensors to a finished robot spec (``build_model(spec_hook=...)``).

    Contact sensors of each wheel, the caster and the outrigger with the floor (those the spec has) and
    of all contacts, B's position, and the position, linear and angular velocity of both wheels and the
    caster.

    Args:
        spec: the robot's spec, changed in place.
    """
    names = {g.name for g in spec.geoms}
    for key, geom in _CONTACT_GEOMS.items():
        if geom not in names:
            continue
        spec.add_sensor(name=f"rec_contact_{key}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=geom, reftype=mujoco.mjtObj.mjOBJ_GEOM,
                        refname="floor", intprm=[_CONTACT_DATA, 0, 1])
    spec.add_sensor(name="rec_contact_all", type=mujoco.mjtSensor.mjSENS_CONTACT, intprm=[1, 0, 1])
    spec.add_sensor(name="rec_B", type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="B")
    for key, body in _BODIES.items():
        for kind, t in (("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS), ("linvel", mujoco.mjtSensor.mjSENS_FRAMELINVEL),
                        ("angvel", mujoco.mjtSensor.mjSENS_FRAMEANGVEL)):
            spec.add_sensor(name=f"rec_{kind}_{key}", type=t, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=body)


def _adr(m: mujoco.MjModel, name: str) -> int | None:
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
    return None if i < 0 else int(m.sensor_adr[i])


def _quat2mat(q: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) -> (n, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)


class Recorder:
    """Rolls a settled robot forward in chunks and fills the runner's columns.

    Args:
        bm: the BuiltModel (compiled with :func:`add_sensors`).
        d: its data, settled (the initial state of the run).
        columns: the runner's column names (analytic.COLUMNS + EXTRA).
    """

    def __init__(self, bm, d: mujoco.MjData, columns: tuple[str, ...]):
        self.bm, self.d, self.m = bm, d, bm.model
        self.col = {c: k for k, c in enumerate(columns)}
        self.ncol = len(columns)
        m, ids = self.m, bm.ids
        self.nstate = mujoco.mj_stateSize(m, _STATE)
        self.o_qpos, self.o_qvel, self.o_act = 1, 1 + m.nq, 1 + m.nq + m.nv
        self.act_adr = (int(m.actuator_actadr[ids["act_L"]]), int(m.actuator_actadr[ids["act_P"]]))
        self.gear = (float(m.actuator_gear[ids["act_L"], 0]), float(m.actuator_gear[ids["act_P"], 0]))
        self.dof = (int(m.jnt_dofadr[ids["jnt_L"]]), int(m.jnt_dofadr[ids["jnt_P"]]))
        self.s_contact = {k: _adr(m, f"rec_contact_{k}") for k in _CONTACT_GEOMS}
        self.s_all = _adr(m, "rec_contact_all")
        self.s_B = _adr(m, "rec_B")
        self.s_body = {k: {kind: _adr(m, f"rec_{kind}_{k}") for kind in ("pos", "linvel", "angvel")} for k in _BODIES}
        if self.s_B is None or self.s_all is None:
            raise ValueError("the model has no recording sensors: build it with spec_hook=add_sensors")

    def initial_state(self) -> np.ndarray:
        s = np.empty(self.nstate)
        mujoco.mj_getState(self.m, self.d, s, _STATE)
        return s

    def run_chunk(self, state0: np.ndarray, warm0: np.ndarray, ctrl: np.ndarray):
        """Roll ``len(ctrl)`` steps from ``state0``; returns (states, sensordata, warmstart after)."""
        with stage("physics"):
            st, sd = rollout.rollout(self.m, self.d, state0[None], ctrl[None], initial_warmstart=warm0[None])
        return st[0], sd[0], self.d.qacc_warmstart.copy()

    def fill(self, rows: np.ndarray, states: np.ndarray, sens: np.ndarray) -> None:
        """Fill ``rows`` (k, ncol) from the states AT each sample (k, nstate) and its sensors (k, nsensordata)."""
        c = self.col
        qpos = states[:, self.o_qpos:self.o_qpos + self.m.nq]
        qvel = states[:, self.o_qvel:self.o_qvel + self.m.nv]
        act = states[:, self.o_act:self.o_act + self.m.na]
        R = _quat2mat(qpos[:, 3:7])
        hx, hy = R[:, 0, 0], R[:, 1, 0]
        nh = np.hypot(hx, hy)
        hx, hy = hx / nh, hy / nh
        rows[:, c["i_L"]] = act[:, self.act_adr[0]]
        rows[:, c["i_P"]] = act[:, self.act_adr[1]]
        rows[:, c["omega_L"]] = self.gear[0] * qvel[:, self.dof[0]]
        rows[:, c["omega_P"]] = self.gear[1] * qvel[:, self.dof[1]]
        rows[:, c["v_B"]] = qvel[:, 0] * hx + qvel[:, 1] * hy
        rows[:, c["omega_B"]] = np.einsum("ij,ij->i", R[:, 2, :], qvel[:, 3:6])
        rows[:, c["alpha"]] = np.arctan2(hy, hx)
        B = sens[:, self.s_B:self.s_B + 3]
        rows[:, c["x_B"]], rows[:, c["y_B"]], rows[:, c["z_B"]] = B[:, 0], B[:, 1], B[:, 2]
        rows[:, c["tilt"]] = np.arctan2(np.hypot(R[:, 2, 0], R[:, 2, 1]), R[:, 2, 2])
        rows[:, c["pitch"]] = np.arctan2(R[:, 2, 0], R[:, 2, 2])
        rows[:, c["roll"]] = np.arctan2(R[:, 2, 1], R[:, 2, 2])
        found_total = sens[:, self.s_all]
        ours = np.zeros(len(rows))
        for key in ("L", "P", "K"):
            a = self.s_contact[key]
            found = sens[:, a] > 0
            ours += sens[:, a]
            fn = np.where(found, sens[:, a + 1], 0.0)
            ft = np.hypot(sens[:, a + 2], sens[:, a + 3])
            pos = sens[:, a + 4:a + 7]
            for j, axis in enumerate("xyz"):
                rows[:, c[f"{axis}_{key}"]] = np.where(found, pos[:, j], np.nan)
            rows[:, c[f"N_{key}"]] = fn
            if key in ("L", "P"):
                with np.errstate(divide="ignore", invalid="ignore"):
                    fd = np.where(fn > 0, ft / np.where(fn > 0, fn, 1.0), np.where(found & (ft > 0), np.inf, 0.0))
                rows[:, c[f"fd_{key}"]] = np.where(found, fd, 0.0)
            b = self.s_body[key]
            xi = sens[:, b["pos"]:b["pos"] + 3]
            v = sens[:, b["linvel"]:b["linvel"] + 3]
            w = sens[:, b["angvel"]:b["angvel"] + 3]
            r = pos - xi
            vx = v[:, 0] + w[:, 1] * r[:, 2] - w[:, 2] * r[:, 1]
            vy = v[:, 1] + w[:, 2] * r[:, 0] - w[:, 0] * r[:, 2]
            rows[:, c[f"slip_{key}"]] = np.where(found, np.hypot(vx, vy), 0.0)
        a2 = self.s_contact.get("K2")
        if a2 is not None:
            ours += sens[:, a2]
            rows[:, c["N_K2"]] = np.where(sens[:, a2] > 0, sens[:, a2 + 1], 0.0)
        else:
            rows[:, c["N_K2"]] = 0.0
        rows[:, c["n_other_contacts"]] = found_total - ours


#: a run whose chassis moves faster than this many times :func:`speed_bound` has run away: far outside what
#: the motors and a fall produce, far below what a diverging integrator reaches
RUNAWAY_MARGIN = 10.0


def speed_bound(p) -> float:
    """The fastest speed of B this robot's physics explains [m/s].

    The wheels' no-load rim speed U_0 / K * r_G plus the free-fall speed from the wheel radius,
    sqrt(2 g r) (tipping over).

    Args:
        p: the robot's :class:`analytic.Params`.

    Returns:
        The bound [m/s].
    """
    return p.U_0 / p.K * p.r_G + math.sqrt(2 * p.g * p.r)


#: the warnings after which MuJoCo's mj_check* reset the state (time back to 0, the pose to qpos0)
RESETTING_WARNINGS = frozenset({"mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC"})


def warning_cause(names) -> str:
    """A run's cause (:data:`diffbot_mj.checks.CAUSES`) from the names of MuJoCo's warnings it raised.

    ``diverged`` if one of them reset the state (:data:`RESETTING_WARNINGS`), else ``mujoco_warning``.

    Args:
        names: the names of the warnings raised (e.g. ``mjWARN_BADQACC``).

    Returns:
        ``diverged`` or ``mujoco_warning``.
    """
    return "diverged" if RESETTING_WARNINGS & set(names) else "mujoco_warning"


def first_anomaly(states: np.ndarray, t_expected: np.ndarray, o_qvel: int, vmax: float,
                  nq: int, nv: int, na: int) -> tuple[int | None, str | None, str | None]:
    """The first output row of a chunk that cannot be trusted, its cause and why (vectorized over the chunk).

    Args:
        states: (k, nstate) rollout output (state after each step).
        t_expected: (k,) the time each row should have [s].
        o_qvel: the column of ``states`` where qvel starts (its first three: the chassis' linear velocity).
        vmax: the runaway speed [m/s]: a larger chassis velocity component is a divergence.
        nq: the model's number of generalized positions.
        nv: its number of degrees of freedom.
        na: its number of actuator activations.

    Returns:
        ``(row, cause, why)``: the cause ``non_finite`` (a NaN or infinity) or ``diverged`` (MuJoCo reset the
        state, a runaway speed) of :data:`diffbot_mj.checks.CAUSES`; ``(None, None, None)`` when every row
        can be trusted.
    """
    core = states[:, :1 + nq + nv + na]
    bad_finite = ~np.all(np.isfinite(core), axis=1)
    dt = t_expected[1] - t_expected[0] if len(t_expected) > 1 else 1.0
    bad_time = np.abs(states[:, 0] - t_expected) > 0.5 * abs(dt)
    speed = np.max(np.abs(np.nan_to_num(states[:, o_qvel:o_qvel + 3], nan=0.0)), axis=1)
    bad_speed = speed > vmax
    bad = bad_finite | bad_time | bad_speed
    if not np.any(bad):
        return None, None, None
    j = int(np.argmax(bad))
    if bad_finite[j]:
        return j, "non_finite", "non-finite state (NaN/Inf in qpos, qvel or currents)"
    if bad_time[j]:
        prev = t_expected[j] - dt
        return j, "diverged", f"MuJoCo reset its state (time went from {prev:.6g} s to {states[j, 0]:.6g} s)"
    return j, "diverged", runaway_text(speed[j], vmax)


def runaway_text(speed: float, vmax: float) -> str:
    """Why a run stopped at a chassis speed [m/s] above ``vmax`` = :data:`RUNAWAY_MARGIN` x :func:`speed_bound`.

    Args:
        speed: the chassis speed reached [m/s].
        vmax: the runaway speed [m/s].

    Returns:
        The sentence.
    """
    return (f"chassis speed {speed:.3g} m/s exceeds {vmax:.3g} m/s, {RUNAWAY_MARGIN:g}x the fastest speed "
            "the robot's physics explains (a jump no physics explains)")
