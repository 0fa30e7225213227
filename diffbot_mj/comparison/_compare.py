"""MuJoCo vs the analytic models: metrics, a printed table, a verdict that names what broke.

Tolerances (:data:`TOLERANCES`) are measured error budgets at dt = 1 ms, scaled
linearly with dt (see README.md "Error budget" and tests/test_mujoco_agreement.py):

* ``rk4``: the integrator's own error is negligible (4th order); the budget is
  MuJoCo's soft contact: its velocity feedback 2/timeconst (timeconst = 2 dt)
  lets the wheels slide sideways at v_B omega_B timeconst / 2 while turning, so
  B strays from the rigid path by a distance of scale v_B timeconst / 2 (0.068 mm
  in fig9; measured 0.030 to 0.096 mm over the turn) and the wheel speeds pick up
  ~1e-5 relative. Linear in dt.
* ``euler`` / ``implicitfast``: first order in dt; the current loop (L/R = 25 ms)
  dominates: ~1e-2 relative at dt = 1 ms.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

import analytic
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR
from analytic.trajectory import SIGNALS
from analytic import PAPER, Params, get_case, get_scenario
from analytic.inputs import Constant
from analytic.scenarios import CASES, Case, Scenario

from analytic.integration_error import rk4_error

from ..checks import Check, failures_of, findings_of, severity_for, status_of, verdict_lines
from ._feasibility import Thresholds, assess
from ..simulation import speed_bound, warning_cause
from ..simulation import simulate_scenario
from ..events import contact_trust


__all__ = ["SCHEMA_VERSION", "POINTS", "MODELS", "TOLERANCES", "STEADY_TOLERANCES", "JUMP_MARGIN", "CompareResult",
           "settle_time", "case_scenario", "signal_errors", "judge_run", "judge_experiment", "compare"]


#: the version of ``metrics.json``'s layout: 2 added ``schema_version``, ``physics``, ``checks`` (every
#: check with its value, tolerance and severity) and ``findings`` to every experiment, run-all's included;
#: 3 added each check's ``cause``, the run's ``status`` and ``status_reason`` (:func:`checks.status_of`), and
#: the checks "no jump in B's path", "analytic references finite" and, in the paper's world too, "contacts
#: carry the robot's weight"
SCHEMA_VERSION = 3

#: a jump: B moving in one step farther than JUMP_MARGIN x the fastest motion of this robot
#: (:func:`diffbot_mj.simulation.speed_bound`) x dt; 10x leaves room for impacts
JUMP_MARGIN = 10.0

POINTS = ("B", "L", "P", "K")
MODELS = ("rigid", "paper")

#: per integrator at dt = 1 ms: max error relative to the signal's peak, and the
#: final distance of B and of every contact point [m]. Scaled by dt / 1 ms.
TOLERANCES = {
    "rk4": {"signal_rel": 2e-5, "position": 1e-4},
    "implicitfast": {"signal_rel": 2e-2, "position": 3e-4},
    "implicit": {"signal_rel": 2e-2, "position": 3e-4},
    "euler": {"signal_rel": 2e-2, "position": 3e-4},
}
#: RK4's truncation error enters the budget on top of the contacts' share above (which is first order in dt and
#: holds at 1-2 ms, where RK4's own error is below 1e-7 of any peak): twice the error that
#: ``analytic.integration_error.rk4_error`` computes for the paper's model at the run's dt, which equals
#: MuJoCo's measured error against the rigid model to three digits where it dominates (i_L and i_P on fig9
#: at 5 and 10 ms); the factor 2 covers the rigid model's centre-of-gravity terms and the contacts' share.
INTEGRATION_MARGIN = 2.0
#: steady states (cases A-D): relative error of the final sample
STEADY_TOLERANCES = {"rk4": 2e-5, "implicitfast": 2e-2, "implicit": 2e-2, "euler": 2e-2}


@dataclass
class CompareResult:
    """One experiment's result: what every consumer (CLI, run-all, the log, plots, renders) reads.

    Attributes:
        metrics: everything measured, JSON-ready (``metrics.json``): agreement per model and
            signal, tolerances, feasibility, notes, MuJoCo's warnings.
        table: the printed comparison (notes, feasibility and verdict included).
        ok: feasibility holds and MuJoCo agrees with the rigid model within the tolerances.
        failures: the messages of the checks that failed it (:func:`checks.failures_of`).
        checks: every check, passed or not, each with its value, tolerance and severity
            (:class:`diffbot_mj.checks.Check`): the verdict, ``failures``, ``metrics["findings"]``,
            ``metrics["checks"]``, the table and the log's ``/log`` lines all come from these.
        physics: the world the run simulated, ``paper`` or ``real`` (what the checks' severities follow).
        trajectory: the MuJoCo run (:class:`analytic.Trajectory`, time-first; its extra
            columns carry the contacts: normal loads N_*, friction demand fd_*, slip_*).
        references: the analytic trajectories of a scenario on the same grid,
            ``{"rigid": ..., "paper": ...}`` (computed once per experiment; empty for a case).
        steady_states: a case's analytic steady states ``{"rigid": {...}, "paper": {...}}``
            (eq. 15 and the rigid model's; computed once; empty for a scenario).
        scenario: the :class:`analytic.Scenario` that ran (a case's run from rest included).
        params: the parameters of the run (the scenario's geometry applied).
        feasibility: the paper's assumptions checked on the run (:class:`Feasibility`).
        timings: wall seconds of ``simulation``, ``references`` and ``comparison``.
        simulations: the other simulators' runs of the same experiment, ``{"drake": Trajectory}`` (in MuJoCo's
            columns; empty without ``--simulators mujoco,drake``): the log draws them beside MuJoCo.
    """

    metrics: dict
    table: str
    ok: bool
    failures: list = field(default_factory=list)
    trajectory: object = None
    references: dict = field(default_factory=dict)
    steady_states: dict = field(default_factory=dict)
    scenario: Scenario | None = None
    params: Params | None = None
    feasibility: object = None
    timings: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)
    physics: str = "paper"
    simulations: dict = field(default_factory=dict)

    def __str__(self) -> str:
        return self.table

    @property
    def status(self) -> str:
        """``ok``, or why the run cannot be trusted (:data:`diffbot_mj.checks.CAUSES`): :func:`checks.status_of`."""
        return status_of(self.checks)[0]

    @property
    def status_reason(self) -> str:
        """The message of the trust check that set :attr:`status` ("" when ok)."""
        return status_of(self.checks)[1]


def settle_time(p: Params, rel: float = 1e-6) -> float:
    """Time for the slowest mode of the paper model to decay to ``rel`` [s], rounded up to 1 s.

    Args:
        p: the parameters whose reduced state space (:func:`analytic.reduced_state_space`) gives the modes.
        rel: the fraction of its initial amplitude the slowest mode decays to (1e-6: to a millionth).

    Returns:
        The settle time [s], a whole number of seconds.
    """
    lam = np.linalg.eigvals(analytic.reduced_state_space(p).A)
    slow = float(np.min(np.abs(lam.real)))
    return float(math.ceil(math.log(1.0 / rel) / slow))


def case_scenario(c: Case, p: Params) -> Scenario:
    """The run from rest of a steady-state case: its constant inputs held for its :func:`settle_time`.

    Args:
        c: the case (``A``..``D``): its inputs u_L, u_P and geometry l_L, l_P.
        p: the base parameters (the case's geometry applied on top to compute the settle time).

    Returns:
        The :class:`analytic.Scenario` ``case<name>`` with the case's constant inputs and geometry,
        lasting the settle time [s].
    """
    T = settle_time(c.params(p))
    return Scenario(f"case{c.name}", Constant(c.u_L), Constant(c.u_P), T, l_L=c.l_L, l_P=c.l_P,
                    figure=f"{c.table} (steady state, run {T:.0f} s from rest)")


def signal_errors(tr, ref, p: Params) -> dict[str, dict]:
    """MuJoCo against one reference on the same grid, per signal of :data:`SIGNALS`: ``max_abs``,
    ``max_rel`` (max |tr - ref| / scale; None if not finite), ``peak`` (max |ref|), ``scale``, ``t_worst``.

    The scale is the reference's peak, except for a signal that is zero by symmetry (omega_B in
    fig8): it has no peak of its own and is measured against what the wheel speeds would give it.
    ``tr`` may be shorter than ``ref`` (a run that stopped): its samples are compared.

    Args:
        tr: the MuJoCo run (:class:`analytic.Trajectory` with the columns of :data:`SIGNALS`), n samples.
        ref: the reference on the same time grid, at least n samples.
        p: the run's parameters (the wheel radius r_G [m], track [m] and l_L, l_P [m] set the scales of the
            signals that are zero by symmetry).

    Returns:
        ``{signal: {"max_abs", "max_rel", "peak", "scale", "t_worst"}}``: max_abs, peak and scale in the
        signal's unit, max_rel relative to scale, t_worst [s].
    """
    n = len(tr.t)
    peaks = {s: float(np.max(np.abs(ref[s][:n]))) for s in SIGNALS}
    w_pk = max(peaks["omega_L"], peaks["omega_P"])
    floors = {"omega_B": p.r_G * w_pk / p.track, "v_B": p.r_G * w_pk * min(p.l_L, p.l_P) / p.track,
              "i_L": 0.0, "i_P": 0.0, "omega_L": 0.0, "omega_P": 0.0}
    out = {}
    for s in SIGNALS:
        e = np.abs(tr[s] - ref[s][:n])
        peak = peaks[s]
        sc_s = max(peak, floors[s]) if peak < 1e-6 * max(floors[s], 1e-300) or peak == 0 else peak
        out[s] = {"max_abs": _f(np.max(e)), "max_rel": _f(np.max(e) / sc_s if sc_s else np.inf),
                  "peak": peak, "scale": sc_s, "t_worst": float(tr.t[int(np.nanargmax(e))])
                  if np.any(np.isfinite(e)) else None}
    return out


def judge_run(tr, p: Params, physics: str = "paper", thresholds: Thresholds = Thresholds()) -> tuple[list, object]:
    """Every check of one simulator run on its own (no reference needed), judged for the world it ran in.

    The paper's assumptions (:func:`diffbot_mj.comparison._feasibility.assess`), then the run's trust beyond the
    runner's own stop: B's recorded path has no jump (a step farther than :data:`JUMP_MARGIN` x
    :func:`diffbot_mj.simulation.speed_bound` x dt: a trajectory from any simulator, the runner stops MuJoCo's
    at a runaway speed already), and the settled robot carries its weight (contacts that chatter raise
    nothing else: :func:`diffbot_mj.events.contact_trust`). The trust checks carry their ``cause``
    (:data:`diffbot_mj.checks.CAUSES`); :func:`diffbot_mj.checks.status_of` reduces the list to the run's
    status. :func:`compare` adds the agreement with the analytic models to these.

    Args:
        tr: the run (:class:`analytic.Trajectory` of MuJoCo, Drake or a closed loop, with the runner's ``meta``:
            ``warnings``, ``settle_warnings``, ``diverged_at``, ``diverged_cause``, ``diverged_why``).
        p: the run's parameters (the scenario's geometry applied).
        physics: ``paper`` or ``real`` (the severities: :func:`diffbot_mj.checks.severity_for`).
        thresholds: the feasibility checks' thresholds (:class:`~diffbot_mj.comparison._feasibility.Thresholds`).

    Returns:
        ``(checks, feasibility)``: the :class:`~diffbot_mj.checks.Check` list and the
        :class:`~diffbot_mj.comparison._feasibility.Feasibility` it was read from.
    """
    feas = assess(tr, p.mu, thresholds)
    meta = tr.meta
    warned = {**(meta.get("settle_warnings") or {}), **(meta.get("warnings") or {})}
    # the divergence check fails where the simulator stopped its run (its cause) or on a non-finite sample
    stopped = meta.get("diverged_at") is not None
    causes = {"no MuJoCo warnings": warning_cause(warned),
              "no divergence": meta["diverged_cause"] if stopped else "non_finite"}
    checks = [Check(f.assumption, f.ok, f.value, f.limit, "", None if f.ok else f.t_first,
                    severity_for(f.assumption, physics), f"{f.assumption}: {f.message}",
                    None if f.ok else causes.get(f.assumption)) for f in feas.findings]
    name = "no jump in B's path"
    t = np.asarray(tr.t, float)
    # step[k]: how far B moved into sample k (none into sample 0); a non-finite sample is the divergence check's
    step = np.concatenate([[0.0], np.linalg.norm(np.diff(tr.select(["x_B", "y_B", "z_B"]), axis=0), axis=1)])
    step = np.where(np.isfinite(step), step, 0.0)
    lim = JUMP_MARGIN * speed_bound(p) * float(meta["dt"])
    k = int(np.argmax(step))
    worst = float(step[k])
    ok = not worst > lim
    checks.append(Check(name, ok, worst, lim, "m", None if ok else float(t[k]), severity_for(name, physics),
                        f"{name}: largest step {worst:.3g} m" + ("" if ok else f" at t = {t[k]:.6g} s") +
                        f" {'<=' if ok else '>'} {lim:.3g} m ({JUMP_MARGIN:g} x {speed_bound(p):.3g} m/s x dt)",
                        None if ok else "diverged"))
    ok, why = contact_trust(tr, p)
    name = "contacts carry the robot's weight"
    checks.append(Check(name, ok, None, None, "", None if ok else 0.0, severity_for(name, physics),
                        f"{name}: {why}", None if ok else "diverged"))
    return checks, feas


def _finite_check(runs: dict, n: int, physics: str) -> Check:
    """"analytic references finite": every signal and contact point of each reference over MuJoCo's samples."""
    name = "analytic references finite"
    bad, first = 0, None
    for a in runs.values():
        rows = np.asarray(a.data[:n], float)
        nf = ~np.all(np.isfinite(rows), axis=1)
        bad += int(nf.sum())
        if nf.any():
            t0 = float(a.t[int(np.argmax(nf))])
            first = t0 if first is None else min(first, t0)
    return Check(name, bad == 0, float(bad), 0.0, "samples", first, severity_for(name, physics),
                 f"{name}: " + ("every sample of both models finite" if not bad else
                                f"{bad} sample(s) with a NaN or infinity, first at t = {first:.6g} s"),
                 None if bad == 0 else "non_finite")


def _finite_steady_check(steady: dict, physics: str) -> Check:
    """"analytic references finite" for a case: every value of both models' steady states (a case's references)."""
    name = "analytic references finite"
    bad = [f"{m}.{k}" for m, ss in steady.items() for k, v in ss.items() if not math.isfinite(v)]
    return Check(name, not bad, float(len(bad)), 0.0, "values", None, severity_for(name, physics),
                 f"{name}: " + ("every steady-state value of both models finite" if not bad else
                                f"{len(bad)} steady-state value(s) not finite: {', '.join(bad)}"),
                 None if not bad else "non_finite")


def _resolve(target):
    if isinstance(target, Case):
        return "case", target
    if isinstance(target, Scenario):
        return "scenario", target
    if isinstance(target, str):
        if target in CASES:
            return "case", get_case(target)
        return "scenario", get_scenario(target)
    raise TypeError(f"compare: expected a scenario/case name or object, got {target!r}")


def compare(target, params: Params = PAPER, dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR,
            motor: str = DEFAULT_MOTOR, tolerances: dict | None = None, thresholds: Thresholds = Thresholds(),
            references: dict | None = None, trajectory=None, **run_kwargs) -> CompareResult:
    """Run ``target`` (``fig8`` | ``fig9`` | ``fig10`` | ``A``..``D`` or an object) on MuJoCo and compare.

    For a scenario: every signal against both analytic models on the same grid.
    For a case: a run from rest long enough to settle (:func:`settle_time`), its
    final sample against ``analytic.steady_state`` of both models.
    ``references`` (optional): the analytic trajectories of this scenario on the
    same dt, ``{"rigid": ..., "paper": ...}``, to avoid computing them twice.
    ``ok`` means: feasibility holds AND MuJoCo agrees with the ``rigid`` model
    within the tolerances. The paper model's gap is reported, not required to be
    small: it should equal the gap of its neglected CoG-offset terms (rigid - paper).
    Under ``model_kwargs={"physics": "real"}`` the paper's assumptions and the agreement are
    findings, and only what says the run cannot be trusted fails it (:mod:`diffbot_mj.checks`).
    A case run shorter than its settle time (``t_end``) shows its steady-state errors unjudged.
    ``trajectory`` (optional): the MuJoCo run of exactly these arguments, made elsewhere (a sweep's batched
    rollout, :mod:`diffbot_mj.sweep._batch`), instead of running it here.
    The run is judged by :func:`judge_experiment`.

    Args:
        target: ``fig8`` | ``fig9`` | ``fig10`` | ``A``..``D``, or an :class:`analytic.Scenario` /
            :class:`analytic.Case`.
        params: the base parameters (the target's geometry applied on top).
        dt: MuJoCo timestep [s]; the tolerances scale with it (:data:`TOLERANCES` are at 1 ms).
        integrator: MuJoCo integrator, ``rk4`` | ``implicitfast`` | ``implicit`` | ``euler``
            (selects the tolerances).
        motor: ``plugin`` | ``callback`` | ``builtin`` (:func:`diffbot_mj.simulate_scenario`); ``builtin``
            gets the first-order budget and fails the "motor model" check when R_z != 0.
        tolerances: overrides of :data:`TOLERANCES` (at this dt).
        thresholds: the feasibility checks' thresholds (:class:`diffbot_mj.feasibility.Thresholds`).
        references: optional analytic trajectories of this scenario on the same dt, ``{"rigid": ..., "paper": ...}``,
            to avoid computing them twice.
        trajectory: optional MuJoCo run of exactly these arguments, made elsewhere, instead of running it here.
        **run_kwargs: passed on to :func:`diffbot_mj.simulate_scenario` (e.g. ``t_end``, ``model_kwargs``;
            ``model_kwargs["physics"]`` selects the world the checks judge).

    Returns:
        The experiment's :class:`CompareResult` (metrics, table, ``ok``, checks, trajectory, references).

    Raises:
        TypeError: ``target`` is neither a name nor a scenario or case object.
    """
    kind, obj = _resolve(target)
    sc = case_scenario(obj, params) if kind == "case" else obj
    physics = (run_kwargs.get("model_kwargs") or {}).get("physics", "paper")
    t0 = time.perf_counter()
    tr = trajectory if trajectory is not None else simulate_scenario(sc, params=params, dt=dt, integrator=integrator,
                                                                     motor=motor, **run_kwargs)
    return judge_experiment(obj, tr, params, dt=dt, integrator=integrator, motor=motor, tolerances=tolerances,
                            thresholds=thresholds, references=references, physics=physics,
                            simulation_s=time.perf_counter() - t0)


def judge_experiment(target, tr, params: Params = PAPER, *, dt: float = DEFAULT_DT,
                     integrator: str = DEFAULT_INTEGRATOR, motor: str = DEFAULT_MOTOR, tolerances: dict | None = None,
                     thresholds: Thresholds = Thresholds(), references: dict | None = None, physics: str = "paper",
                     simulation_s: float = 0.0) -> CompareResult:
    """One MuJoCo run of ``target`` judged as :func:`compare` judges it: the experiment without its simulation.

    For a run that was simulated elsewhere (e.g. a batch of rollouts): its :func:`judge_run` checks, the
    agreement with both analytic models (or a case's steady states) and the verdict, once.

    Args:
        target: as :func:`compare` (a case's run is its run from rest, :func:`case_scenario`).
        tr: the MuJoCo run (:class:`analytic.Trajectory` with the runner's columns and ``meta``), at ``dt``.
        params: the parameters (the target's own inputs and geometry applied on top).
        dt, integrator, motor: the run's timestep [s], MuJoCo integrator and motor model (its tolerances).
        tolerances: overrides of :data:`TOLERANCES` (at this dt).
        thresholds: the feasibility checks' thresholds (:class:`~diffbot_mj.comparison._feasibility.Thresholds`).
        references: the analytic trajectories ``{"rigid", "paper"}`` on the same grid if the caller has them.
        physics: the world it ran in, ``paper`` or ``real`` (the checks' severities).
        simulation_s: wall seconds the simulation took (``timings["simulation"]``).

    Returns:
        The judged :class:`CompareResult`, as :func:`compare` returns it.
    """
    kind, obj = _resolve(target)
    # MuJoCo's builtin dcmotor integrates its current as an exact exponential
    # filter per step with the speed held (and actearly): first order in dt under
    # every integrator (measured: error halves with dt under RK4), so it gets the
    # first-order budget.
    budget = "euler" if motor == "builtin" else integrator
    tol = dict(TOLERANCES[budget])
    tol["steady_rel"] = STEADY_TOLERANCES[budget]
    scale = dt / 1e-3
    tol = {k: v * scale for k, v in tol.items()}
    if tolerances:
        tol.update(tolerances)
    sc = case_scenario(obj, params) if kind == "case" else obj
    p = sc.params(params)
    timings = {"simulation": simulation_s}
    t0 = time.perf_counter()
    checks, feas = judge_run(tr, p, physics, thresholds)
    metrics = {"target": sc.name, "kind": kind, "dt": dt, "integrator": integrator, "motor": motor,
               "t_end": sc.t_end, "params": p.as_dict(), "tolerances": tol, "notes": tr.meta["notes"],
               "mujoco_warnings": tr.meta["warnings"], "contact_timeconst": tr.meta["contact_timeconst"],
               "feasibility": feas.as_dict(), "models": {}}
    if motor == "builtin" and p.R_z != 0:
        checks.append(Check(
            "motor model", False, p.R_z, 0.0, "ohm", None, severity_for("motor model", physics),
            f"motor model: MuJoCo's builtin dcmotor has no shared supply resistance; R_z = {p.R_z} ohm "
            "(eq. 11a,b coupling -R_z (i_L + i_P)) is missing"))
    rows = []
    if kind == "scenario":
        # the caller may already have them (a streaming log computes them before the run)
        ref = dict(references or {})
        t1 = time.perf_counter()
        for mod in MODELS:
            if mod not in ref:
                ref[mod] = analytic.simulate_scenario(sc, params, model=mod, dt=dt)
        timings["references"] = time.perf_counter() - t1
        n = len(tr.t)
        checks.append(_finite_check({m: ref[m] for m in MODELS}, n, physics))
        for mod in MODELS:
            a = ref[mod]
            mm = {"signals": signal_errors(tr, a, p), "points": {}}
            for k in POINTS:
                dist = np.hypot(tr[f"x_{k}"] - a[f"x_{k}"][:n], tr[f"y_{k}"] - a[f"y_{k}"][:n])
                mm["points"][k] = {"max": _f(np.max(dist)), "final": _f(dist[-1])}
            mm["final_pose"] = {"B_distance": mm["points"]["B"]["final"],
                                "alpha": _f(abs(tr["alpha"][-1] - a["alpha"][n - 1]))}
            mm["worst_contact_point"] = max(((k, mm["points"][k]["final"]) for k in "LPK"),
                                            key=lambda kv: -1 if kv[1] is None else kv[1])
            metrics["models"][mod] = mm
        # the paper model's gap, compared with the gap its neglected terms predict
        gap = {}
        for s in SIGNALS:
            pred = float(np.max(np.abs(ref["rigid"][s][:n] - ref["paper"][s][:n])))
            got = metrics["models"]["paper"]["signals"][s]["max_abs"]
            gap[s] = {"predicted_gap": pred, "mujoco_vs_paper": got,
                      "excess": _f(got - pred) if got is not None else None}
        metrics["paper_gap"] = gap
        r = metrics["models"]["rigid"]
        sev = severity_for("agreement with rigid model", physics)
        integration = {s: 0.0 for s in SIGNALS}
        if budget == "rk4" and hasattr(sc, "u_L"):          # a closed loop's inputs come from its controller
            worst = rk4_error(p, sc.u_L, sc.u_P, sc.t_end, dt)
            # RK4 unstable on the model at this dt (inf): no budget widens the tolerance; the run's divergence and
            # agreement checks fail on their own
            integration = {s: INTEGRATION_MARGIN * worst[s] / r["signals"][s]["scale"]
                           if r["signals"][s]["scale"] and math.isfinite(worst[s]) else 0.0 for s in SIGNALS}
        tol["integration_rel"] = integration
        for s in SIGNALS:
            v = r["signals"][s]["max_rel"]
            limit = tol["signal_rel"] + integration[s]
            ok = v is not None and v <= limit
            checks.append(Check(f"agreement with rigid model: {s}", ok, v, limit, "relative", None, sev,
                                f"agreement with rigid model: {s} max relative error {v} "
                                f"{'<=' if ok else '>'} {limit:.3g}" + (
                                    f" (contacts {tol['signal_rel']:.3g} + RK4 truncation {integration[s]:.3g})"
                                    if integration[s] >= 0.01 * tol["signal_rel"] else "")))
        for k in POINTS:
            v = r["points"][k]["final"]
            ok = v is not None and v <= tol["position"]
            checks.append(Check(f"agreement with rigid model: point {k}", ok, v, tol["position"], "m", None, sev,
                                f"agreement with rigid model: point {k} final distance {v} m "
                                f"{'<=' if ok else '>'} {tol['position']:.3g} m"))
        for s in SIGNALS:
            rows.append([s] + [f"{metrics['models'][m]['signals'][s]['max_rel']:.2e}"
                               if metrics['models'][m]['signals'][s]['max_rel'] is not None else "nan"
                               for m in MODELS] + [f"{gap[s]['predicted_gap'] / max(r['signals'][s]['scale'], 1e-300):.2e}"])
        for k in POINTS:
            rows.append([f"{k} final [mm]"] + [_mm(metrics["models"][m]["points"][k]["final"]) for m in MODELS] + [""])
        header = ["signal", "rel err vs rigid", "rel err vs paper", "rigid-paper gap"]
    else:
        c = obj
        last = {s: float(tr[s][-1]) for s in SIGNALS}
        metrics["final_sample"] = last
        t1 = time.perf_counter()
        steady = {mod: analytic.steady_state(p, c.u_L, c.u_P, model=mod) for mod in MODELS}
        timings["references"] = time.perf_counter() - t1
        checks.append(_finite_steady_check(steady, physics))
        for mod in MODELS:
            ss = steady[mod]
            sc_i = max(abs(ss["i_L"]), abs(ss["i_P"]))
            sc_w = max(abs(ss["omega_L"]), abs(ss["omega_P"]))
            scales = {"i_L": sc_i, "i_P": sc_i, "omega_L": sc_w, "omega_P": sc_w,
                      "v_B": max(abs(ss["v_B"]), p.r_G * sc_w * max(p.l_L, p.l_P) / p.track),
                      "omega_B": max(abs(ss["omega_B"]), p.r_G * sc_w / p.track)}
            metrics["models"][mod] = {"steady_state": {k: _f(v) for k, v in ss.items()}, "rel_error": {
                s: _f(abs(last[s] - ss[s]) / scales[s]) for s in SIGNALS}}
        # a run that stops before its settle time (run-all's fast mode: ~2 time constants) is not settled:
        # its final sample is shown beside the steady state, not judged against it
        settled = float(tr.t[-1]) >= sc.t_end - 0.5 * dt
        sev = severity_for("steady state vs rigid model", physics) if settled else "info"
        why = "" if settled else f" (not judged: the run ends at {float(tr.t[-1]):g} s, before its settle time {sc.t_end:.3g} s)"
        for s in SIGNALS:
            v = metrics["models"]["rigid"]["rel_error"][s]
            ok = v is not None and v <= tol["steady_rel"]
            checks.append(Check(f"steady state vs rigid model: {s}", ok, v, tol["steady_rel"], "relative", None, sev,
                                f"steady state vs rigid model: {s} relative error {v} "
                                f"{'<=' if ok else '>'} {tol['steady_rel']:.3g}{why}"))
        for s in SIGNALS:
            rows.append([s, f"{last[s]:.6g}", f"{steady['rigid'][s]:.6g}", f"{steady['paper'][s]:.6g}",
                         _e(metrics['models']['rigid']['rel_error'][s]), _e(metrics['models']['paper']['rel_error'][s])])
        header = ["signal", "MuJoCo final", "rigid ss", "paper ss", "rel err rigid", "rel err paper"]
    failures = failures_of(checks)
    status, reason = status_of(checks)
    metrics.update(schema_version=SCHEMA_VERSION, physics=physics, checks=[c.to_dict() for c in checks],
                   failures=failures, findings=findings_of(checks), ok=not failures, status=status,
                   status_reason=reason)
    table = _format(f"{sc.name}: MuJoCo ({integrator}, dt = {dt:g} s, motor {motor}) vs analytic", header, rows,
                    feas, verdict_lines(checks, physics), metrics["notes"])
    timings["comparison"] = time.perf_counter() - t0 - timings["references"]
    res = CompareResult(metrics, table, not failures, failures, tr, ref if kind == "scenario" else {},
                        steady if kind == "case" else {}, sc, p, feas, timings, checks, physics)
    return res


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _e(x):
    return "nan" if x is None else f"{x:.2e}"


def _mm(x):
    return "nan" if x is None else f"{x * 1e3:.4f}"


def _format(title, header, rows, feas, verdict: list[str], notes=()) -> str:
    w = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    lines = [title, "  ".join(h.ljust(w[i]) for i, h in enumerate(header))]
    lines += ["  ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) for r in rows]
    if notes:
        lines.append("notes:")
        lines += [f"  - {n}" for n in notes]
    lines.append("feasibility:")
    lines += [f"  [{'ok' if f.ok else 'FAIL'}] {f.assumption}: {f.message}" for f in feas.findings]
    lines += verdict
    return "\n".join(lines)
