"""Parameter sweeps on the native plugin: every point checked, engines, resumable output.

``diffbot sweep --scenario fig9 --grid R_z=0,0.1,0.2 --grid l_T=0,0.01,0.02 --out DIR``
runs one rollout per grid point (each point its own compiled model and its own
``MjData``, since the parameters are physical: masses, geometry, plugin
configuration), from the runner's settled rest state, with the scenario's
piecewise-constant inputs, and compares the final pose with both analytic
models at the same point. Besides the parameters, ``u_L`` and ``u_P`` are grid
names: the scenario's input replaced by that constant duty (-1 .. 1).

The sweep is a validity map: ``--physics paper | real`` chooses the MuJoCo
world (and its base parameters, :func:`analytic.limits.base_params`), and every
point gets the analytic model's predicted verdict (``valid`` or the first event:
``slip``, ``lift_off``, ``tip``; :func:`diffbot_mj.events.predict_for`) beside
the verdict that emerges from MuJoCo's own contact forces
(:func:`diffbot_mj.events.emergent`), both first-event times, and the largest
error of MuJoCo against the rigid-body model relative to each signal's peak.
The per-step trajectory those need lives only inside the worker: a point
returns its row. ``--converge`` adds the physics-or-artifact verdict of
:func:`diffbot_mj.events.verdicts` (four more runs per point) at every ok point
outside the no-slip regime (an event predicted or emergent).

Every point is one experiment (:func:`diffbot_mj.comparison.compare`, judged once) reduced to one row; its
``status`` is the experiment's own (:func:`diffbot_mj.checks.status_of` of its trust checks):

* ``ok``: the rollout ran to the end; its numbers are results;
* ``diverged``: MuJoCo reset the state after a bad value (time jumps back, the
  pose returns to ``qpos0``), a runaway speed, B moved in one step farther than any motion
  of this robot explains, or the settled robot does not carry its weight (the
  contacts chatter without any warning: :func:`diffbot_mj.events.contact_trust`);
* ``non_finite``: a NaN or infinity in the recorded state or the analytic references;
* ``mujoco_warning``: MuJoCo raised another warning (contact buffer full, ...);
* ``error``: the point could not be built or run (the reason is named).

Only ``ok`` points carry result columns; the others carry ``status_reason``.
Physical events (slip, lift-off, tip-over) are findings, not failures.

Points are grouped into chunks run by an engine (:mod:`diffbot_mj.sweep_engines`:
threads in this process, or Ray). Chunks are appended to ``DIR/sweep.csv`` in
grid order as they finish (flushed and fsynced), beside ``DIR/sweep.manifest.json``
(grid, parameters, engine, versions) and under ``DIR.lock``; a killed sweep
continues with ``--resume``. ``sweep.md``, ``sweep.png`` and the validity map
``validity.png`` / ``validity.svg`` are written at the end from ``sweep.csv``.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import analytic
from analytic.scenarios import CLOSED_LOOP_SCENARIOS
import analytic.limits
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR, DEFAULT_PHYSICS, INTEGRATORS, PHYSICS
from analytic import Params
from analytic.params import ParameterError, names as param_names, parse_value

from .checks import CAUSES, status_of
from .errors import CheckFailed, Interrupted, UsageError
from .stageclock import add as add_stage, stage
from .sweep_cost import FloorRun, cpu_seconds, sched_seconds, shared_references, throughput

#: a point's status: ok, why its run cannot be trusted (the experiment's own, diffbot_mj.checks.CAUSES), or an
#: error (the point could not be built or run)
STATUSES = ("ok", *CAUSES, "error")
RESULT_COLUMNS = ("x_B", "y_B", "alpha", "B_vs_rigid_m", "alpha_vs_rigid_rad", "B_vs_paper_m", "alpha_vs_paper_rad")
#: the validity map's columns (after the ones above and ``notes``); empty where the point is not ok
VALIDITY_COLUMNS = ("predicted", "emergent", "first_event_t_predicted", "first_event_t_mujoco",
                    "max_rel_error_vs_rigid", "converged")
_FLOAT_VALIDITY = ("first_event_t_predicted", "first_event_t_mujoco", "max_rel_error_vs_rigid")
#: added after them when the sweep runs Drake too (``simulators=("mujoco", "drake")``): Drake's first event
#: (by first crossing) and, with ``converge`` on ``physics="real"``, the three-way verdict's label
#: (:func:`diffbot_mj.verdicts.event_verdict`)
DRAKE_COLUMNS = ("emergent_drake", "first_event_t_drake", "verdict")
#: a row's key (never a column) carrying its Drake run's own stepping CPU seconds from the worker to the driver
DRAKE_STEPPING_KEY = "_drake_stepping_cpu_s"
VERDICTS = ("valid", "slip", "lift_off", "tip")
#: the three-way labels (``verdict`` column, diffbot_mj.verdicts.LABELS and "tips at rest") as the validity map
#: letters them
MAP_LABELS = (("physics", "P"), ("contact-dependent", "C"), ("model-disagrees", "M"), ("simulators-disagree", "S"),
              ("unresolved", "U"), ("tips at rest", "T"))
#: constant inputs as grid names: the scenario's input replaced by this duty (the motor gets u U_0 volts)
INPUT_NAMES = ("u_L", "u_P")
#: what a closed-loop point adds (analytic.CLOSED_LOOP_SCENARIOS): B's tracking error against the reference
#: (max and RMS over the samples) [m], time in saturation [s], odometry drift against ground truth [m]
CLOSED_LOOP_COLUMNS = ("tracking_max_m", "tracking_rms_m", "saturated_s", "odometry_drift_m")
INPUT_RANGE = (-1.0, 1.0)
CSV_NAME, MANIFEST_NAME = "sweep.csv", "sweep.manifest.json"
MAP_NAMES = ("validity.png", "validity.svg")
FORMAT = 2
_CROSS_FIELDS = ("l_L", "l_P", "J", "J_T", "m", "l_T")      # the fields of Params' cross-field checks
SETTLE_S = 0.5          # the runner's rest settling before each rollout [s]



# ---------------------------------------------------------------------------- the grid


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``["R_z=0,0.1", "l_T=0,0.02"]`` -> ``{"R_z": [0, 0.1], "l_T": [0, 0.02]}`` (names checked)."""
    grid: dict[str, list[float]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not values.strip() or not name:
            raise UsageError(f"--grid {item!r}: expected name=v1,v2,... e.g. --grid R_z=0,0.1,0.2")
        if name not in param_names() and name not in INPUT_NAMES:
            raise UsageError(f"--grid {item!r}: unknown parameter name {name!r}; known: {', '.join(param_names())} "
                             f"and the constant inputs {', '.join(INPUT_NAMES)}")
        if name in grid:
            raise UsageError(f"--grid {name} is given twice; give each parameter once, with all its values")
        try:
            grid[name] = [parse_value(name, v.strip()) for v in values.split(",")]
        except ParameterError as e:
            raise UsageError(f"--grid {item!r}: {e}") from None
        if name in INPUT_NAMES:
            _check_inputs(name, grid[name])
    if not grid:
        raise UsageError("a sweep needs at least one --grid name=v1,v2,...")
    return grid


def _check_inputs(name: str, values) -> None:
    lo, hi = INPUT_RANGE
    for v in values:
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
            raise UsageError(f"--grid {name}={v!r}: a constant input is a duty, allowed {lo:g} .. {hi:g} "
                             "(the motor gets u U_0 volts)")


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes (not how): the identity a resumed sweep must match.

    Attributes:
        scenario: a scenario name of :data:`analytic.SCENARIOS`.
        grid: ``((name, (v1, v2, ...)), ...)``; points are their product, last name fastest.
        params: the base parameters (the scenario's l_L, l_P and then the grid replace fields).
        dt: MuJoCo timestep and output step [s].
        n_steps: rollout length; t_end = n_steps * dt [s].
        integrator: ``rk4`` | ``implicitfast`` | ``euler``.
        physics: the MuJoCo world, ``paper`` | ``real`` (and the predictor's).
        converge: time MuJoCo's first event (first crossing) at dt, dt/2, ... until it moves less than
            max(5 ms, 2 %) (:func:`diffbot_mj.verdicts.converged_first_event`) at every ok point with an
            event on either side (``converged`` column; empty inside the no-slip regime); on ``real``
            with Drake the three-way verdict (``verdict``), whose MuJoCo study is the same.
    """

    scenario: str
    grid: tuple[tuple[str, tuple[float, ...]], ...]
    params: Params
    dt: float
    n_steps: int
    integrator: str = DEFAULT_INTEGRATOR
    physics: str = DEFAULT_PHYSICS
    converge: bool = False
    simulators: tuple[str, ...] = ("mujoco",)

    def __post_init__(self):
        if self.scenario not in _scenario_names():
            raise UsageError(f"--scenario {self.scenario!r}: unknown; known: {', '.join(_scenario_names())}")
        if self.integrator not in INTEGRATORS:
            raise UsageError(f"--integrator {self.integrator!r}: unknown; known: {', '.join(INTEGRATORS)}")
        if not self.grid or any(not vals for _, vals in self.grid):
            raise UsageError("a sweep needs at least one --grid name=v1,v2,... with at least one value")
        if not (isinstance(self.n_steps, int) and self.n_steps >= 1):
            raise UsageError(f"n_steps = {self.n_steps!r}: a sweep needs at least one step")
        if self.physics not in PHYSICS:
            raise UsageError(f"--physics {self.physics!r}: unknown; known: {', '.join(PHYSICS)}")
        if tuple(self.simulators) not in (("mujoco",), ("mujoco", "drake")):
            raise UsageError(f"--simulators {','.join(self.simulators)}: allowed: mujoco or mujoco,drake")
        if self.converge and self.integrator != "rk4":
            raise UsageError(f"--converge with --integrator {self.integrator}: the convergence verdicts rerun "
                             "the rk4 robot only; drop one of the two")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.grid)

    @property
    def closed_loop(self) -> bool:
        """A closed-loop scenario: the controller designed on (16)-(18) drives every point."""
        return self.scenario in CLOSED_LOOP_SCENARIOS

    @property
    def t_end(self) -> float:
        return self.n_steps * self.dt

    @property
    def n_points(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    def point(self, index: int) -> tuple[float, ...]:
        """The grid values of point ``index`` (itertools.product order)."""
        out = []
        for _, vals in reversed(self.grid):
            index, k = divmod(index, len(vals))
            out.append(vals[k])
        return tuple(reversed(out))

    def point_params(self, index: int) -> Params:
        sc = _get_scenario(self.scenario)
        return sc.params(self.params).replace(**{k: v for k, v in zip(self.names, self.point(index))
                                                 if k not in INPUT_NAMES})

    def point_scenario(self, index: int) -> "analytic.scenarios.Scenario":
        """The scenario of point ``index``: its geometry the point's (a gridded l_L, l_P stays), its
        inputs constants where ``u_L`` / ``u_P`` are grid names, its length :attr:`t_end`."""
        import dataclasses

        from analytic.inputs import Constant

        sc = _get_scenario(self.scenario)
        p = self.point_params(index)
        if self.closed_loop:
            return dataclasses.replace(sc, l_L=p.l_L, l_P=p.l_P, t_end=self.t_end)
        inputs = {k: Constant(float(v)) for k, v in zip(self.names, self.point(index)) if k in INPUT_NAMES}
        return dataclasses.replace(sc, l_L=p.l_L, l_P=p.l_P, t_end=self.t_end, **inputs)

    def identity(self) -> dict:
        """JSON-able description; equal identities compute bit-identical rows."""
        import mujoco

        return {"format": FORMAT, "scenario": self.scenario, "grid": {n: list(v) for n, v in self.grid},
                "params": self.params.as_dict(), "dt": self.dt, "n_steps": self.n_steps, "t_end": self.t_end,
                "integrator": self.integrator, "physics": self.physics, "converge": self.converge,
                "mujoco": mujoco.__version__,
                # only when Drake runs: a MuJoCo-only sweep keeps the identity (and resumes) it had
                **({"simulators": list(self.simulators)} if self.simulators != ("mujoco",) else {})}


def make_spec(scenario: str, grid: dict[str, list[float]], params: Params | None = None, dt: float = DEFAULT_DT,
              t_end: float | None = None, integrator: str = DEFAULT_INTEGRATOR, physics: str = DEFAULT_PHYSICS,
              converge: bool = False, simulators: tuple[str, ...] = ("mujoco",)) -> SweepSpec:
    """A checked :class:`SweepSpec` (every error a :class:`UsageError` naming option, value and range).

    Args:
        params: base parameters (default: the physics variant's, :func:`analytic.limits.base_params`).
        t_end: rollout length [s], a whole multiple of ``dt``; default the scenario's.
        physics: ``paper`` | ``real``.
        converge: add the convergence verdict of every ok point with an event (4 more runs each).
        simulators: ``("mujoco",)`` or ``("mujoco", "drake")``: also Drake's first event at every ok point
            (:data:`DRAKE_COLUMNS`; needs the optional extra diffbot-mj[drake]).
    """
    from analytic.limits import base_params

    if physics not in PHYSICS:
        raise UsageError(f"--physics {physics!r}: unknown; known: {', '.join(PHYSICS)}")
    params = base_params(physics) if params is None else params
    if scenario not in _scenario_names():
        raise UsageError(f"--scenario {scenario!r}: unknown; known: {', '.join(_scenario_names())}")
    sc = _get_scenario(scenario)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise UsageError(f"--dt {dt!r}: the timestep must be a finite number > 0 s (e.g. 0.001)")
    dt = float(dt)
    T = sc.t_end if t_end is None else t_end
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not math.isfinite(T) or T <= 0:
        raise UsageError(f"--t-end {T!r}: must be a finite number > 0 s (a whole multiple of --dt {dt:g} s)")
    T = float(T)
    ratio = T / dt
    n = round(ratio)
    # a t_end typed in decimal is a multiple of dt to within a few ulps of the ratio
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        lo, hi = math.floor(ratio), math.ceil(ratio)
        valid = sorted({k * dt for k in (lo, hi) if k >= 1} or {dt})
        raise UsageError(f"--t-end {T:g} s is not a whole multiple of --dt {dt:g} s ({ratio:.6g} steps); "
                         f"the nearest valid values are " + " and ".join(f"{v:.10g} s" for v in valid))
    if integrator not in INTEGRATORS:
        raise UsageError(f"--integrator {integrator!r}: unknown; known: {', '.join(INTEGRATORS)}")
    base = sc.params(params)
    closed = scenario in CLOSED_LOOP_SCENARIOS
    for name, vals in grid.items():
        if name in INPUT_NAMES and closed:
            raise UsageError(f"--grid {name}: scenario {scenario} is closed loop, its controller sets the inputs; "
                             "grid a parameter instead (e.g. T_s, mu, U_0)")
        if name in INPUT_NAMES:
            _check_inputs(name, vals)
            continue
        if name not in param_names():
            raise UsageError(f"--grid {name}: unknown parameter name {name!r}; known: {', '.join(param_names())} "
                             f"and the constant inputs {', '.join(INPUT_NAMES)}")
        for v in vals:
            try:
                base.replace(**{name: v})
            except ParameterError as e:
                raise UsageError(f"--grid {name}={v!r}: {e}") from None
            if closed and name == "T_s":
                _check_closed_loop_timing(float(v), dt, T, f"--grid T_s={v!r}")
    if closed and "T_s" not in grid:
        _check_closed_loop_timing(base.T_s, dt, T, f"parameter T_s = {base.T_s!r} s")
    spec = SweepSpec(scenario, tuple((k, tuple(float(v) for v in vals)) for k, vals in grid.items()), params, dt,
                     int(n), integrator, physics, bool(converge), tuple(simulators))
    # combinations: Params checks l_L + l_P > 0 and J > 0 or J_T + m l_T^2 > 0 across fields; every
    # combination of the grid's values of those fields is checked before anything runs (the other
    # axes were checked one by one above; a point that still fails becomes an "error" row)
    cross = [k for k in spec.names if k in _CROSS_FIELDS]
    axes = dict(spec.grid)
    for combo in itertools.product(*(axes[k] for k in cross)):
        try:
            base.replace(**dict(zip(cross, combo)))
        except ParameterError as e:
            pt = ", ".join(f"{k}={v:g}" for k, v in zip(cross, combo))
            raise UsageError(f"--grid points with {pt}: {e}") from None
    if physics == "real":
        _check_law_range(spec, base)
    return spec


#: the fields the contact law's static sag depends on (contact_law.static_loads, predicted_sag)
_SAG_FIELDS = ("k_wheel", "k_caster", "m", "g", "l_T", "l_K", "l_L", "l_P", "r")


def _check_law_range(spec: SweepSpec, base: Params) -> None:
    """Refuse (exit 2) grid points whose contacts sink out of the contact law's range: such a robot rests on
    its chassis, and its row would be a finding about a robot that has no wheels."""
    from .contact_law import law_range_violations

    axes = [(k, vals) for k, vals in spec.grid if k in _SAG_FIELDS]
    for combo in itertools.product(*(vals for _, vals in axes)):
        point = dict(zip((k for k, _ in axes), combo))
        outside = law_range_violations(base.replace(**point))
        if outside:
            pt = ", ".join(f"{k}={v:g}" for k, v in point.items()) or "every point"
            raise UsageError(f"--grid points with {pt} (--physics real): " + "; ".join(outside))


def _scenario_names() -> list[str]:
    return sorted(analytic.SCENARIOS) + sorted(CLOSED_LOOP_SCENARIOS)


def _get_scenario(name: str):
    return CLOSED_LOOP_SCENARIOS[name] if name in CLOSED_LOOP_SCENARIOS else analytic.get_scenario(name)


def _check_closed_loop_timing(T_s: float, dt: float, t_end: float, what: str) -> None:
    """A closed-loop sweep's sample period: a whole multiple of --dt, and the run a whole number of samples."""
    from analytic.control import check_sample_period

    try:
        check_sample_period(T_s, dt)
    except ValueError as e:
        raise UsageError(f"{what}: {e}") from None
    n = round(t_end / T_s)
    if n < 1 or abs(n * T_s - t_end) > 1e-9 * t_end:
        raise UsageError(f"{what}: the run's {t_end:g} s is not a whole number of controller samples T_s = "
                         f"{T_s:g} s (allowed: --t-end a multiple of T_s)")


# ---------------------------------------------------------------------------- one point


def max_rel_error(tr, ref, p: Params) -> float | None:
    """The README's measure of MuJoCo against a reference: the largest over the signals of
    max |mujoco - ref| / peak |ref|, exactly as ``diffbot compare`` measures each signal
    (:func:`diffbot_mj.comparison.signal_errors`). None when every reference signal is zero
    (the robot is not driven).

    Args:
        tr, ref: trajectories on the same time grid (``tr`` may be the shorter).
    """
    from .comparison import signal_errors

    rel = [e["max_rel"] for e in signal_errors(tr, ref, p).values() if e["scale"] > 0 and e["max_rel"] is not None]
    return max(rel) if rel else None


def validity_columns(spec: SweepSpec, sc, p: Params, tr, rigid) -> tuple[dict, list[str]]:
    """The validity-map columns of one ok point (:data:`VALIDITY_COLUMNS`) and notes for its row.

    Args:
        sc: the point's scenario (:meth:`SweepSpec.point_scenario`); p: its parameters.
        tr: its MuJoCo run; rigid: the rigid-body model on the same time grid.
    """
    from . import events as ev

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
        from .verdicts import converged_first_event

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
    """A verdict's stiffness curves as one note of the point: each simulator's first event converged in dt at every
    stiffness scale (k x s, c x sqrt(s)), ``not converged`` where the dt halving did not settle it."""
    return "stiffness curve (k x s: first event converged in dt): " + "; ".join(
        f"{sim} " + ", ".join(f"x{c['scale']:g} {_onset(c['event']) if c['converged'] else 'not converged'}"
                              for c in curve) for sim, curve in curves.items())


def first_event_window(t_first: float, t_end: float) -> float:
    """The simulated time of a point's first-event studies [s]: :func:`diffbot_mj.verdicts.verdict_window` of the
    later of the two first onsets (prediction, MuJoCo), so that both fall inside it."""
    from .verdicts import verdict_window

    return verdict_window(analytic.limits.Event("tip", "", t_first), t_end)


def _onset(e: dict | None) -> str:
    return "no event" if e is None else f"{e['kind']} {e['contact']} {e['t'] * 1e3:.2f} ms"


def drake_columns(spec: SweepSpec, sc, p: Params, pr, t_first: float | None = None) -> tuple[dict, list[str], dict | None]:
    """:data:`DRAKE_COLUMNS` of one ok point: Drake's run of it (the contact law on ``real``, its stiff contact
    on ``paper``), its first event by first crossing, and with ``converge`` on ``real`` the verdict's label.

    ``t_first``: the later of MuJoCo's and the prediction's first onsets [s] (None: neither has one); the
    verdict's studies simulate :func:`first_event_window` of it and Drake's. Returns (columns, notes, the
    verdict or None).
    """
    from . import events as ev
    from .drake_sim import simulate_drake
    from .verdicts import event_verdict

    notes = []
    td = simulate_drake(sc, p, dt=spec.dt, t_end=spec.t_end, physics=spec.physics, settle_time=SETTLE_S)
    tie = ev.first_tie(ev.crossings(td, p))
    first = min(tie, key=lambda e: e.t) if tie else None
    cols = {"emergent_drake": "valid" if first is None else first.kind,
            "first_event_t_drake": first.t if first else None, "verdict": None,
            # not a column: the run's own stepping CPU seconds, Drake's floor of the point (taken off the row by
            # the sweep's driver: _take_drake_stepping)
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
    """Point ``index``'s row before anything ran: its grid values, status ``error``, every result empty."""
    row = {"index": index, **dict(zip(spec.names, spec.point(index))), "status": "error", "status_reason": "",
           **{c: None for c in RESULT_COLUMNS}, "notes": "", **{c: None for c in _validity(spec)}}
    if spec.closed_loop:
        row.update({c: None for c in CLOSED_LOOP_COLUMNS})
    return row


def run_point(spec: SweepSpec, index: int, trajectory=None) -> dict:
    """One grid point, on a model and an MjData of its own: its CSV row (see the module doc).

    The run's trajectory (every step's contact loads, for the emergent events) lives only
    here: the row keeps its summary (:func:`experiment_row`). ``trajectory``: the point's MuJoCo run made
    by a batched rollout (:mod:`diffbot_mj.sweep_batch`, the same numbers as the run made here); None: run
    it here.
    """
    from .comparison import compare

    row = blank_row(spec, index)
    if spec.closed_loop:
        return _closed_loop_point(spec, index, row)
    try:
        p = spec.point_params(index)
        sc = spec.point_scenario(index)
        # on the robot of real parts every simulator runs the stated contact law (build_model's default there)
        with stage("references"):
            # once per distinct parameter set of this process (sweep_cost.shared_references): a grid over mu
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
    """A point's experiment reduced to its row (filled in place and returned): the experiment's own status
    (:func:`diffbot_mj.checks.status_of` of its judged checks; the agreement with the analytic models is what
    the row's columns measure, not a reason to drop the point), and where it is ``ok`` the final pose against
    both models and the validity columns (:func:`validity_columns`).

    Args:
        exp: the point's judged :class:`~diffbot_mj.comparison.CompareResult` (:func:`diffbot_mj.comparison.compare`,
            or :func:`diffbot_mj.comparison.judge_experiment` of a run simulated elsewhere) with both references.
        row: :func:`blank_row` of the point.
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
    from analytic.closedloop import simulate_closed_loop as simulate_analytic

    from . import events as ev
    from .closedloop import scores, simulate_closed_loop

    try:
        p = spec.point_params(index)
        sc = spec.point_scenario(index)
        from analytic.control import design

        nominal = design(sc.params(spec.params).replace(T_s=p.T_s))
        mj = simulate_closed_loop(sc, p, dt=spec.dt, integrator=spec.integrator, physics=spec.physics,
                                  t_end=spec.t_end, design_=nominal)
        tr = mj.trajectory
        from .comparison import judge_run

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


def _openblas_local_setters() -> list:
    """``openblas_set_num_threads_local`` of every OpenBLAS loaded in this process (numpy's, scipy's)."""
    import ctypes

    out = []
    try:
        with open("/proc/self/maps") as fh:
            libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    except OSError:
        return out
    for lib in libs:
        try:
            fn = ctypes.CDLL(lib).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
        out.append(fn)
    return out


@contextmanager
def one_blas_thread():
    """While inside, in this thread only: OpenBLAS runs single-threaded.

    The sweep already keeps every core busy with points; the analytic references' small
    matrix exponentials then wait for OpenBLAS's own threads, which compete with the points
    for the same cores (16 fig9 points of 0.05 s on 2 busy cores: 2.76-3.28 s with OpenBLAS's
    default, 1.09-1.38 s with one thread). OpenBLAS >= 0.3.27 keeps a per-thread count,
    so other threads of the process are untouched.
    """
    setters = _openblas_local_setters()
    old = [fn(1) for fn in setters]
    try:
        yield
    finally:
        for fn, n in zip(setters, old):
            fn(n)


def run_chunk(spec: SweepSpec, start: int, stop: int) -> list[dict]:
    """Rows of points ``start .. stop-1``: open-loop points rolled out a few at a time in one ``mujoco.rollout``
    (:func:`diffbot_mj.sweep_batch.rows`; memory: a batch's trajectories), the others one at a time."""
    from . import sweep_batch

    with one_blas_thread():
        if sweep_batch.batchable(spec):
            return sweep_batch.rows(spec, start, stop, run_point, SETTLE_S)
        return [run_point(spec, i) for i in range(start, stop)]


def _drop_warning_text(msg: str) -> None:
    """MuJoCo's warning text goes nowhere: each point's own MjData counts its warnings into its status."""


def quiet_mujoco():
    """While inside: MuJoCo's warnings neither print nor append to MUJOCO_LOG.TXT in the current directory."""
    from .runner import mujoco_warnings

    return mujoco_warnings(_drop_warning_text)


def run_chunk_quiet(spec: SweepSpec, start: int, stop: int) -> list[dict]:
    """:func:`run_chunk` in a worker process of its own (Ray): MuJoCo's warning text dropped."""
    with quiet_mujoco():
        return run_chunk(spec, start, stop)


# ---------------------------------------------------------------------------- CSV


def _validity(spec: SweepSpec) -> tuple[str, ...]:
    return VALIDITY_COLUMNS + (DRAKE_COLUMNS if "drake" in spec.simulators else ())


def columns(spec: SweepSpec) -> list[str]:
    return ["index", *spec.names, "status", "status_reason", *RESULT_COLUMNS, "notes", *_validity(spec)] + (
        list(CLOSED_LOOP_COLUMNS) if spec.closed_loop else [])


def csv_text(cols: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, lineterminator="\n")
    # repr of a float round-trips exactly: equal rows are equal bits
    w.writerows([{k: ("" if r.get(k) is None else r.get(k)) for k in cols} for r in rows])
    return buf.getvalue()


def iter_rows(path: Path, spec: SweepSpec, repair: bool = False) -> Iterator[dict]:
    """The complete rows of ``sweep.csv``, one at a time (a torn last line is dropped, and cut off if ``repair``).

    Raises:
        UsageError: the header is not this sweep's, or the rows are not points 0, 1, 2, ... in order.
    """
    cols = columns(spec)
    with open(path, "r+b" if repair else "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        # find the end of the last complete line (an append is cut only at its end)
        cut, pos = size, size
        while pos > 0:
            step = min(65536, pos)
            fh.seek(pos - step)
            block = fh.read(step)
            k = block.rfind(b"\n")
            if k >= 0:
                cut = pos - step + k + 1
                break
            pos -= step
        else:
            cut = 0
        if cut != size and repair:
            fh.truncate(cut)
            fh.flush()
            os.fsync(fh.fileno())
    reader = csv.reader(_lines(path, cut))
    header = next(reader, [])
    if header != cols:
        raise UsageError(f"{path}: its header {header} is not this sweep's {cols}; start afresh with --overwrite")
    n = 0
    for rec in reader:
        if len(rec) != len(cols):
            raise UsageError(f"{path}: row {n} has {len(rec)} fields, expected {len(cols)}; "
                             "the file was changed by hand; start afresh with --overwrite")
        r = dict(zip(cols, rec))
        if r["index"] != str(n):
            raise UsageError(f"{path}: row {n} is point {r['index']}, expected point {n}")
        drake = ("first_event_t_drake",) if "drake" in spec.simulators else ()
        for k in (*spec.names, *RESULT_COLUMNS, *_FLOAT_VALIDITY, *drake):
            try:
                r[k] = float(r[k]) if r[k] != "" else None
            except ValueError:
                raise UsageError(f"{path}: row {n}, column {k}: {r[k]!r} is not a number; the file was changed "
                                 "by hand: start afresh with --overwrite") from None
        for k in ("predicted", "emergent", "converged") + (("emergent_drake", "verdict") if drake else ()):
            r[k] = r[k] or None
        r["index"] = n
        n += 1
        yield r


def _lines(path: Path, limit: int) -> Iterator[str]:
    """The lines of ``path`` up to byte ``limit`` (the rows before a torn last line)."""
    with open(path, "rb") as fh:
        done = 0
        for line in fh:
            done += len(line)
            if done > limit:
                return
            try:
                yield line.decode()
            except UnicodeDecodeError:
                raise UsageError(f"{path}: byte {done - len(line)} onwards is not UTF-8 text, so not a sweep's "
                                 "rows; the file was changed or damaged: start afresh with --overwrite") from None


# ---------------------------------------------------------------------------- the sweep on disk


@dataclass
class SweepOutcome:
    """What a sweep did. ``rows`` only when kept in memory (see :func:`sweep`)."""

    n_points: int
    counts: dict[str, int]
    not_ok: list[tuple[int, str, str]]          # (index, status, reason)
    seconds: float
    engine: str
    startup_s: float = 0.0
    computed: int = 0                           # points computed by this call (the rest were on disk)
    resumed_from: int = 0
    already_complete: bool = False
    rows: list[dict] = field(default_factory=list)
    n_not_ok: int = 0                           # not_ok keeps the first NOT_OK_KEPT of them
    #: the map's MuJoCo stepping against the plugin's own rollout rate (sweep_cost.Throughput); None when no
    #: point was computed or point 0's robot could not be built
    throughput: object = None

    @property
    def ok(self) -> bool:
        return self.n_not_ok == 0

    def summary(self) -> str:
        c = ", ".join(f"{self.counts.get(s, 0)} {s}" for s in STATUSES if self.counts.get(s, 0))
        return f"{self.n_points} point(s): {c}"

    def failure(self) -> str:
        shown = "; ".join(f"point {i} {s} ({r})" for i, s, r in self.not_ok[:10])
        more = f"; and {self.n_not_ok - 10} more (see sweep.csv)" if self.n_not_ok > 10 else ""
        return f"{self.n_not_ok} of {self.n_points} point(s) not ok: {shown}{more}"


class SweepProgress:
    """Points done, rate, time left: on a terminal one line rewritten in place; elsewhere (a log file, a CI
    job) a line with the elapsed time at the first update, at most every :attr:`every_s` after, and at the end."""

    every_s = 5.0

    def __init__(self, stream, total: int, done: int):
        self.stream = stream
        self.tty = stream is not None and getattr(stream, "isatty", lambda: False)()
        self.total, self.start_done, self.t0 = total, done, time.perf_counter()
        self._last: float | None = None

    def update(self, done: int) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        el = now - self.t0
        rate = (done - self.start_done) / el if el > 0 else 0.0
        left = (self.total - done) / rate if rate > 0 else float("nan")
        text = f"[{done}/{self.total}] points, {rate:.1f} points/s, {left:.0f} s left"
        if self.tty:
            self.stream.write(f"\r{text}   " + ("\n" if done == self.total else ""))
        elif done == self.total or self._last is None or now - self._last >= self.every_s:
            self.stream.write(f"sweep: {el:6.1f} s  {text}\n")
            self._last = now
        else:
            return
        self.stream.flush()


def _manifest(spec: SweepSpec, engine: dict, status: str, command: list[str] | None, extra: dict | None = None) -> dict:
    from .outdir import git_commit, versions

    man = {"kind": "diffbot sweep", "status": status, **spec.identity(), "n_points": spec.n_points,
           "engine": engine, "command": list(sys.argv if command is None else command),
           "versions": versions(), "git_commit": git_commit()}
    man.update(extra or {})
    return man


def _write_manifest(out: Path, man: dict) -> None:
    from .outdir import json_safe, write_atomic

    write_atomic(out / MANIFEST_NAME, json.dumps(json_safe(man), indent=2, allow_nan=False) + "\n")


def _differences(old: dict, new: dict) -> list[str]:
    keys = ("format", "scenario", "grid", "params", "dt", "n_steps", "integrator", "physics", "converge", "mujoco")
    diffs = []
    for k in keys:
        if old.get(k) != new.get(k):
            if isinstance(new.get(k), dict) and isinstance(old.get(k), dict):
                sub = sorted(set(old[k]) | set(new[k]))
                diffs += [f"{k}.{s}: was {old[k].get(s)!r}, now {new[k].get(s)!r}" for s in sub
                          if old[k].get(s) != new[k].get(s)]
            else:
                diffs.append(f"{k}: was {old.get(k)!r}, now {new.get(k)!r}")
    return diffs


NOT_OK_KEPT = 1000      # not-ok points listed in the manifest and sweep.md; all of them are in sweep.csv
MD_ROWS = 1000          # a longer table is for sweep.csv, not a page


class _Summary:
    """One pass over the rows: counts, the first not-ok points and rows, the plotted columns.

    Memory: 27 bytes per point (three plotted columns, two verdict codes, the label) plus at most
    MD_ROWS + NOT_OK_KEPT rows.
    """

    def __init__(self, rows: Iterator[dict]):
        from array import array

        from .events import onset_tolerance

        self.counts = {s: 0 for s in STATUSES}
        self.not_ok: list[tuple[int, str, str]] = []
        self.n_not_ok = 0
        self.head: list[dict] = []
        self.vals = {"rigid": array("d"), "paper": array("d"), "err": array("d")}
        # verdict codes: -1 none (not ok, or no prediction), else the index in VERDICTS
        self.codes = {"predicted": array("b"), "emergent": array("b")}
        # the three-way label: -1 none, else the index in MAP_LABELS
        self.labels = array("b")
        names = [n for n, _ in MAP_LABELS]
        # points whose first events are of the same kind on both sides, and those timed apart
        self.n_timed, self.n_late, self.late = 0, 0, []
        self.n = 0
        for r in rows:
            self.n += 1
            self.counts[r["status"]] = self.counts.get(r["status"], 0) + 1
            if r["status"] != "ok":
                self.n_not_ok += 1
                if len(self.not_ok) < NOT_OK_KEPT:
                    self.not_ok.append((r["index"], r["status"], r["status_reason"]))
            if len(self.head) < MD_ROWS:
                self.head.append(r)
            for m in ("rigid", "paper"):
                v = r[f"B_vs_{m}_m"]
                self.vals[m].append(math.nan if v is None else v)
            v = r.get("max_rel_error_vs_rigid")
            self.vals["err"].append(math.nan if v is None else v)
            for k, a in self.codes.items():
                a.append(VERDICTS.index(r[k]) if r.get(k) in VERDICTS else -1)
            self.labels.append(names.index(r["verdict"]) if r.get("verdict") in names else -1)
            tp, tm = r.get("first_event_t_predicted"), r.get("first_event_t_mujoco")
            if tp is not None and tm is not None and r.get("predicted") == r.get("emergent"):
                self.n_timed += 1
                if abs(tm - tp) > onset_tolerance(tp):
                    self.n_late += 1
                    if len(self.late) < 20:
                        self.late.append((r["index"], tp, tm))

    def outcome(self, n_points: int, seconds: float, engine: str) -> SweepOutcome:
        return SweepOutcome(n_points, dict(self.counts), list(self.not_ok), seconds, engine, n_not_ok=self.n_not_ok)


def summarise(rows: Iterator[dict]) -> _Summary:
    """One pass over ``rows`` (dicts as :func:`iter_rows` yields them): what :func:`write_report` and
    :func:`write_validity_map` draw."""
    return _Summary(rows)


def _outcome_from_rows(rows, n_points: int, seconds: float, engine: str) -> SweepOutcome:
    return _Summary(iter(rows)).outcome(n_points, seconds, engine)


def _peak_rss_mib() -> float | None:
    """This process's peak resident memory so far (VmHWM) [MiB], or None off Linux."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def default_chunk(n_points: int, workers: int) -> int:
    """Points per chunk: at least 4 chunks per worker for balance, at most 64 points (a lost chunk costs little)."""
    return max(1, min(64, math.ceil(n_points / (4 * max(1, workers)))))


class SweepInterrupted(Interrupted):
    """A signal ended the sweep; ``kept`` is the folder holding the rows done so far (None: nothing was kept)."""

    def __init__(self, signum: int, kept: Path | None, resume_out: Path | None):
        super().__init__(signum)
        self.kept = kept
        self.resume_out = resume_out


def load_manifest(path: Path) -> dict:
    """``sweep.manifest.json`` read and its shape checked (exit 2 naming the file for anything else)."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UsageError(f"{path}: is not UTF-8 text, so not a sweep manifest; the folder was changed by hand: "
                         "start afresh with --overwrite") from None
    except OSError as e:
        raise UsageError(f"{path}: cannot read it: {e.strerror}") from None
    try:
        man = json.loads(text)
    except ValueError as e:
        raise UsageError(f"{path}: is not valid JSON ({e}): the manifest is damaged; start afresh with "
                         "--overwrite") from None
    shapes = {"history": list, "engine": dict, "grid": dict, "params": dict, "status": str}
    if not isinstance(man, dict):
        raise UsageError(f"{path}: holds {type(man).__name__}, not a sweep manifest (a JSON object): the manifest "
                         "is damaged; start afresh with --overwrite")
    for k, t in shapes.items():
        if k in man and not isinstance(man[k], t):
            raise UsageError(f"{path}: its {k!r} is {man[k]!r}, not a JSON {'array' if t is list else 'object' if t is dict else 'string'}: "
                             "the manifest is damaged; start afresh with --overwrite")
    for k in ("rows", "csv_bytes"):
        if k in man and (isinstance(man[k], bool) or not isinstance(man[k], int) or man[k] < 0):
            raise UsageError(f"{path}: its {k!r} is {man[k]!r}, not a count: the manifest is damaged; start afresh "
                             "with --overwrite")
    return man


def _hash_file(path: Path, limit: int | None = None) -> tuple["hashlib._Hash", int]:
    """(sha256 of the first ``limit`` bytes of ``path`` (all if None), bytes hashed)."""
    import hashlib

    h, done = hashlib.sha256(), 0
    with open(path, "rb") as fh:
        while limit is None or done < limit:
            block = fh.read(1 << 20 if limit is None else min(1 << 20, limit - done))
            if not block:
                break
            h.update(block)
            done += len(block)
    return h, done


def verify_rows(out: Path, spec: SweepSpec, man: dict, complete: bool) -> int:
    """Check ``sweep.csv`` against its manifest (row count, the grid's values, a checksum); the rows kept.

    Raises:
        UsageError: naming the file and what differs.
    """
    csv_path, man_path = out / CSV_NAME, out / MANIFEST_NAME
    if not csv_path.is_file():
        if complete or man.get("rows"):
            raise UsageError(f"{csv_path}: missing, but {man_path} records {man.get('rows', spec.n_points)} row(s); "
                             "start afresh with --overwrite")
        return 0
    rows = 0
    for r in iter_rows(csv_path, spec, repair=not complete):
        if r["index"] >= spec.n_points:
            raise UsageError(f"{csv_path}: row {r['index']} is beyond the grid's {spec.n_points} point(s); "
                             "the file was changed by hand: start afresh with --overwrite")
        want = spec.point(r["index"])
        got = tuple(r[k] for k in spec.names)
        if got != want:
            raise UsageError(f"{csv_path}: row {r['index']} holds " + ", ".join(
                f"{k}={g!r}" for k, g in zip(spec.names, got)) + " but the grid's point there is " + ", ".join(
                f"{k}={w!r}" for k, w in zip(spec.names, want)) + "; start afresh with --overwrite")
        rows += 1
    recorded, nbytes, digest = man.get("rows"), man.get("csv_bytes"), man.get("csv_sha256")
    if complete and rows != spec.n_points:
        raise UsageError(f"{csv_path}: {rows} row(s), but {man_path} says the sweep of {spec.n_points} point(s) is "
                         "complete: the file was cut or changed; start afresh with --overwrite")
    if recorded is not None and rows < recorded:
        raise UsageError(f"{csv_path}: {rows} row(s), but {man_path} records {recorded}: the file was cut; start "
                         "afresh with --overwrite")
    if nbytes is not None and digest is not None:
        h, done = _hash_file(csv_path, nbytes)
        if done != nbytes or h.hexdigest() != digest or (complete and csv_path.stat().st_size != nbytes):
            raise UsageError(f"{csv_path}: its checksum differs from the one {man_path} records (sha256 of the "
                             f"first {nbytes} bytes): the rows were changed; start afresh with --overwrite")
    return rows


def _clean_killed_sweeps(out: Path) -> list[str]:
    """Temporary folders of killed sweeps beside ``out``: kept as ``OUT.interrupted`` when they hold their
    manifest and rows."""
    import shutil

    from .outdir import sibling_names

    _, intr, prefix = sibling_names(out)
    notes = []
    for tmp in sorted(out.absolute().parent.glob(prefix + "*")):
        try:
            pid = int(tmp.name[len(prefix):])
        except ValueError:
            continue
        try:
            os.kill(pid, 0)
            if pid != os.getpid():
                continue                     # a live process's
        except ProcessLookupError:
            pass
        except PermissionError:
            continue
        if tmp.is_symlink() or not tmp.is_dir():
            tmp.unlink()
            continue
        # the manifest is written right after the CSV's header and before any row: a folder without it was
        # killed in between and holds no row, nothing to keep (and OUT.interrupted is never without a manifest)
        if (tmp / CSV_NAME).is_file() and (tmp / MANIFEST_NAME).is_file():
            dst = out.with_name(intr)
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            if not dst.exists():
                os.rename(tmp, dst)
                notes.append(f"a sweep (PID {pid}) was killed before it finished; its rows are kept in {dst} "
                             f"(continue it with --resume --out {dst})")
                continue
        shutil.rmtree(tmp, ignore_errors=True)
    return notes


def run(spec: SweepSpec, out: str | Path, engine=None, resume: bool = False, overwrite: bool = False,
        chunk: int | None = None, progress=sys.stderr, command: list[str] | None = None,
        title: str | None = None, measure_floor: bool = True) -> SweepOutcome:
    """Run ``spec`` into ``out`` (see the module doc); the report is written when every point is done.

    A new sweep into an absent or empty ``out`` writes there (resumable); ``overwrite`` of an earlier sweep is a
    transaction: the new sweep is written beside ``out`` and replaces it only when complete (interrupted, its
    rows go to ``OUT.interrupted``, resumable there), so ``out`` holds the previous complete sweep or the new one.

    Args:
        engine: an engine of :mod:`diffbot_mj.sweep_engines` (default: threads on this machine's cores),
            entered here.
        resume: continue the sweep in ``out`` (same spec, and rows that match its manifest, required).
        overwrite: replace an earlier sweep in ``out``.
        chunk: points per chunk (default :func:`default_chunk`).
        measure_floor: measure the floor and the map's throughput against it (one point's whole run on as many
            threads as the engine has workers: 1.2 CPU s for fig9 on 2 threads; with Drake also Drake's stepping
            of its first 2,000 steps on as many, ~1 CPU s a thread); False: no ``throughput``.

    Returns:
        The outcome; ``outcome.ok`` False when a point is not ok (the caller turns that into exit 1).

    Raises:
        UsageError: ``out`` holds something else, or the resumed sweep differs (named).
        SweepInterrupted: SIGINT / SIGTERM (the rows written so far stay, ready for ``--resume``).
    """
    import shutil

    from . import sweep_engines as engines
    from .outdir import OutputLock, check_not_nested, current_command, sibling_names, signals_raise, validate_out

    out = validate_out(out)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise UsageError(f"--chunk {chunk!r}: must be a whole number >= 1 (points per chunk)")
    command = current_command() if command is None else command
    check_not_nested(out)
    engine = engine if engine is not None else engines.ThreadsEngine()
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    lock = OutputLock(out)
    with lock, signals_raise(), quiet_mujoco():
        check_not_nested(out)
        for note in lock.notes + _clean_killed_sweeps(out):
            print(f"diffbot sweep: {note}", file=sys.stderr)
        ident = spec.identity()
        done_rows = 0
        previous: dict | None = None
        held = out.exists() and any(out.iterdir())
        if resume:
            man_path = out / MANIFEST_NAME
            if not man_path.is_file():
                raise UsageError(f"--resume: {out} holds no sweep ({MANIFEST_NAME} missing); run without --resume")
            previous = load_manifest(man_path)
            diffs = _differences(previous, ident)
            if diffs:
                raise UsageError(f"--resume: {out} holds a different sweep: " + "; ".join(diffs))
            complete = previous.get("status") == "complete"
            done_rows = verify_rows(out, spec, previous, complete)
            if complete:
                summ = _Summary(iter_rows(out / CSV_NAME, spec))
                oc = summ.outcome(spec.n_points, 0.0, previous.get("engine", {}).get("name", "?"))
                oc.already_complete, oc.resumed_from = True, summ.n
                return oc
        elif held and not overwrite:
            raise UsageError(f"--out {out}: holds earlier results; pass --resume to continue the sweep in it, "
                             "--overwrite to replace it, or choose another directory")
        elif held and not (out / MANIFEST_NAME).is_file():
            raise UsageError(f"--out {out}: holds results of another command (no {MANIFEST_NAME}); --overwrite "
                             "replaces an earlier sweep only: choose another directory")
        # where the rows go: OUT itself (new or resumed), or beside it until the new sweep is complete
        work = out.with_name(f"{sibling_names(out)[2]}{os.getpid()}") if held and not resume else out
        interrupted_dir = out.with_name(sibling_names(out)[1])
        csv_path, man_path = work / CSV_NAME, work / MANIFEST_NAME
        t0 = time.perf_counter()
        man: dict = {}
        try:
            with engine:
                # the engine is up before --out is touched: a failed start leaves nothing behind
                if work != out:
                    if work.exists():
                        shutil.rmtree(work)
                    work.mkdir()
                else:
                    out.mkdir(parents=True, exist_ok=True)
                startup = engine.startup_s
                eng_desc = engine.describe()
                n = spec.n_points
                size = chunk or default_chunk(n, engine.workers)
                start_time = _now()
                if done_rows == 0:
                    from .outdir import write_atomic
                    write_atomic(csv_path, csv_text(columns(spec), [dict(zip(columns(spec), columns(spec)))]))
                hasher, nbytes = _hash_file(csv_path)
                man = _manifest(spec, eng_desc, "running", command,
                                {"chunk": size, "start": start_time, "resumed_from": done_rows,
                                 "rows": done_rows, "csv_bytes": nbytes, "csv_sha256": hasher.hexdigest(),
                                 "history": (previous or {}).get("history", []) + [
                                     {"start": start_time, "resumed_from": done_rows, "engine": eng_desc}]})
                _write_manifest(work, man)
                bounds = [(a, min(a + size, n)) for a in range(done_rows, n, size)]
                prog = SweepProgress(progress, n, done_rows)
                floor_run, floor = _floor_before(spec, engine.workers) if bounds and measure_floor else (None, None)
                drake_run, drake_floor = (_drake_floor_before(spec, engine.workers) if floor is not None
                                          else (None, None))
                drake_ran = [0, 0.0]
                t_run, cpu0, sched0 = time.perf_counter(), cpu_seconds(), sched_seconds()
                cols = columns(spec)
                with open(csv_path, "a", newline="") as fh:
                    for rows in engine.map_ordered(run_chunk if engine.in_process else run_chunk_quiet, spec, bounds):
                        _take_drake_stepping(rows, drake_ran)
                        with stage("writing"):
                            text = csv_text(cols, rows).encode()
                            fh.write(text.decode())
                            fh.flush()
                            os.fsync(fh.fileno())
                            hasher.update(text)
                            nbytes += len(text)
                            # the manifest follows the rows: --resume checks the rows it records against it
                            man.update(rows=rows[-1]["index"] + 1, csv_bytes=nbytes, csv_sha256=hasher.hexdigest())
                            _write_manifest(work, man)
                        prog.update(rows[-1]["index"] + 1)
                seconds = time.perf_counter() - t_run
                cpu = cpu_seconds() - cpu0 if engine.in_process else None
                sched = _sched_since(sched0) if engine.in_process else None
                floor = _floor_after(floor_run, floor)
                drake_floor = _floor_after(drake_run, drake_floor)
        except BaseException as e0:
            from .errors import critical_enter, critical_leave, interrupt_in

            e = interrupt_in(e0)            # a signal, also one that cut a lazy import short
            if e is None:
                if work != out:
                    shutil.rmtree(work, ignore_errors=True)     # the previous sweep stays in OUT
                raise
            kept = resume_out = None
            critical_enter()                # a second signal must not cut the keeping of the rows
            try:
                if man and csv_path.is_file():
                    man.update(status="interrupted", end=_now(), reason=str(e))
                    try:
                        _write_manifest(work, man)
                    except OSError:
                        pass
                    if work != out:
                        if interrupted_dir.is_dir() and not interrupted_dir.is_symlink():
                            shutil.rmtree(interrupted_dir)
                        if not interrupted_dir.exists():
                            os.rename(work, interrupted_dir)
                            kept = resume_out = interrupted_dir
                    else:
                        kept = resume_out = out
                elif work != out:
                    shutil.rmtree(work, ignore_errors=True)
            finally:
                try:
                    critical_leave()
                except Interrupted:
                    pass
            raise SweepInterrupted(e.signum, kept, resume_out) from None
        rss_sweep = _peak_rss_mib()
        summ = _Summary(iter_rows(csv_path, spec))
        if summ.n != n:
            raise CheckFailed(f"{csv_path}: {summ.n} rows after the sweep, expected {n}")
        oc = summ.outcome(n, seconds, eng_desc["name"])
        oc.startup_s, oc.computed, oc.resumed_from = startup, n - done_rows, done_rows
        if floor is not None and (drake_floor is not None or "drake" not in spec.simulators):
            oc.throughput = throughput(spec, oc.computed, seconds, engine.workers, floor, cpu, sched,
                                       drake_floor, *drake_ran)
        from .errors import critical_enter, critical_leave
        critical_enter()                 # the report, the manifest and the exchange are not cut by a signal
        try:
            with stage("report"):
                write_report(work, spec, summ, title or default_title(spec), oc)
            man.update({"status": "complete", "end": _now(), "seconds": seconds, "startup_s": startup,
                        "wall_s": time.perf_counter() - t0, "counts": oc.counts,
                        "verdict": "ok" if oc.ok else "failed", "n_not_ok": oc.n_not_ok,
                        "not_ok": [{"index": i, "status": s, "reason": r} for i, s, r in oc.not_ok],
                        "peak_rss_mib_after_points": rss_sweep, "peak_rss_mib_after_report": _peak_rss_mib(),
                        **({"throughput": oc.throughput.as_dict()} if oc.throughput is not None else {})})
            _write_manifest(work, man)
            if work != out:
                from .outdir import exchange_into

                exchange_into(work, out)
        finally:
            critical_leave()
        return oc


def _floor_before(spec: SweepSpec, workers: int):
    """The floor's robot (:class:`diffbot_mj.sweep_cost.FloorRun` on ``workers`` threads) and the first half of its
    run, measured before the points: (None, None) where point 0's robot cannot be built or the scenario has no
    open-loop inputs (its points say why). :func:`_floor_after` measures the second half after them, so that a
    load that changes during the map weighs on both sides."""
    if spec.closed_loop:
        return None, None
    try:
        with one_blas_thread(), stage("floor"):
            fr = FloorRun(spec, threads=workers)
            return fr, fr.measure(max(1, fr.n // 2))
    except (ValueError, RuntimeError, ArithmeticError):
        return None, None


def _floor_after(fr, before):
    """Both halves of the floor's run as one (``before`` alone where nothing is left or the second half fails)."""
    if fr is None or fr.done >= fr.n:
        return before
    try:
        with one_blas_thread(), stage("floor"):
            return before.combined(fr.measure())
    except (ValueError, RuntimeError, ArithmeticError):
        return before


def _drake_floor_before(spec: SweepSpec, workers: int):
    """Drake's floor (:class:`diffbot_mj.sweep_cost.DrakeFloorRun` of point 0 on ``workers`` threads) and the first
    half of its run, as :func:`_floor_before` measures MuJoCo's: (None, None) for a MuJoCo-only sweep, or where
    point 0's Drake robot cannot be built (the map then records no throughput: its floor is not known)."""
    if "drake" not in spec.simulators:
        return None, None
    from .drake_sim import DrakeMissing
    from .sweep_cost import DrakeFloorRun

    try:
        with one_blas_thread(), stage("floor"):
            fr = DrakeFloorRun(spec, threads=workers, settle_time=SETTLE_S)
            return fr, fr.measure(max(1, fr.n // 2))
    except (ValueError, RuntimeError, ArithmeticError, DrakeMissing):
        return None, None


def _take_drake_stepping(rows: list[dict], acc: list) -> None:
    """Add to ``acc`` = [points that ran Drake, their own stepping CPU seconds or None where one is not known] the
    Drake runs of ``rows`` (a sweep with Drake's ok points: their ``emergent_drake`` is set), taking each row's
    :data:`DRAKE_STEPPING_KEY` off it."""
    for r in rows:
        cpu = r.pop(DRAKE_STEPPING_KEY, None)
        if r.get("emergent_drake") is not None:
            acc[0] += 1
            acc[1] = None if cpu is None or acc[1] is None else acc[1] + cpu


def _sched_since(start):
    """(on a CPU, waiting for one) thread-seconds since ``start`` (:func:`diffbot_mj.sweep_cost.sched_seconds`)."""
    now = sched_seconds()
    return None if now is None or start is None else (now[0] - start[0], now[1] - start[1])


def _now() -> str:
    import datetime as _dt

    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def default_title(spec: SweepSpec) -> str:
    return (f"{spec.scenario}: MuJoCo ({spec.physics} physics, plugin, {spec.integrator}, dt {spec.dt:g} s, "
            f"t_end {spec.t_end:g} s) over " + " x ".join(spec.names))


def sweep(scenario: str, grid: dict[str, list[float]], params: Params | None = None, dt: float = DEFAULT_DT,
          integrator: str = DEFAULT_INTEGRATOR, t_end: float | None = None, threads: int | None = None, progress=None,
          engine=None, physics: str = DEFAULT_PHYSICS, converge: bool = False,
          simulators: tuple[str, ...] = ("mujoco",)) -> SweepOutcome:
    """Run the grid in memory (no files): ``outcome.rows`` in grid order. See the module doc.

    ``params`` None: the physics variant's base parameters; ``simulators``: as :func:`make_spec`."""
    from . import sweep_engines as engines

    spec = make_spec(scenario, grid, params, dt=dt, t_end=t_end, integrator=integrator, physics=physics,
                     converge=converge, simulators=tuple(simulators))
    engine = engine if engine is not None else engines.ThreadsEngine(threads)
    rows: list[dict] = []
    with engine, quiet_mujoco():
        floor_run, floor = _floor_before(spec, engine.workers)
        drake_run, drake_floor = _drake_floor_before(spec, engine.workers) if floor is not None else (None, None)
        t0, cpu0, sched0 = time.perf_counter(), cpu_seconds(), sched_seconds()
        size = default_chunk(spec.n_points, engine.workers)
        bounds = [(a, min(a + size, spec.n_points)) for a in range(0, spec.n_points, size)]
        drake_ran = [0, 0.0]
        for r in engine.map_ordered(run_chunk if engine.in_process else run_chunk_quiet, spec, bounds):
            _take_drake_stepping(r, drake_ran)
            rows += r
        seconds = time.perf_counter() - t0
        cpu = cpu_seconds() - cpu0 if engine.in_process else None
        sched = _sched_since(sched0) if engine.in_process else None
        floor = _floor_after(floor_run, floor)
        drake_floor = _floor_after(drake_run, drake_floor)
    oc = _outcome_from_rows(rows, spec.n_points, seconds, engine.describe()["name"])
    oc.rows, oc.computed, oc.startup_s = rows, len(rows), engine.startup_s
    if floor is not None and (drake_floor is not None or "drake" not in spec.simulators):
        oc.throughput = throughput(spec, len(rows), seconds, engine.workers, floor, cpu, sched,
                                   drake_floor, *drake_ran)
    return oc


# ---------------------------------------------------------------------------- report


def write_report(out: Path, spec: SweepSpec, summ: "_Summary", title: str, oc: SweepOutcome) -> list[Path]:
    """``sweep.md`` and ``sweep.png`` from one pass over ``sweep.csv``; not-ok points are blank, never numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .outdir import write_atomic

    names = spec.names
    num = [*names, "status", *RESULT_COLUMNS, *VALIDITY_COLUMNS]
    lines = [f"# {title}\n", f"{oc.summary()}; {oc.engine} engine; {oc.seconds:.2f} s of rollouts"
             + (f" (resumed at point {oc.resumed_from})" if oc.resumed_from else "") + ".\n"]
    lines += validity_lines(spec, summ)
    rows = summ.head
    if oc.not_ok:
        lines += [f"## Points that are not results ({oc.n_not_ok}"
                  + (f", the first {len(oc.not_ok)} listed" if oc.n_not_ok > len(oc.not_ok) else "") + ")\n", "| index | " + " | ".join(names) + " | status | reason |",
                  "|" + "---|" * (len(names) + 3)]
        lines += [f"| {i} | " + " | ".join(f"{v:.6g}" for v in spec.point(i)) + f" | {s} | {r.replace('|', '/')} |"
                  for i, s, r in oc.not_ok[:MD_ROWS]]
        lines.append("")

    def cell(r, c):
        v = r[c]
        return "" if v is None else (v if isinstance(v, str) else f"{v:.6g}")

    lines += ["## Results\n", "| " + " | ".join(num) + " |", "|" + "---|" * len(num)]
    lines += ["| " + " | ".join(cell(r, c) for c in num) + " |" for r in rows]
    if summ.n > len(rows):
        lines.append(f"\n({summ.n - len(rows)} more rows in {CSV_NAME}.)")
    md = write_atomic(out / "sweep.md", "\n".join(lines) + "\n")

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for a, model in zip(ax, ("rigid", "paper")):
        val = np.frombuffer(summ.vals[model], dtype=float) * 1e3
        if len(names) == 2:
            xs, ys = list(dict(spec.grid)[names[0]]), list(dict(spec.grid)[names[1]])
            Z = np.asarray(val, float).reshape(len(xs), len(ys)).T
            im = a.imshow(Z, origin="lower", aspect="auto", cmap="viridis",
                          extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
            if len(xs) * len(ys) <= 100:
                a.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
                a.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
                for (yy, xx), v in np.ndenumerate(Z):
                    a.text(xx, yy, "not ok" if np.isnan(v) else f"{v:.3g}", ha="center", va="center", color="w",
                           fontsize=8)
            a.set_xlabel(names[0])
            a.set_ylabel(names[1])
            fig.colorbar(im, ax=a, label="mm")
        else:
            x0 = np.asarray(dict(spec.grid)[names[0]])
            x = x0[(np.arange(summ.n) // (spec.n_points // len(x0))) % len(x0)]
            a.plot(x, val, "o", ms=3)
            a.set_xlabel(names[0] + ("" if len(names) == 1 else " (all other grid values)"))
            a.set_ylabel("mm")
        a.set_title(f"final |B_MuJoCo - B_{model}| (blank: not ok)")
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    png = write_atomic(out / "sweep.png", buf.getvalue())
    return [out / CSV_NAME, md, png, *write_validity_map(out, spec, summ, title)]


def _boundaries(values, codes) -> list[tuple[float, float, str, str]]:
    """(a, b, left, right): neighbouring grid values a < b whose verdicts differ (1-parameter grids)."""
    out = []
    for k in range(len(values) - 1):
        c0, c1 = int(codes[k]), int(codes[k + 1])
        if c0 >= 0 and c1 >= 0 and (c0 == 0) != (c1 == 0):
            out.append((values[k], values[k + 1], VERDICTS[c0], VERDICTS[c1]))
    return out


def validity_lines(spec: SweepSpec, summ: "_Summary") -> list[str]:
    """The validity map's summary for sweep.md: agreement counts, and the boundaries of a 1-parameter grid."""
    pred = np.frombuffer(summ.codes["predicted"], dtype=np.int8)
    em = np.frombuffer(summ.codes["emergent"], dtype=np.int8)
    have = em >= 0
    both = have & (pred >= 0)
    agree = both & (pred == em)
    lines = [f"## Where the {spec.physics}-physics model holds\n",
             f"Predicted (rigid-body loads and friction demand) and emergent (MuJoCo's own contact forces) "
             f"first-event verdicts agree at {int(agree.sum())} of {int(both.sum())} ok point(s) with a "
             f"prediction; {int((have & (pred < 0)).sum())} ok point(s) have no prediction (reason in notes).\n"]
    bad = np.flatnonzero(both & (pred != em))
    if bad.size:
        lines.append("They differ at point(s) " + ", ".join(
            f"{i} ({', '.join(f'{n}={v:g}' for n, v in zip(spec.names, spec.point(int(i))))}: predicted "
            f"{VERDICTS[pred[i]]}, MuJoCo {VERDICTS[em[i]]})" for i in bad[:20])
            + (f" and {bad.size - 20} more" if bad.size > 20 else "") + ".\n")
    if summ.n_timed:
        lines.append(f"Where both sides see the same first event, its onsets agree within max(5 ms, 2 %) at "
                     f"{summ.n_timed - summ.n_late} of {summ.n_timed} point(s)"
                     + ("; apart at " + ", ".join(f"point {i} (predicted {tp:.4g} s, MuJoCo {tm:.4g} s)"
                                                  for i, tp, tm in summ.late)
                        + (f" and {summ.n_late - len(summ.late)} more" if summ.n_late > len(summ.late) else "")
                        if summ.n_late else "") + ".\n")
    if len(spec.names) == 1:
        vals = list(spec.grid[0][1])
        for who, codes in (("predicted", pred), ("MuJoCo", em)):
            b = _boundaries(vals, codes)
            lines.append(f"{who}: " + ("; ".join(f"{l} at {spec.names[0]} = {x0:g}, {r} at {x1:g}"
                                                  for x0, x1, l, r in b) or "no boundary inside the grid") + ".")
        lines.append("")
    return lines


def write_validity_map(out: Path, spec: SweepSpec, summ: "_Summary", title: str) -> list[Path]:
    """``validity.png`` and ``validity.svg``: max_rel_error_vs_rigid (log scale) with the predicted boundary.

    A 2-parameter grid is a heat map (grey: not ok), the cells the prediction calls not
    valid hatched and the boundary between predicted valid and not valid drawn in red,
    the cells where MuJoCo's own contacts show an event marked x; a 1-parameter grid is a
    line plot with the same marks. Where the sweep ran the three-way verdict (``verdict``), each point is
    lettered with its label (:data:`MAP_LABELS`). Other grids get no map (returns []).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .outdir import write_atomic

    names = spec.names
    if len(names) not in (1, 2):
        return []
    err = np.frombuffer(summ.vals["err"], dtype=float)
    pred = np.frombuffer(summ.codes["predicted"], dtype=np.int8)
    em = np.frombuffer(summ.codes["emergent"], dtype=np.int8)
    lab = np.frombuffer(summ.labels, dtype=np.int8)
    letters = [c for _, c in MAP_LABELS]
    pos = err[np.isfinite(err) & (err > 0)]
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    handles = [Line2D([], [], color="red", lw=2.5, label="predicted boundary (valid | event)"),
               Patch(facecolor="none", edgecolor="red", hatch="//", label="predicted: not valid"),
               Line2D([], [], color="k", marker="x", ls="none", ms=8, label="MuJoCo: not valid")]
    if len(names) == 2:
        xs, ys = list(dict(spec.grid)[names[0]]), list(dict(spec.grid)[names[1]])
        nx, ny = len(xs), len(ys)
        Z = err.reshape(nx, ny).T
        P = pred.reshape(nx, ny).T
        E = em.reshape(nx, ny).T
        L = lab.reshape(nx, ny).T
        norm = LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.0001)) if pos.size else None
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
        im = ax.pcolormesh(np.arange(nx + 1) - 0.5, np.arange(ny + 1) - 0.5, np.ma.masked_invalid(Z),
                           norm=norm, cmap=cmap)
        fig.colorbar(im, ax=ax, label="max |MuJoCo - rigid| / peak |rigid| (log)")
        for (j, i), c in np.ndenumerate(P):
            if c > 0:
                ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="//", edgecolor="red",
                                           lw=0))
            if E[j, i] > 0:
                ax.plot(i, j, "kx", ms=8)
            if L[j, i] >= 0:
                ax.text(i, j + 0.3, letters[L[j, i]], ha="center", va="center", fontsize=9, fontweight="bold",
                        color="black", bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
            if i + 1 < nx and c >= 0 and P[j, i + 1] >= 0 and (c == 0) != (P[j, i + 1] == 0):
                ax.plot([i + 0.5, i + 0.5], [j - 0.5, j + 0.5], color="red", lw=2.5)
            if j + 1 < ny and c >= 0 and P[j + 1, i] >= 0 and (c == 0) != (P[j + 1, i] == 0):
                ax.plot([i - 0.5, i + 0.5], [j + 0.5, j + 0.5], color="red", lw=2.5)
        step_x, step_y = max(1, nx // 12), max(1, ny // 12)
        ax.set_xticks(range(0, nx, step_x), [f"{v:g}" for v in xs[::step_x]])
        ax.set_yticks(range(0, ny, step_y), [f"{v:g}" for v in ys[::step_y]])
        ax.set_xlim(-0.5, nx - 0.5)
        ax.set_ylim(-0.5, ny - 0.5)
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        handles.append(Patch(facecolor="0.8", label="not ok (no result)"))
    else:
        x = np.asarray(spec.grid[0][1], float)
        ok = np.isfinite(err) & (err > 0)
        ax.plot(x[ok], err[ok], "o-", color="C0", ms=4, label="max rel. error vs rigid")
        # a grid cell reaches halfway to its neighbours
        mid = 0.5 * (x[1:] + x[:-1])
        lo = np.concatenate([[x[0] - (mid[0] - x[0]) if len(x) > 1 else x[0] - 0.5], mid])
        hi = np.concatenate([mid, [x[-1] + (x[-1] - mid[-1]) if len(x) > 1 else x[-1] + 0.5]])
        for k in range(len(x)):
            if pred[k] > 0:
                ax.axvspan(lo[k], hi[k], facecolor="none", edgecolor="red", hatch="//", lw=0)
            if em[k] > 0 and ok[k]:
                ax.plot(x[k], err[k], "kx", ms=8)
            if lab[k] >= 0 and ok[k]:
                ax.annotate(letters[lab[k]], (x[k], err[k]), xytext=(0, 9), textcoords="offset points", ha="center",
                            fontsize=9, fontweight="bold")
        for x0, x1, _, _ in _boundaries(list(x), pred):
            ax.axvline(0.5 * (x0 + x1), color="red", lw=2.5)
        if pos.size:
            ax.set_yscale("log")
        ax.set_xlabel(names[0])
        ax.set_ylabel("max |MuJoCo - rigid| / peak |rigid|")
        handles.insert(0, Line2D([], [], color="C0", marker="o", label="max rel. error vs rigid"))
    used = sorted({int(c) for c in lab if c >= 0})
    if used:
        handles.append(Line2D([], [], ls="none", label="label (MuJoCo, Drake, prediction): "
                              + ", ".join(f"{MAP_LABELS[c][1]} {MAP_LABELS[c][0]}" for c in used)))
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.85)
    ax.set_title("validity map: MuJoCo against the rigid-body model", fontsize=10)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    paths = []
    for name, fmt in zip(MAP_NAMES, ("png", "svg")):
        buf = io.BytesIO()
        # an SVG carries its creation date and random element ids unless told not to: equal sweeps, equal files
        with matplotlib.rc_context({"svg.hashsalt": "diffbot-sweep-validity"}):
            fig.savefig(buf, format=fmt, dpi=110, metadata={"Date": None} if fmt == "svg" else None)
        paths.append(write_atomic(out / name, buf.getvalue()))
    plt.close(fig)
    return paths


__all__ = ["STATUSES", "RESULT_COLUMNS", "VALIDITY_COLUMNS", "DRAKE_COLUMNS", "DRAKE_STEPPING_KEY", "drake_columns", "stiffness_note", "first_event_window", "VERDICTS", "MAP_LABELS",
           "SweepSpec", "SweepOutcome", "parse_grid",
           "make_spec", "run_point", "blank_row", "experiment_row", "run_chunk", "max_rel_error",
           "validity_columns", "run", "sweep", "write_report", "write_validity_map", "summarise", "default_chunk",
           "Interrupted", "SweepInterrupted", "load_manifest", "verify_rows", "one_blas_thread",
           "quiet_mujoco", "run_chunk_quiet", "columns", "csv_text", "iter_rows", "SweepProgress", "default_title",
           "validity_lines", "CLOSED_LOOP_COLUMNS"]


