"""One grid point of a sweep, evaluated and reduced to its row (the columns of ``sweep.csv``).

Every point is one experiment (:func:`diffbot_mj.comparison.compare`, judged once) on a model and an
``MjData`` of its own, since the parameters are physical (masses, geometry, plugin configuration), from the
runner's settled rest state, with the scenario's piecewise-constant inputs; its final pose is compared with
both analytic models at the same point. The per-step trajectory lives only here: the point returns its row.

A row's ``status`` is the experiment's own (:func:`diffbot_mj.checks.status_of` of its trust checks):

* ``ok``: the rollout ran to the end; its numbers are results;
* ``diverged``: MuJoCo reset the state after a bad value (time jumps back, the
  pose returns to ``qpos0``), a runaway speed, B moved in one step farther than any motion
  of this robot explains, or the settled robot does not carry its weight (the
  contacts chatter without any warning: :func:`diffbot_mj.events.contact_trust`);
* ``non_finite``: a NaN or infinity in the recorded state or the analytic references;
* ``mujoco_warning``: MuJoCo raised another warning (contact buffer full, ...);
* ``error``: the point could not be built or run (the reason is named).

Only ``ok`` points carry result columns; the others carry ``status_reason``.
Physical events (slip, lift-off, tip-over) are findings, not failures. An ok point's validity columns are
the analytic model's predicted verdict (``valid`` or the first event: ``slip``, ``lift_off``, ``tip``;
:func:`diffbot_mj.events.predict_for`) beside the verdict that emerges from MuJoCo's own contact forces
(:func:`diffbot_mj.events.emergent`), both first-event times, and the largest error of MuJoCo against the
rigid-body model relative to each signal's peak; with ``converge`` the physics-or-artifact verdict of
:func:`diffbot_mj.experiment.converged_first_event` (four more runs) at every point outside the no-slip regime.
"""

from __future__ import annotations

import math

import analytic
import analytic.limits
from analytic import Params
from analytic.conventions import DEFAULT_MOTOR
from analytic.closedloop import simulate_closed_loop as simulate_analytic
from analytic.control import design

from ..checks import CAUSES, status_of
from ..stageclock import add as add_stage, stage
from ._references import shared_references
from ._grid import SweepSpec

__all__ = ["STATUSES", "RESULT_COLUMNS", "VALIDITY_COLUMNS", "DRAKE_COLUMNS", "DRAKE_STEPPING_KEY", "VERDICTS",
           "CLOSED_LOOP_COLUMNS", "SETTLE_S", "columns", "blank_row", "run_point", "experiment_row",
           "max_rel_error", "validity_columns", "drake_columns", "stiffness_note", "first_event_window"]

#: a point's status: ok, why its run cannot be trusted (the experiment's own, diffbot_mj.checks.CAUSES), or an
#: error (the point could not be built or run)
STATUSES = ("ok", *CAUSES, "error")
RESULT_COLUMNS = ("x_B", "y_B", "alpha", "B_vs_rigid_m", "alpha_vs_rigid_rad", "B_vs_paper_m", "alpha_vs_paper_rad")
#: the validity map's columns (after the ones above and ``notes``); empty where the point is not ok
VALIDITY_COLUMNS = ("predicted", "emergent", "first_event_t_predicted", "first_event_t_mujoco",
                    "max_rel_error_vs_rigid", "converged")
#: added after them when the sweep runs Drake too (``simulators=("mujoco", "drake")``): Drake's first event
#: (by first crossing) and, with ``converge`` on ``physics="real"``, the three-way verdict's label
#: (:func:`diffbot_mj.experiment.event_verdict`)
DRAKE_COLUMNS = ("emergent_drake", "first_event_t_drake", "verdict")
#: a row's key (never a column) carrying its Drake run's own stepping CPU seconds from the worker to the driver
DRAKE_STEPPING_KEY = "_drake_stepping_cpu_s"
#: the first-event verdicts of the ``predicted`` and ``emergent`` columns (``valid``: no event)
VERDICTS = ("valid", "slip", "lift_off", "tip")
#: what a closed-loop point adds (analytic.CLOSED_LOOP_SCENARIOS): B's tracking error against the reference
#: (max and RMS over the samples) [m], time in saturation [s], odometry drift against ground truth [m]
CLOSED_LOOP_COLUMNS = ("tracking_max_m", "tracking_rms_m", "saturated_s", "odometry_drift_m")
SETTLE_S = 0.5          # the runner's rest settling before each rollout [s]


