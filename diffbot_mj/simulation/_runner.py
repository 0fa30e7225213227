"""Run one of the paper's scenarios on the MuJoCo robot and record it like the analytic models.

The contact points x_L ... y_K are MuJoCo's ACTUAL contacts (``d.contact[i].pos``
of the wheel-floor and caster-floor contacts), not computed from the pose.

Inputs: the control of step k (from t_k to t_k + dt) is u(t_k + dt/2), i.e. the
value of the analytic zero-order-hold segment that contains the step (the
scenarios' input edges all lie on the grid). The recorded u at sample k is the
control of the step that starts there, the last sample repeats the last step's,
exactly as analytic.simulate records its ZOH input.

Initial condition ("at rest"): the robot is put at B = (0, 0), heading alpha0,
wheels on the ground, and allowed to settle on its soft contacts with zero input
for ``settle`` seconds; then the horizontal pose is set back exactly to
(0, 0, alpha0) (keeping the settled height, roll and pitch), every velocity and
current is zeroed and the clock starts at t = 0.
"""

from __future__ import annotations

import contextlib
import logging
import math

import mujoco
import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR
from analytic import PAPER, COLUMNS, Params, Trajectory, get_scenario
from analytic.conventions import MUJOCO_COLUMNS
from analytic.inputs import as_input, segments
from analytic.scenarios import Scenario

from . import _recording as recording
from ..robot import LAW_SETTLE_RATE, BuiltModel, build_model
from ..motors import MotorHandler, motor_callbacks


__all__ = ["CONTACTS", "EXTRA", "ALL_COLUMNS", "scenario_controls", "settle", "log_mujoco_warning", "mujoco_warnings",
           "warnings_of", "simulate_scenario"]


CONTACTS = ("L", "P", "K")
EXTRA = MUJOCO_COLUMNS
ALL_COLUMNS = COLUMNS + EXTRA



def _quat_yaw(a: float) -> np.ndarray:
    return np.array([math.cos(0.5 * a), 0.0, 0.0, math.sin(0.5 * a)])


def _as_scenario(scenario) -> Scenario:
    return get_scenario(scenario) if isinstance(scenario, str) else scenario


def scenario_controls(sc: Scenario, n: int, dt: float) -> tuple[np.ndarray, list[str]]:
    """(n+1, 2) duty of each step (row k: step from t_k), and notes on off-grid edges.

    Args:
        sc: the scenario (its inputs u_L, u_P).
        n: the number of steps.
        dt: the step [s].

    Returns:
        (U, notes): U (n+1, 2) the duties [1], each step's value taken at its midpoint; notes on input
        edges off the dt grid and on inputs that are not piecewise constant.
    """
    ins = (as_input(sc.u_L), as_input(sc.u_P))
    t = np.arange(n + 1) * dt
    mid = np.minimum(t + 0.5 * dt, n * dt - 0.5 * dt)
    U = np.stack([np.asarray(ins[0](mid), float).reshape(-1), np.asarray(ins[1](mid), float).reshape(-1)], axis=1)
    notes = []
    knots = segments(ins, 0.0, n * dt)[1:-1]
    off = knots[np.abs(knots / dt - np.round(knots / dt)) > 1e-9]
    if off.size:
        notes.append(f"inputs: {off.size} input edge(s) not on the dt grid (first at t = {off[0]} s); "
                     "MuJoCo holds the step's midpoint value there, the analytic ZOH switches exactly")
    if not (ins[0].piecewise_constant and ins[1].piecewise_constant):
        notes.append("inputs: not piecewise constant; MuJoCo samples them at step midpoints")
    return U, notes


