"""A sweep's points rolled out together: one ``mujoco.rollout`` over many models.

The unbatched path (:func:`diffbot_mj.simulation.simulate_scenario`) rolls one point out in
chunks of :data:`diffbot_mj.simulation.CHUNK_STEPS` steps, eleven rollout calls and their
Python for a 20 s fig9 point. Here the points of a batch are each built and settled on
their own model and ``MjData`` as there, and then rolled out together, every point its whole
run in one ``mujoco.rollout`` call over their models (the plugin robot's parameters are in
its model: R_z, U_0, ... differ per point), and each point's :class:`analytic.Trajectory` is
filled from its own rows by the same :class:`diffbot_mj.simulation.Recorder`.

Why the rows are the unbatched path's, bit for bit (tests/test_sweep_batch.py):

* the native motor keeps its configuration per ``mjData`` and re-reads it when the
  ``mjData`` is stepped with another model (``mujoco.rollout`` shares a thread's ``mjData``
  across the rollouts it runs; native/diffbot_dcmotor.c ``config_for``), and its state (the
  currents) is ``mjData.act``, part of every rollout's initial state: nothing of one
  simulation leaks into another;
* each rollout starts from the point's settled state and warmstart, exactly as the first
  chunk of the unbatched path does, and a rollout carries its warmstart across steps as
  the chunked path carries it across chunks;
* a point is taken from the batch only where the unbatched path would have recorded
  every step: a rollout stops stepping at a MuJoCo warning (its remaining rows repeat the
  last state), so each point is rolled out one step beyond its last sample, and a point
  whose rows show any anomaly (:func:`diffbot_mj.simulation.first_anomaly`: time not
  advancing, a non-finite value, a runaway speed) up to that extra row, a point with a
  warning while settling, or one that cannot be built is handed back without a trajectory:
  the caller runs it on the unbatched path, which finds, cuts and names the anomaly.

Memory: a batch holds every point's whole rollout at once, (n_steps + 2) x (state + sensors)
doubles a point (11.5 MB for 20 s of fig9), so batches are small (:data:`BATCH`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from analytic import Trajectory
from analytic.conventions import DEFAULT_MOTOR

from .. import simulation
from ..motors import MotorHandler
from ..robot import build_model
from ..simulation import ALL_COLUMNS, mujoco_warnings, scenario_controls, settle, warnings_of
from ..stageclock import add as add_stage, stage

__all__ = ["BATCH", "Prepared", "batchable", "prepare", "roll_out", "trajectories", "rows"]

#: points per rollout call (0: every point on the unbatched path): 4 full-length fig9 points hold 46 MB of rows
#: at once
BATCH = 4

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class Prepared:
    """One point built and settled, ready for the batch's rollout.

    Attributes:
        index: the point's index in the grid.
        bm: its built model (with the recording sensors).
        d: its settled ``MjData``.
        rec: its recorder.
        state0: (nstate,) its settled state.
        warm0: (nv,) the settled solver warmstart.
        ctrl: (n_steps + 2, nu) controls (the last row repeats the one before: the extra step that shows a warning
            in the last recorded one).
        U: (n_steps + 1, 2) the duty of each step.
        notes: the run's notes.
        p: its parameters (the scenario's geometry applied).
        sc: its scenario.
    """

    index: int
    bm: object
    d: mujoco.MjData
    rec: simulation.Recorder
    state0: np.ndarray
    warm0: np.ndarray
    ctrl: np.ndarray
    U: np.ndarray
    notes: list
    p: object
    sc: object


def batchable(spec) -> bool:
    """Whether ``spec``'s points run through the batched path: open-loop scenarios on the native plugin.

    (The closed loop steps its controller between rollouts; the callback motor runs Python in the step.)

    Args:
        spec: the sweep.

    Returns:
        True where the batched path runs them.
    """
    return BATCH >= 1 and not spec.closed_loop and DEFAULT_MOTOR == "plugin"


def prepare(spec, index: int, settle_s: float) -> Prepared | None:
    """Point ``index`` built and settled as :func:`diffbot_mj.simulation.simulate_scenario` builds and settles it.

    Args:
        spec: the sweep.
        index: the point's index in the grid.
        settle_s: the rest settling before the rollout [s].

    Returns:
        The prepared point; None where it cannot be built or settles with a MuJoCo warning (the unbatched path
        then runs and names it).
    """
    try:
        p, sc = spec.point_params(index), spec.point_scenario(index)
        sc_p = sc.params(p)
        n, dt = spec.n_steps, spec.dt
        bm = build_model(sc_p, dt=dt, integrator=spec.integrator, motor="plugin", outrigger="auto",
                         contact_timeconst=None, spec_hook=simulation.add_sensors, physics=spec.physics)
        m = bm.model
        d = mujoco.MjData(m)
        U, notes = scenario_controls(sc, n, dt)
        with mujoco_warnings():
            settle(bm, d, sc.alpha0, settle_s)
        if warnings_of(d):
            return None
        rec = simulation.Recorder(bm, d, ALL_COLUMNS)
    except (ValueError, RuntimeError, ArithmeticError):
        return None
    ctrl = np.zeros((n + 2, m.nu))
    ctrl[:n + 1, bm.ids["act_L"]], ctrl[:n + 1, bm.ids["act_P"]] = U[:, 0], U[:, 1]
    ctrl[n + 1] = ctrl[n]
    return Prepared(index, bm, d, rec, rec.initial_state(), d.qacc_warmstart.copy(), ctrl, U, bm.notes + notes,
                    sc_p, sc)


def _signature(pp: Prepared) -> tuple:
    m = pp.bm.model
    return (mujoco.mj_stateSize(m, _STATE), m.nu, m.nv, m.nsensordata)


def roll_out(batch: list[Prepared], nthread: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every prepared point's whole run, one ``mujoco.rollout`` per group of points of the same model sizes.

    (An outrigger adds a contact sensor.)

    Args:
        batch: the prepared points.
        nthread: the threads (1: the calling thread; more: MuJoCo's pool, one ``MjData`` each).

    Returns:
        Per point, in ``batch``'s order: (states (n_steps + 2, nstate), sensordata (n_steps + 2, nsensordata)).
    """
    out: list = [None] * len(batch)
    groups: dict[tuple, list[int]] = {}
    for k, pp in enumerate(batch):
        groups.setdefault(_signature(pp), []).append(k)
    for ks in groups.values():
        models = [batch[k].bm.model for k in ks]
        datas = [mujoco.MjData(models[0]) for _ in range(max(1, min(nthread, len(ks))))]
        s0 = np.stack([batch[k].state0 for k in ks])
        w0 = np.stack([batch[k].warm0 for k in ks])
        ctrl = np.stack([batch[k].ctrl for k in ks])
        # like every other rollout of the project: a point's warnings are read from its state afterwards, and
        # their text never reaches MuJoCo's default handler (MUJOCO_LOG.TXT in the caller's directory)
        with stage("physics"), mujoco_warnings():
            st, sd = rollout.rollout(models, datas, s0, ctrl, initial_warmstart=w0)
        for j, k in enumerate(ks):
            out[k] = (st[j], sd[j])
    return out


def _unwrap_finite(a: np.ndarray) -> np.ndarray:
    """The runner's heading unwrap: over the finite samples only (the unbatched path's, the same numpy calls)."""
    ok = np.isfinite(a)
    out = a.copy()
    out[ok] = np.unwrap(a[ok])
    return out


def trajectories(spec, batch: list[Prepared], runs) -> dict[int, Trajectory]:
    """The :class:`analytic.Trajectory` of every point whose run the unbatched path would record whole, by index.

    (The others are left out; see the module doc.)

    Args:
        spec: the sweep.
        batch: the prepared points.
        runs: their runs, from :func:`roll_out` (in ``batch``'s order).

    Returns:
        Point index -> its trajectory.
    """
    n, dt = spec.n_steps, spec.dt
    col = {c: k for k, c in enumerate(ALL_COLUMNS)}
    texp = (np.arange(n + 2) + 1) * dt
    out = {}
    for pp, (st, sd) in zip(batch, runs):
        m = pp.bm.model
        vmax = simulation.RUNAWAY_MARGIN * simulation.speed_bound(pp.p)
        j, _, _ = simulation.first_anomaly(st, texp, pp.rec.o_qvel, vmax, m.nq, m.nv, m.na)
        if j is not None:
            continue
        data = np.full((n + 1, len(ALL_COLUMNS)), np.nan)
        # filled over the unbatched path's chunks (the same rows in each numpy call, and cache-sized temporaries)
        for k0 in range(0, n + 1, simulation.CHUNK_STEPS):
            k1 = min(n + 1, k0 + simulation.CHUNK_STEPS)
            at = np.vstack([(pp.state0 if k0 == 0 else st[k0 - 1])[None], st[k0:k1 - 1]])
            rows_ = data[k0:k1]
            pp.rec.fill(rows_, at, sd[k0:k1])
            rows_[:, col["t"]] = np.arange(k0, k1) * dt
            rows_[:, col["u_L"]], rows_[:, col["u_P"]] = pp.U[k0:k1, 0], pp.U[k0:k1, 1]
        data[:, col["alpha"]] = _unwrap_finite(data[:, col["alpha"]])
        # the unbatched path's meta: its MjData ends the run with no warning counted (a warning stops the batch's
        # rollout, and the point is then not taken), and no Python callback ran
        handler = MotorHandler(m, pp.p, pp.bm.ids, motor_dyn=False)
        meta = {"model": "mujoco", "scenario": pp.sc.name, "dt": dt, "t_end": n * dt, "integrator": spec.integrator,
                "motor": "plugin", "physics": pp.bm.physics, "outrigger": pp.bm.outrigger, "params": pp.p.as_dict(),
                "warnings": {}, "settle_warnings": {}, "diverged_at": None, "diverged_why": None, "diverged_cause": None,
                "notes": pp.notes, "mujoco": mujoco.__version__, "callback_calls": dict(handler.calls),
                "contact_timeconst": pp.bm.contact_timeconst, "contact": pp.bm.contact,
                "options": {"cone": int(m.opt.cone), "impratio": float(m.opt.impratio),
                            "noslip_iterations": int(m.opt.noslip_iterations), "solver": int(m.opt.solver)}}
        out[pp.index] = Trajectory(data, ALL_COLUMNS, meta)
    return out


def rows(spec, start: int, stop: int, point_row, settle_s: float, nthread: int = 1,
         batch: int | None = None) -> list[dict]:
    """The rows of points ``start .. stop-1``, :data:`BATCH` (or ``batch``) points per rollout call.

    Args:
        spec: the sweep.
        start: the first point's index.
        stop: one past the last point's index.
        point_row: ``point_row(spec, index, trajectory)``: one point's row from its MuJoCo run, or from its own
            unbatched run where ``trajectory`` is None (:func:`diffbot_mj.sweep._point.run_point`: the sweep's one
            per-point path, its judging included).
        settle_s: the rest settling before each rollout [s] (the sweep's).
        nthread: the threads of each rollout call (:func:`roll_out`).
        batch: points per rollout call; None: :data:`BATCH`.

    Returns:
        The rows, in point order.
    """
    import time

    size = BATCH if batch is None else int(batch)
    out: list[dict] = []
    for a in range(start, stop, size):
        idx = range(a, min(a + size, stop))
        t0 = time.perf_counter()
        with stage("compare"):
            prepared = [pp for pp in (prepare(spec, i, settle_s) for i in idx) if pp is not None]
            with mujoco_warnings():
                runs = roll_out(prepared, nthread) if prepared else []
            trs = trajectories(spec, prepared, runs)
        add_stage("mujoco", time.perf_counter() - t0)
        del prepared, runs
        for i in idx:
            out.append(point_row(spec, i, trs.pop(i, None)))
    return out
