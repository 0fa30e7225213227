"""The same robot in a second simulator, Drake (optional extra ``diffbot-mj[drake]``): a scenario's run, and the
front door of the Drake robot's names.

pydrake is imported only inside the functions of the modules that build and step it: without the extra,
importing this works and :func:`require_drake` raises :class:`DrakeMissing`, which the CLI turns into exit 2
with the install command. This module owns a scenario's run on the Drake robot (:func:`simulate_drake`,
:func:`run_start`) and the check that SAP stalled in it (:func:`sap_stall`); it re-exports what its callers
import from it: the robot built in Drake (:mod:`diffbot_mj.drake._robot`: plant, contact, motors, drag), its
stepping and recording (:mod:`diffbot_mj.drake._session`), the contact law measured on it
(:mod:`diffbot_mj.drake._law`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from analytic import PAPER, Params, Trajectory, get_scenario
from analytic.conventions import DEFAULT_DT, DEFAULT_PHYSICS

from ..stageclock import add as add_stage
from ._law import measure_drake
from ._robot import (DRAKE_VERSION, FLOOR_STIFFNESS, INSTALL_HINT, PAPER_STIFFNESS, SOLVERS, TAMSI_STICTION,
                     DrakeMissing, DrakeRobot, build, geometry_law, require_drake)
from ._session import Session, record_contacts, record_state, rotation, settle
from ..simulation import ALL_COLUMNS, scenario_controls


__all__ = ["DRAKE_VERSION", "INSTALL_HINT", "DrakeMissing", "require_drake", "FLOOR_STIFFNESS", "PAPER_STIFFNESS",
           "SOLVERS", "TAMSI_STICTION", "geometry_law", "DrakeRobot", "build", "settle", "STALL_STEPS", "sap_stall", "simulate_drake",
           "run_start",
           "measure_drake", "Session", "record_state", "record_contacts", "rotation"]


#: this many steps with bit-identical wheel speeds and v_B while a current changes: SAP has stalled
STALL_STEPS = 100


def sap_stall(data: np.ndarray, col: dict, dt: float) -> float | None:
    """The first time [s] from which SAP has stalled (:data:`STALL_STEPS`), or None.

    Stalled: :data:`STALL_STEPS` steps in a row in which the motor speeds and v_B do not change while a current
    does and a wheel turns.

    Args:
        data: (n_steps, n_columns) the run's samples.
        col: column name -> its index in ``data``.
        dt: the step [s].

    Returns:
        The time the stall starts [s], or None (no stall, or a run of at most :data:`STALL_STEPS` samples).
    """
    if len(data) <= STALL_STEPS:
        return None
    same = np.ones(len(data) - 1, bool)
    for c in ("omega_L", "omega_P", "v_B"):
        same &= np.diff(data[:, col[c]]) == 0.0
    moving = (np.diff(data[:, col["i_L"]]) != 0.0) | (np.diff(data[:, col["i_P"]]) != 0.0)
    stuck = same & moving & (np.abs(data[1:, col["omega_L"]]) + np.abs(data[1:, col["omega_P"]]) > 0)
    run = 0
    for k, v in enumerate(stuck):
        run = run + 1 if v else 0
        if run >= STALL_STEPS:
            return float((k - STALL_STEPS + 1) * dt)
    return None


def _settled(sc, p: Params, n: int, dt: float, physics: str, contact, outrigger, settle_time: float, solver: str):
    """(robot, session settled at rest, the duty of every step (n + 1, 2), notes): a run's start (simulate_drake)."""
    robot = build(p, dt, physics, contact, outrigger, solver)
    s = Session(robot)
    U, notes = scenario_controls(sc, n, dt)
    settle(s, sc.alpha0, settle_time)
    return robot, s, U, notes