def settle(bm: BuiltModel, d: mujoco.MjData, alpha0: float, seconds: float) -> None:
    """Put the robot at rest on the floor at B = (0, 0), heading alpha0 (see module doc).

    Args:
        bm: the built model.
        d: its data, reset and changed in place (time 0 after settling).
        alpha0: the heading [rad].
        seconds: how long the robot settles onto the floor [s], at the model's timestep.
    """
    m = bm.model
    mujoco.mj_resetData(m, d)
    p = bm.params
    d.qpos[0:3] = [0.0, 0.0, p.r]
    d.qpos[3:7] = _quat_yaw(alpha0)
    d.ctrl[:] = 0.0
    # under the contact law the velocities bleed (robot.LAW_SETTLE_RATE): its pitch mode would still swing
    decay = math.exp(-LAW_SETTLE_RATE * m.opt.timestep) if bm.contact == "law" else 1.0
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
        if decay != 1.0:
            d.qvel[:] *= decay
    q = d.qpos[3:7].copy()
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    psi = math.atan2(R[3], R[0])
    tilt = np.empty(4)
    mujoco.mju_mulQuat(tilt, _quat_yaw(-psi), q)
    newq = np.empty(4)
    mujoco.mju_mulQuat(newq, _quat_yaw(alpha0), tilt)
    d.qpos[0:2] = 0.0
    d.qpos[3:7] = newq / np.linalg.norm(newq)
    d.qvel[:] = 0.0
    d.act[:] = 0.0
    d.qacc_warmstart[:] = 0.0
    d.time = 0.0
    mujoco.mj_forward(m, d)


def _record(bm: BuiltModel, d: mujoco.MjData, row: np.ndarray, col: dict, fbuf: np.ndarray,
            vbuf: np.ndarray) -> None:
    m, ids = bm.model, bm.ids
    b = ids["chassis"]
    R = d.xmat[b].reshape(3, 3)
    hx, hy = R[0, 0], R[1, 0]
    nh = math.hypot(hx, hy)
    hx, hy = hx / nh, hy / nh
    v = d.qvel[0:3]
    wz = R[2] @ d.qvel[3:6]
    row[col["i_L"]] = d.act[m.actuator_actadr[ids["act_L"]]]
    row[col["i_P"]] = d.act[m.actuator_actadr[ids["act_P"]]]
    row[col["omega_L"]] = d.actuator_velocity[ids["act_L"]]
    row[col["omega_P"]] = d.actuator_velocity[ids["act_P"]]
    row[col["v_B"]] = v[0] * hx + v[1] * hy
    row[col["omega_B"]] = wz
    row[col["alpha"]] = math.atan2(hy, hx)
    sB = d.site_xpos[ids["site_B"]]
    row[col["x_B"]], row[col["y_B"]], row[col["z_B"]] = sB[0], sB[1], sB[2]
    # the angle between the chassis' up axis and the world's; atan2 stays accurate near 0
    # where acos(R22) loses half the digits (1e-8 rad of roundoff at tilt ~ 1e-7)
    row[col["tilt"]] = math.atan2(math.hypot(R[2, 0], R[2, 1]), R[2, 2])
    # roll about the heading, pitch about the axle (small-angle components of the up axis)
    row[col["pitch"]] = math.atan2(R[2, 0], R[2, 2])     # > 0: nose up
    row[col["roll"]] = math.atan2(R[2, 1], R[2, 2])      # > 0: left side up
    for k in CONTACTS:
        row[col[f"x_{k}"]] = np.nan
        row[col[f"y_{k}"]] = np.nan
        row[col[f"z_{k}"]] = np.nan
        row[col[f"N_{k}"]] = 0.0
        row[col[f"slip_{k}"]] = 0.0
    row[col["N_K2"]] = 0.0
    row[col["fd_L"]] = row[col["fd_P"]] = 0.0
    geom_key = {ids["geom_L"]: "L", ids["geom_P"]: "P", ids["geom_K"]: "K", ids["geom_K2"]: "K2"}
    bodies = {"L": ids["left_wheel"], "P": ids["right_wheel"], "K": ids["caster"]}
    other = 0
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = c.geom1, c.geom2
        if g1 == ids["floor"]:
            g = g2
        elif g2 == ids["floor"]:
            g = g1
        else:
            other += 1
            continue
        key = geom_key.get(g)
        if key is None:
            other += 1
            continue
        mujoco.mj_contactForce(m, d, i, fbuf)
        if key == "K2":
            row[col["N_K2"]] += fbuf[0]
            continue
        pos = c.pos
        row[col[f"x_{key}"]], row[col[f"y_{key}"]], row[col[f"z_{key}"]] = pos[0], pos[1], pos[2]
        row[col[f"N_{key}"]] = fbuf[0]
        if key in ("L", "P"):
            ft = math.hypot(fbuf[1], fbuf[2])
            row[col[f"fd_{key}"]] = ft / fbuf[0] if fbuf[0] > 0 else (np.inf if ft > 0 else 0.0)
        body = bodies[key]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, vbuf, 0)
        r = pos - d.xipos[body]
        w, lin = vbuf[0:3], vbuf[3:6]
        vx = lin[0] + w[1] * r[2] - w[2] * r[1]
        vy = lin[1] + w[2] * r[0] - w[0] * r[2]
        row[col[f"slip_{key}"]] = math.hypot(vx, vy)
    row[col["n_other_contacts"]] = other