def _validity(spec: SweepSpec) -> tuple[str, ...]:
    return VALIDITY_COLUMNS + (DRAKE_COLUMNS if "drake" in spec.simulators else ())


def columns(spec: SweepSpec) -> list[str]:
    """The columns of ``spec``'s rows, in ``sweep.csv``'s order (its header).

    Args:
        spec: the sweep.

    Returns:
        The column names.
    """
    return ["index", *spec.names, "status", "status_reason", *RESULT_COLUMNS, "notes", *_validity(spec)] + (
        list(CLOSED_LOOP_COLUMNS) if spec.closed_loop else [])


def max_rel_error(tr, ref, p: Params) -> float | None:
    """The README's measure of MuJoCo against a reference.

    The largest over the signals of max |mujoco - ref| / peak |ref|, exactly as ``diffbot compare`` measures each
    signal (:func:`diffbot_mj.comparison.signal_errors`).

    Args:
        tr, ref: trajectories on the same time grid (``tr`` may be the shorter).
        p: the parameters of the run.

    Returns:
        The largest relative error [1]; None when every reference signal is zero (the robot is not driven).
    """
    from ..comparison import signal_errors

    rel = [e["max_rel"] for e in signal_errors(tr, ref, p).values() if e["scale"] > 0 and e["max_rel"] is not None]
    return max(rel) if rel else None


def validity_columns(spec: SweepSpec, sc, p: Params, tr, rigid) -> tuple[dict, list[str]]:
    """The validity-map columns of one ok point (:data:`VALIDITY_COLUMNS`) and notes for its row.

    Args:
        spec: the sweep (its physics, dt, t_end, simulators and ``converge``).
        sc: the point's scenario (:meth:`SweepSpec.point_scenario`).
        p: its parameters.
        tr: its MuJoCo run.
        rigid: the rigid-body model on the same time grid.

    Returns:
        (column -> value, with :data:`DRAKE_COLUMNS` too when the sweep runs Drake; the notes).
    """
    from .. import events as ev

    notes: list[str] = []
    with stage("classification"):
        em = ev.emergent(tr, p)
    try:
        with stage("predictions"):
            pr = ev.predict_for(sc, p, spec.physics, dt=spec.dt, t_end=spec.t_end, rigid=rigid)
    except ev.PredictionUnavailable as e:
        pr = None
        notes.append(f"no prediction: {e}")
    if pr is not None:
        cols = ev.sweep_columns(pr, em)
        for r in ev.compare_events(pr, em):
            if r.get("first"):
                notes.append(f"first event {r['kind']} {r['contact']}: {r['note']}")
    else:
        first = em[0] if em else None
        cols = {"predicted": None, "emergent": "valid" if first is None else first.kind,
                "first_event_t_predicted": None, "first_event_t_mujoco": first.t if first else None}
    with stage("classification"):
        cols["max_rel_error_vs_rigid"] = max_rel_error(tr, rigid, p)
    if cols["max_rel_error_vs_rigid"] is None:
        notes.append("every rigid-body signal is zero: no relative error")
    cols["converged"] = None
    # the studies judge the first event by first crossing (docs/limits.md "Event definitions"), so "no event"
    # is judged so too: a brief crossing the hold discards still has an onset to converge
    first_mj = ev.first_tie(ev.crossings(tr, p))
    first_pred = ev.first_tie(ev.predicted_crossings(pr, p)) if pr is not None else []
    t_first = max([e.t for e in first_mj + first_pred], default=None)
    window = None if t_first is None else first_event_window(t_first, spec.t_end)
    verdict = None
    if "drake" in spec.simulators:
        with stage("drake"):
            more_cols, more_notes, verdict = drake_columns(spec, sc, p, pr, t_first)
        cols.update(more_cols)
        notes += more_notes
    if spec.converge and t_first is None:
        # inside the no-slip regime there is no onset to converge; its residual is docs/limits.md section 7's
        notes.append("converged not checked: no event on either side (inside the no-slip regime)")
    elif spec.converge:
        from ..experiment import converged_first_event

        # MuJoCo's first event converged in dt at the point's own contact (the law on real); where the
        # three-way verdict ran, its MuJoCo study is this one (the same runs), so the two columns cannot differ
        with stage("convergence"):
            c = (verdict["law"]["mujoco"] if verdict is not None and "mujoco" in verdict.get("law", {}) else
                 converged_first_event("mujoco", sc, p, spec.dt, window, physics=spec.physics))
        cols["converged"] = "true" if c["converged"] else "false"
        notes.append(f"MuJoCo's first event {'converged' if c['converged'] else 'not converged'} in dt: "
                     + ", ".join(f"{_onset(r['event'])} at dt = {r['dt'] * 1e3:g} ms"
                                 + ("" if r["trusted"] else " (not trusted)") for r in c["runs"]))
    return cols, notes