def _run_steps(scenario, params: Params, dt: float, t_end: float | None):
    """(the scenario, its parameters, its length [s], its number of steps); a length that is not a whole number of
    steps is refused."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    T = sc.t_end if t_end is None else float(t_end)
    n = int(round(T / dt))
    if n < 1 or abs(n * dt - T) > 1e-9 * dt:
        raise ValueError(f"t_end = {T!r} s is not a whole (>= 1) number of steps dt = {dt!r} s")
    return sc, sc.params(params), T, n


def run_start(scenario, params: Params = PAPER, dt: float = DEFAULT_DT, t_end: float | None = None,
              physics: str = DEFAULT_PHYSICS, settle_time: float = 0.5) -> tuple[Session, np.ndarray]:
    """The start of :func:`simulate_drake`'s run with the same arguments (its default contact, outrigger and solver).

    Stepping it as that run does, ``set_duty(U[k])`` then ``advance((k + 0.5) dt)`` for k = 0..n, is the run's
    own simulator stepping without its recording (the floor of :mod:`diffbot_mj.sweep._cost`).

    Args:
        scenario: as :func:`simulate_drake`.
        params: as :func:`simulate_drake`.
        dt: the time step [s].
        t_end: the run's length [s]; None: the scenario's.
        physics: ``paper`` | ``real``.
        settle_time: how long the robot settles before t = 0 [s].

    Returns:
        ``(session, U)``: the session settled at rest, and the duty of each of its ``n + 1`` steps,
        shape (n + 1, 2) [-].

    Raises:
        ValueError: ``t_end`` not a whole (>= 1) number of steps ``dt``.
    """
    sc, p, T, n = _run_steps(scenario, params, dt, t_end)
    _, s, U, _ = _settled(sc, p, n, dt, physics, None, "auto", settle_time, "sap")
    return s, U


def simulate_drake(scenario, params: Params = PAPER, dt: float = DEFAULT_DT, t_end: float | None = None,
                   physics: str = DEFAULT_PHYSICS, contact: str | None = None, outrigger: bool | str = "auto",
                   settle_time: float = 0.5, solver: str = "sap") -> Trajectory:
    """A scenario on the Drake robot, recorded in MuJoCo's columns (``simulation.ALL_COLUMNS``).

    Same inputs and conventions as :func:`diffbot_mj.simulate_scenario`: row k is the state at
    t_k = k dt with the duty of the step that starts there; the contact loads of row k are those
    Drake's step from t_k solved (MuJoCo's row k: the forces mj_forward finds at t_k, that act
    during the same step).

    Args:
        scenario: the scenario (a name or a scenario object, as for :func:`diffbot_mj.simulate_scenario`).
        params: the physical parameters (the scenario's l_L, l_P replace theirs).
        dt: the time step [s].
        t_end: the run's length [s]; None: the scenario's.
        physics: ``paper`` | ``real``.
        contact: as :func:`build`.
        outrigger: as :func:`build`.
        settle_time: how long the robot settles on the floor before t = 0 [s].
        solver: as :func:`build` (``"tamsi"``: the paper world's stall-free reference of the benchmark).

    Returns:
        The run, ``(n_steps + 1, len(ALL_COLUMNS))`` rows, cut at a non-finite state.

    Raises:
        DrakeMissing: without pydrake.
        ValueError: ``t_end`` not a whole (>= 1) number of steps ``dt``.
    """
    sc, p, T, n = _run_steps(scenario, params, dt, t_end)
    t_wall = time.perf_counter()
    robot, s, U, notes = _settled(sc, p, n, dt, physics, contact, outrigger, settle_time, solver)
    col = {c: k for k, c in enumerate(ALL_COLUMNS)}
    data = np.full((n + 1, len(ALL_COLUMNS)), np.nan)
    diverged_at = diverged_why = diverged_cause = None
    # Simulator.AdvanceTo's wall seconds (the stage clocks' "physics" of this run) and this thread's CPU seconds in
    # it (the run's own stepping cost, the floor of a sweep with Drake: sweep._cost.Throughput)
    stepping = stepping_cpu = 0.0
    finite_cols = [col["v_B"], col["omega_B"], col["i_L"], col["i_P"]]
    for k in range(n + 1):
        q, v = s.state()
        row = data[k]
        row[col["t"]] = k * dt
        row[col["u_L"]], row[col["u_P"]] = U[k]
        record_state(s, row, col, q, v, s.currents())
        s.set_duty(U[k])
        # to the middle of the step: Drake handles the periodic update at t_k inside this call, and one at
        # t_{k+1} only in the next; a target on the event time itself would hinge on its last bit (measured:
        # fig8 at dt = 0.25 ms stopped updating after 16.8 s, every later target landing just short of its event)
        t_step, c_step = time.perf_counter(), time.thread_time()
        s.advance((k + 0.5) * dt)
        stepping += time.perf_counter() - t_step
        stepping_cpu += time.thread_time() - c_step
        record_contacts(s, row, col)
        if not all(math.isfinite(row[c]) for c in finite_cols):
            diverged_at, diverged_why, diverged_cause = k * dt, "non-finite state", "non_finite"
            data = data[:k + 1]
            break
    add_stage("physics", stepping)
    data[:, col["alpha"]] = np.unwrap(data[:, col["alpha"]])
    stalled_at = sap_stall(data, col, dt) if solver == "sap" else None
    if stalled_at is not None:
        notes.append(f"SAP stalled from t = {stalled_at:.6g} s: the wheel speeds and v_B stop changing (bit for bit, "
                     f"{STALL_STEPS} steps) while the currents still do; SAP's relative stopping tolerance (1e-6 of the "
                     "generalised momentum, not settable from Python) swallows a per-step change that small "
                     "(docs/limits.md section 10)")
    from importlib.metadata import version

    dv = version("drake")
    meta = {"model": "drake", "scenario": sc.name, "dt": dt, "t_end": T, "physics": physics, "contact": robot.contact,
            "outrigger": robot.outrigger, "params": p.as_dict(), "notes": robot.notes + notes, "drake": dv,
            "diverged_at": diverged_at, "diverged_why": diverged_why,
            "diverged_cause": diverged_cause, "warnings": {},
            "contact_approximation": solver, "wall_s": time.perf_counter() - t_wall, "stalled_at": stalled_at,
            "stepping_s": stepping, "stepping_cpu_s": stepping_cpu}
    return Trajectory(data, ALL_COLUMNS, meta)