_log = logging.getLogger("diffbot_mj")


def log_mujoco_warning(msg: str) -> None:
    """Log MuJoCo's warning text on the ``diffbot_mj`` logger (the default handler of :func:`mujoco_warnings`).

    Args:
        msg: the warning's text.
    """
    _log.warning("MuJoCo warning: %s", msg)


@contextlib.contextmanager
def mujoco_warnings(handler=None):
    """While inside, MuJoCo's warning text goes to ``handler``, never to MUJOCO_LOG.TXT in the working directory.

    MuJoCo's default handler appends every warning to that file: a stray file
    outside --out. A run still records and judges every warning through MuJoCo's
    warning counters; the text is only for people. ``handler`` None: the
    ``diffbot_mj`` logger, unless a handler is installed already (the CLI's), which
    is kept.

    Args:
        handler: a callable taking the warning's text; None: as above.
    """
    old = mujoco.get_mju_user_warning()
    if handler is None and old is not None:
        yield
        return
    mujoco.set_mju_user_warning(handler or log_mujoco_warning)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(old)


def warnings_of(d: mujoco.MjData) -> dict[str, int]:
    """MuJoCo's warning counters that are non-zero, by name.

    Args:
        d: the run's data.

    Returns:
        {warning name (e.g. ``mjWARN_BADQACC``): count}.
    """
    out = {}
    for name, w in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        n = int(d.warning[int(w)].number)
        if n:
            out[name] = n
    return out