def stiffness_note(curves: dict) -> str:
    """A verdict's stiffness curves as one note of the point.

    Each simulator's first event converged in dt at every stiffness scale (k x s, c x sqrt(s)), ``not converged``
    where the dt halving did not settle it.

    Args:
        curves: simulator -> its curve, one entry per scale (``scale``, ``converged``, ``event``).

    Returns:
        The note.
    """
    return "stiffness curve (k x s: first event converged in dt): " + "; ".join(
        f"{sim} " + ", ".join(f"x{c['scale']:g} {_onset(c['event']) if c['converged'] else 'not converged'}"
                              for c in curve) for sim, curve in curves.items())


def first_event_window(t_first: float, t_end: float) -> float:
    """The simulated time of a point's first-event studies [s].

    :func:`diffbot_mj.experiment.verdict_window` of the later of the two first onsets (prediction, MuJoCo), so
    that both fall inside it.

    Args:
        t_first: the later of the two first onsets [s].
        t_end: the point's run length [s].

    Returns:
        The window [s].
    """
    from ..experiment import verdict_window

    return verdict_window(analytic.limits.Event("tip", "", t_first), t_end)


def _onset(e: dict | None) -> str:
    return "no event" if e is None else f"{e['kind']} {e['contact']} {e['t'] * 1e3:.2f} ms"


def drake_columns(spec: SweepSpec, sc, p: Params, pr, t_first: float | None = None) -> tuple[dict, list[str], dict | None]:
    """:data:`DRAKE_COLUMNS` of one ok point.

    Drake's run of it (the contact law on ``real``, its stiff contact on ``paper``), its first event by first
    crossing, and with ``converge`` on ``real`` the verdict's label.

    Args:
        spec: the sweep (its physics, dt, t_end and ``converge``).
        sc: the point's scenario.
        p: its parameters.
        pr: the analytic model's prediction for the point, or None.
        t_first: the later of MuJoCo's and the prediction's first onsets [s] (None: neither has one); the
            verdict's studies simulate :func:`first_event_window` of it and Drake's.

    Returns:
        (columns, notes, the verdict or None); the columns carry :data:`DRAKE_STEPPING_KEY` too.
    """
    from .. import events as ev
    from ..drake import simulate_drake
    from ..experiment import event_verdict

    notes = []
    td = simulate_drake(sc, p, dt=spec.dt, t_end=spec.t_end, physics=spec.physics, settle_time=SETTLE_S)
    tie = ev.first_tie(ev.crossings(td, p))
    first = min(tie, key=lambda e: e.t) if tie else None
    cols = {"emergent_drake": "valid" if first is None else first.kind,
            "first_event_t_drake": first.t if first else None, "verdict": None,
            # not a column: the run's own stepping CPU seconds, Drake's floor of the point (taken off the row by
            # the sweep's driver, diffbot_mj.sweep)
            DRAKE_STEPPING_KEY: td.meta["stepping_cpu_s"]}
    onsets = [t for t in (t_first, first.t if first else None) if t is not None]
    window = first_event_window(max(onsets), spec.t_end) if onsets else None
    v = None
    if spec.converge and spec.physics == "real" and window is not None:
        v = event_verdict(sc, p, window, dt=spec.dt)
        cols["verdict"] = v["label"]
        notes.append(f"verdict: {v['note']}")
        if v.get("stiffness_curve"):
            notes.append(stiffness_note(v["stiffness_curve"]))
    elif spec.converge and spec.physics == "real":
        notes.append("verdict not judged: no event on either side")
    else:
        notes.append("verdict: --converge on --physics real runs the three-way verdict (docs/limits.md section 11)")
    return cols, notes, v