def simulate_scenario(scenario, params: Params = PAPER, dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR,
                      motor: str = DEFAULT_MOTOR, t_end: float | None = None, outrigger: bool | str = "auto",
                      settle_time: float = 0.5, model_options: dict | None = None,
                      contact_timeconst: float | None = None, on_chunk=None,
                      model_kwargs: dict | None = None, recorder: str = "auto") -> Trajectory:
    """Simulate a scenario (name or :class:`analytic.Scenario`) on the MuJoCo robot.

    Args:
        scenario: ``fig8`` | ``fig9`` | ``fig10`` or a Scenario; its geometry is applied to ``params``.
        params: base parameters.
        dt: MuJoCo timestep [s] (also the sampling step).
        integrator: ``rk4`` | ``implicitfast`` | ``euler`` (``implicit`` also accepted).
        motor: ``plugin`` (the native diffbot.dcmotor plugin: the paper's motors incl.
            R_z and the drag, no Python in the step loop), ``callback`` (the same
            equations as mjcb_act_dyn / mjcb_passive callbacks) or ``builtin``
            (MuJoCo's dcmotor actuator: no R_z).
        t_end: duration [s] (default: the scenario's).
        outrigger: see :func:`diffbot_mj.robot.build_model`.
        settle_time: settling on the contacts before t = 0 [s].
        model_options: optional ``{"attribute": value}`` applied to ``model.opt`` after
            compiling (for experiments, e.g. ``{"noslip_iterations": 0}``).
        contact_timeconst: solref time constant of the wheel and caster contacts [s] (None: the default of
            :func:`diffbot_mj.build_model`, 2 dt in the paper's world).
        on_chunk: optional ``f(k0, rows)`` called with each run of consecutive recorded
            samples ``k0 .. k0 + len(rows) - 1`` as soon as they exist (``rows`` (m, len(ALL_COLUMNS)),
            :data:`ALL_COLUMNS` order, heading not yet unwrapped; a view: copy what you keep) — for
            streaming logs.
        model_kwargs: further keyword arguments of :func:`diffbot_mj.build_model`
            (for example a physics variant).
        recorder: ``rollout`` (MuJoCo's rollout in chunks plus sensors, no Python per
            step; see :mod:`diffbot_mj.recording`), ``python`` (mj_forward and a
            contact loop every step) or ``auto`` (rollout, except for the Python
            callback motor, whose callbacks must run in this thread). Both record
            the same numbers (tested bit for bit).

    Returns:
        Trajectory with :data:`analytic.COLUMNS` plus :data:`EXTRA` (contact loads,
        friction demand, slip speeds, contact heights, tilt, roll, pitch, height of B,
        other contacts). ``meta`` holds the MuJoCo warnings, divergence time, notes.
    """
    sc = _as_scenario(scenario)
    p = sc.params(params)
    T = sc.t_end if t_end is None else float(t_end)
    n = int(round(T / dt))
    if n < 1 or abs(n * dt - T) > 1e-9 * dt:
        raise ValueError(f"t_end = {T!r} s is not a whole (>= 1) number of steps dt = {dt!r} s")
    if recorder not in ("auto", "rollout", "python"):
        raise ValueError(f"recorder = {recorder!r}; allowed: auto, rollout, python")
    if recorder == "auto":
        recorder = "python" if motor == "callback" else "rollout"
    if recorder == "rollout" and motor == "callback":
        raise ValueError("recorder = 'rollout' cannot run the Python callback motor (its callbacks need this thread)")
    bm = build_model(p, dt=dt, integrator=integrator, motor=motor, outrigger=outrigger,
                     contact_timeconst=contact_timeconst,
                     spec_hook=recording.add_sensors if recorder == "rollout" else None, **(model_kwargs or {}))
    m = bm.model
    for k, v in (model_options or {}).items():
        setattr(m.opt, k, v)
    d = mujoco.MjData(m)
    U, notes = scenario_controls(sc, n, dt)
    notes = bm.notes + notes
    col = {c: k for k, c in enumerate(ALL_COLUMNS)}
    data = np.full((n + 1, len(ALL_COLUMNS)), np.nan)
    fbuf, vbuf = np.zeros(6), np.zeros(6)
    scale = p.U_0 if motor == "builtin" else 1.0        # builtin: volts; callback, plugin: duty
    aL, aP = bm.ids["act_L"], bm.ids["act_P"]
    handler = MotorHandler(m, p, bm.ids, motor_dyn=(motor == "callback"))
    diverged_at = None
    diverged_why = diverged_cause = None
    # the plugin computes motors and drag natively: no Python callback at all
    callbacks = contextlib.nullcontext() if motor == "plugin" else motor_callbacks(m, handler)
    with callbacks, mujoco_warnings():
        settle(bm, d, sc.alpha0, settle_time)
        settle_warnings = warnings_of(d)
        for w in range(len(d.warning)):
            d.warning[w].number = 0
        vmax = recording.RUNAWAY_MARGIN * recording.speed_bound(p)
        warn_total = 0
        if recorder == "rollout":
            data, diverged_at, diverged_cause, diverged_why = _run_rollout(bm, d, U, n, dt, scale, vmax, data,
                                                                           on_chunk)
        for k in (range(n + 1) if recorder == "python" else ()):
            d.ctrl[aL] = U[k, 0] * scale
            d.ctrl[aP] = U[k, 1] * scale
            mujoco.mj_forward(m, d)
            row = data[k]
            row[col["t"]] = k * dt
            row[col["u_L"]], row[col["u_P"]] = U[k]
            _record(bm, d, row, col, fbuf, vbuf)
            if on_chunk is not None:
                on_chunk(k, data[k:k + 1])
            if k == n:
                break
            mujoco.mj_step(m, d)
            # Divergence is never silent: after a bad state MuJoCo warns and resets
            # the data (time back to 0, robot at qpos0), so a trajectory recorded
            # on would be spliced across the reset. Any warning, a non-finite
            # value, time not advancing by dt, or a speed the motors cannot give
            # ends the run here; rows after it are never recorded.
            wt = sum(int(w.number) for w in d.warning)
            why = None
            if wt != warn_total:
                cause = recording.warning_cause(warnings_of(d))
                why = "MuJoCo warning " + ", ".join(f"{kk} (x{v})" for kk, v in warnings_of(d).items())
            elif not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.act))):
                cause, why = "non_finite", "non-finite state (NaN/Inf in qpos, qvel or currents)"
            elif abs(d.time - (k + 1) * dt) > 0.5 * dt:
                cause, why = "diverged", f"MuJoCo reset its state (time went from {k * dt:.6g} s to {d.time:.6g} s)"
            else:
                sp = float(np.max(np.abs(d.qvel[0:3])))
                if sp > vmax:
                    cause, why = "diverged", recording.runaway_text(sp, vmax)
            if why is not None:
                diverged_at = (k + 1) * dt
                diverged_why, diverged_cause = why, cause
                data = data[:k + 1]
                break
    data[:, col["alpha"]] = _unwrap_nan(data[:, col["alpha"]])
    meta = {"model": "mujoco", "scenario": sc.name, "dt": dt, "t_end": T, "integrator": integrator,
            "motor": motor, "physics": bm.physics, "outrigger": bm.outrigger, "params": p.as_dict(), "warnings": warnings_of(d),
            "settle_warnings": settle_warnings, "diverged_at": diverged_at, "diverged_why": diverged_why,
            "diverged_cause": diverged_cause, "notes": notes,
            "mujoco": mujoco.__version__, "callback_calls": dict(handler.calls),
            "contact_timeconst": bm.contact_timeconst, "contact": bm.contact,
            "options": {"cone": int(m.opt.cone), "impratio": float(m.opt.impratio),
                        "noslip_iterations": int(m.opt.noslip_iterations), "solver": int(m.opt.solver)}}
    return Trajectory(data, ALL_COLUMNS, meta)