def blank_row(spec: SweepSpec, index: int) -> dict:
    """Point ``index``'s row before anything ran: its grid values, status ``error``, every result empty.

    Args:
        spec: the sweep.
        index: the point's index in the grid.

    Returns:
        The row, column -> value.
    """
    row = {"index": index, **dict(zip(spec.names, spec.point(index))), "status": "error", "status_reason": "",
           **{c: None for c in RESULT_COLUMNS}, "notes": "", **{c: None for c in _validity(spec)}}
    if spec.closed_loop:
        row.update({c: None for c in CLOSED_LOOP_COLUMNS})
    return row


def run_point(spec: SweepSpec, index: int, trajectory=None) -> dict:
    """One grid point, on a model and an MjData of its own: its CSV row (see the module doc).

    The run's trajectory (every step's contact loads, for the emergent events) lives only
    here: the row keeps its summary (:func:`experiment_row`).

    Args:
        spec: the sweep.
        index: the point's index in the grid.
        trajectory: the point's MuJoCo run made by a batched rollout (:mod:`diffbot_mj.sweep._batch`, the same
            numbers as the run made here); None: run it here.

    Returns:
        The row, column -> value; a point that could not be built or run has status ``error`` and its reason.
    """
    from ..comparison import compare

    row = blank_row(spec, index)
    if spec.closed_loop:
        return _closed_loop_point(spec, index, row)
    try:
        p = spec.point_params(index)
        sc = spec.point_scenario(index)
        # on the robot of real parts every simulator runs the stated contact law (build_model's default there)
        with stage("references"):
            # once per distinct parameter set of this process (sweep._references.shared_references): a grid over mu
            # or h_T has as many references as it has other parameter sets
            refs = shared_references(sc, p, spec.dt, lambda: {
                m: analytic.simulate_scenario(sc, p, model=m, dt=spec.dt) for m in ("rigid", "paper")})
        with stage("compare"):
            exp = compare(sc, p, dt=spec.dt, integrator=spec.integrator, motor=DEFAULT_MOTOR, t_end=spec.t_end,
                          settle_time=SETTLE_S, model_kwargs={"physics": spec.physics}, references=refs,
                          trajectory=trajectory)
        add_stage("mujoco", exp.timings["simulation"])
        experiment_row(spec, exp, row)
    except (ValueError, RuntimeError, ArithmeticError) as e:      # build errors, analytic failures: this point only
        # one line: a row is one line of sweep.csv, so a torn append is always its last line
        row["status"], row["status_reason"] = "error", " ".join(f"{type(e).__name__}: {e}".split())
        for c in (*RESULT_COLUMNS, *_validity(spec)):
            row[c] = None
    # one line per row: notes may quote MuJoCo's multi-line text
    row["notes"] = " ".join(row["notes"].split())
    return row


def experiment_row(spec: SweepSpec, exp, row: dict) -> dict:
    """A point's experiment reduced to its row (filled in place and returned).

    The experiment's own status (:func:`diffbot_mj.checks.status_of` of its judged checks; the agreement with the
    analytic models is what the row's columns measure, not a reason to drop the point), and where it is ``ok`` the
    final pose against both models and the validity columns (:func:`validity_columns`).

    Args:
        spec: the sweep.
        exp: the point's judged :class:`~diffbot_mj.comparison.CompareResult` (:func:`diffbot_mj.comparison.compare`,
            or :func:`diffbot_mj.comparison.judge_experiment` of a run simulated elsewhere) with both references.
        row: :func:`blank_row` of the point.

    Returns:
        ``row``.
    """
    tr = exp.trajectory
    notes = list(tr.meta.get("notes") or [])
    row["notes"] = "; ".join(notes)
    row["status"], row["status_reason"] = exp.status, " ".join(exp.status_reason.split())
    if exp.status != "ok":
        return row
    xB, yB, a = float(tr["x_B"][-1]), float(tr["y_B"][-1]), float(tr["alpha"][-1])
    res = {"x_B": xB, "y_B": yB, "alpha": math.remainder(a, 2 * math.pi)}
    for model in ("rigid", "paper"):
        ref = exp.references[model]
        res[f"B_vs_{model}_m"] = float(math.hypot(xB - ref["x_B"][-1], yB - ref["y_B"][-1]))
        res[f"alpha_vs_{model}_rad"] = float(abs(math.remainder(a - ref["alpha"][-1], 2 * math.pi)))
    cols, more = validity_columns(spec, exp.scenario, exp.params, tr, exp.references["rigid"])
    row.update(res)
    row.update(cols)
    row["notes"] = "; ".join(notes + more)
    return row


def _closed_loop_point(spec: SweepSpec, index: int, row: dict) -> dict:
    """A closed-loop point: the controller designed on the sweep's base parameters (the paper's model, the
    point's T_s) drives the point's robot on MuJoCo and on both analytic models, so a gridded U_0, R, m ... is a
    plant the design does not know. The validity columns carry
    MuJoCo's emergent events (no load prediction: the duties come from the loop); the closed-loop columns
    the tracking, saturation and odometry of the MuJoCo run."""
    from .. import events as ev
    from ..closedloop import scores, simulate_closed_loop

    try:
        p = spec.point_params(index)
        sc = spec.point_scenario(index)
        nominal = design(sc.params(spec.params).replace(T_s=p.T_s))
        mj = simulate_closed_loop(sc, p, dt=spec.dt, integrator=spec.integrator, physics=spec.physics,
                                  t_end=spec.t_end, design_=nominal)
        tr = mj.trajectory
        from ..comparison import judge_run

        status, reason = status_of(judge_run(tr, p, spec.physics)[0])
        row["status"], row["status_reason"] = status, " ".join(reason.split())
        row["notes"] = "; ".join(tr.meta.get("notes") or [])
        if status != "ok":
            return row
        refs = {m: simulate_analytic(sc, p, model=m, dt=spec.dt, t_end=spec.t_end, design_=nominal).trajectory
                for m in ("rigid", "paper")}
        xB, yB, a = float(tr["x_B"][-1]), float(tr["y_B"][-1]), float(tr["alpha"][-1])
        res = {"x_B": xB, "y_B": yB, "alpha": math.remainder(a, 2 * math.pi)}
        for model, ref in refs.items():
            res[f"B_vs_{model}_m"] = float(math.hypot(xB - ref["x_B"][-1], yB - ref["y_B"][-1]))
            res[f"alpha_vs_{model}_rad"] = float(abs(math.remainder(a - ref["alpha"][-1], 2 * math.pi)))
        em = ev.emergent(tr, p)
        first = em[0] if em else None
        cols = {"predicted": None, "emergent": "valid" if first is None else first.kind,
                "first_event_t_predicted": None, "first_event_t_mujoco": first.t if first else None,
                "max_rel_error_vs_rigid": max_rel_error(tr, refs["rigid"], p), "converged": None}
        s = scores(mj, sc, p)
        tk, od = s.get("tracking", {}), s.get("odometry_drift", {})
        row.update(res)
        row.update(cols)
        row.update({"tracking_max_m": tk.get("position_max"), "tracking_rms_m": tk.get("position_rms"),
                    "saturated_s": s["saturation"]["time"], "odometry_drift_m": od.get("position_max")})
        row["notes"] = "; ".join(([row["notes"]] if row["notes"] else []) + ["closed loop: no load prediction"])
    except (ValueError, RuntimeError, ArithmeticError) as e:
        row["status"], row["status_reason"] = "error", " ".join(f"{type(e).__name__}: {e}".split())
    row["notes"] = " ".join(row["notes"].split())
    return row