def _warning_total(d: mujoco.MjData) -> int:
    return sum(int(w.number) for w in d.warning)


def _run_rollout(bm: BuiltModel, d: mujoco.MjData, U: np.ndarray, n: int, dt: float, scale: float,
                 vmax: float, data: np.ndarray, on_chunk=None):
    """Samples 0..n through chunked rollouts (see :mod:`diffbot_mj.recording`).

    Returns (data, diverged_at, cause, why) (cause: :data:`diffbot_mj.checks.CAUSES`); ``data`` is cut after
    the last trustworthy sample.
    """
    m = bm.model
    rec = recording.Recorder(bm, d, ALL_COLUMNS)
    ctrl = np.zeros((n + 1, m.nu))
    ctrl[:, bm.ids["act_L"]] = U[:, 0] * scale
    ctrl[:, bm.ids["act_P"]] = U[:, 1] * scale
    state = rec.initial_state()
    warm = d.qacc_warmstart.copy()
    col_t, col_uL, col_uP = ALL_COLUMNS.index("t"), ALL_COLUMNS.index("u_L"), ALL_COLUMNS.index("u_P")
    k0 = 0
    while k0 <= n:
        k1 = min(n + 1, k0 + recording.CHUNK_STEPS)
        warn0 = _warning_total(d)
        st, sd, warm_next = rec.run_chunk(state, warm, ctrl[k0:k1])
        # the state at each sample of the chunk: its start, then the output of each step but the last
        at = np.vstack([state[None], st[:-1]])
        texp = (np.arange(k0, k1) + 1) * dt
        j, cause, why = recording.first_anomaly(st, texp, rec.o_qvel, vmax, m.nq, m.nv, m.na)
        if _warning_total(d) != warn0:
            jw = _locate_warning(m, d, state, warm, ctrl[k0:k1])
            if j is None or jw <= j:
                j, cause = jw, recording.warning_cause(warnings_of(d))
                why = "MuJoCo warning " + ", ".join(f"{kk} (x{v})" for kk, v in warnings_of(d).items())
        if j is not None and k0 + j == n:
            j = None          # the step after the last sample only gave its sensors; its result is not recorded
        last = k1 if j is None else k0 + j + 1
        rows = data[k0:last]
        rec.fill(rows, at[:last - k0], sd[:last - k0])
        rows[:, col_t] = np.arange(k0, last) * dt
        rows[:, col_uL], rows[:, col_uP] = U[k0:last, 0], U[k0:last, 1]
        if on_chunk is not None:
            on_chunk(k0, data[k0:last])
        if j is not None:
            return data[:last], (k0 + j + 1) * dt, cause, why
        state, warm, k0 = st[-1], warm_next, k1
    return data, None, None, None


def _locate_warning(m: mujoco.MjModel, d: mujoco.MjData, state: np.ndarray, warm: np.ndarray,
                    ctrl: np.ndarray) -> int:
    """The first step of a chunk after which MuJoCo's warning counters rose (re-run step by step).

    The counters are left as that step left them (for the run's metadata).
    """
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    d.qacc_warmstart[:] = warm
    for w in range(len(d.warning)):
        d.warning[w].number = 0
    for j in range(len(ctrl)):
        d.ctrl[:] = ctrl[j]
        mujoco.mj_step(m, d)
        if _warning_total(d):
            return j
    return len(ctrl) - 1


def _unwrap_nan(a: np.ndarray) -> np.ndarray:
    ok = np.isfinite(a)
    out = a.copy()
    out[ok] = np.unwrap(a[ok])
    return out
