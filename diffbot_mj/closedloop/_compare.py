"""The designed controller on MuJoCo against both analytic closed loops: scores, targets and verdict.

:func:`compare_closed_loop` is the closed-loop :func:`diffbot_mj.compare`: it runs the controller of a
closed-loop scenario on the MuJoCo robot, the rigid model and the paper's model, scores each
(:func:`diffbot_mj.closedloop.scores`), compares MuJoCo with both and checks the targets; it writes nothing.
"""

from __future__ import annotations

import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR
from analytic.params import PAPER, Params
from analytic.scenarios import ClosedLoopScenario
from analytic.closedloop import simulate_closed_loop as simulate_analytic

from ._mujoco import STEP_SIGNAL, scores, simulate_closed_loop
from ..checks import Check, failures_of, findings_of, status_of
from ..comparison import CompareResult, judge_run, signal_errors
from ..events import emergent
from ..drake import simulate_closed_loop_drake


__all__ = ["TARGETS", "compare_closed_loop", "format_table"]


#: Targets of the paper world (measured budgets in docs/control.md): MuJoCo's closed loop against the
#: rigid model's, relative to each signal's peak, and the distance of B's paths [m]; step metrics of
#: MuJoCo against the linear prediction on the straight-line step [1].
TARGETS = {"signal_rel": 1e-4, "path": 5e-4, "step_rel": 0.02}


def _f(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _table(rows: list[list[str]], header: list[str]) -> list[str]:
    w = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    return ["  ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) for r in [header] + rows]


def compare_closed_loop(sc: ClosedLoopScenario, params: Params = PAPER, dt: float = DEFAULT_DT,
                        integrator: str = DEFAULT_INTEGRATOR, physics: str = "paper", t_end: float | None = None,
                        prediction: dict | None = None, simulators: tuple[str, ...] = ("mujoco",),
                        **controller_options):
    """The designed controller on MuJoCo, the rigid model and the paper's model; scores and verdict.

    Drake's step is first order in dt, so its raw error at the run's dt is reported, not judged by MuJoCo's
    targets (docs/control.md).

    Args:
        sc: the closed-loop scenario.
        params: the physical parameters (the scenario's replace theirs).
        dt: the time step [s].
        integrator: MuJoCo's integrator.
        physics: ``paper`` | ``real``.
        t_end: the run's length [s]; None: the scenario's.
        prediction: the design's :meth:`~analytic.control.Design.predictions` if the caller has them (the same
            parameters); None: computed here.
        simulators: with ``drake`` also the same controller on the Drake robot
            (:mod:`diffbot_mj.drake._closedloop`), scored (``models["drake"]``) and against both analytic closed
            loops (``drake_vs``); its trajectory on the result's ``drake`` attribute.
        **controller_options: passed to the controller of every model.

    Returns:
        A :class:`diffbot_mj.comparison.CompareResult` (``references``: the analytic closed loops'
        trajectories; ``metrics["closed_loop"]``: the design's predictions, every model's scores, MuJoCo
        against each analytic closed loop, the targets checked; the controller logs in
        ``metrics``-free form on the result's ``logs`` attribute).
    """
    import time

    p = sc.params(params)
    timings = {}
    t0 = time.perf_counter()
    mj = simulate_closed_loop(sc, params, dt=dt, integrator=integrator, physics=physics, t_end=t_end,
                              **controller_options)
    timings["simulation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    runs = {"mujoco": mj}
    for model in ("rigid", "paper"):
        runs[model] = simulate_analytic(sc, params, model=model, dt=dt, t_end=t_end, **controller_options)
    timings["references"] = time.perf_counter() - t0
    if "drake" in simulators:
        t0 = time.perf_counter()
        runs["drake"] = simulate_closed_loop_drake(sc, params, dt=dt, physics=physics, t_end=t_end,
                                                   **controller_options)
        timings["drake"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tr = mj.trajectory
    n = len(tr.t)
    pred = prediction if prediction is not None else mj.design.predictions()
    cl = {"scenario": sc.name, "figure": sc.figure, "physics": physics, "controller": mj.meta,
          "prediction": pred, "models": {k: scores(r, sc, p) for k, r in runs.items()}, "mujoco_vs": {}}
    for model in ("rigid", "paper"):
        ref = runs[model].trajectory
        d = np.hypot(tr["x_B"] - ref["x_B"][:n], tr["y_B"] - ref["y_B"][:n])
        cl["mujoco_vs"][model] = {"signals": signal_errors(tr, ref, p), "path_max": _f(np.max(d)),
                                  "path_final": _f(d[-1])}
    # MuJoCo's run judged as every run is (comparison.judge_run: the trust checks, with their causes, first),
    # then Drake's run, then the targets of the paper's world: one list, from which the verdict, the failures,
    # the findings and the status are read
    checks, feas = judge_run(tr, p, physics)
    checks = list(checks)
    if "drake" in runs:
        cl["drake_vs"] = _versus(runs["drake"].trajectory, runs, p)
        dm = runs["drake"].trajectory.meta
        stopped = dm.get("diverged_at") is not None
        checks.append(Check("Drake's closed loop ran to its end", not stopped, None, None, "",
                            dm.get("diverged_at"), "error",
                            f"Drake run stopped at t = {dm['diverged_at']:g} s: {dm['diverged_why']}" if stopped
                            else "Drake's closed loop ran to its end"))
        if dm.get("stalled_at") is not None:
            checks.append(Check("Drake: SAP did not stall", False, None, None, "", dm["stalled_at"], "finding",
                                f"Drake: SAP stalled from t = {dm['stalled_at']:g} s (docs/limits.md section 10)"))
    if sc.name in STEP_SIGNAL:
        name = STEP_SIGNAL[sc.name][0]
        pm = pred["steps"][name]
        got = cl["models"]["mujoco"]["step"]
        rel = {k: _f(abs(got[k] - pm[k]) / abs(pm[k])) if pm[k] else None for k in ("rise", "settling")}
        rel["peak"] = _f(abs(got["peak"] - pm["peak"]) / abs(pm["step"]))
        cl["step_vs_prediction"] = {"predicted": {k: pm[k] for k in ("rise", "overshoot", "settling", "peak")},
                                    "mujoco": {k: got[k] for k in ("rise", "overshoot", "settling", "peak")},
                                    "relative_difference": rel}
    if physics == "paper":
        r = cl["mujoco_vs"]["rigid"]
        tol = TARGETS["signal_rel"]
        for s, e in r["signals"].items():
            v = e["max_rel"]
            ok = v is not None and v <= tol
            checks.append(Check(f"closed loop MuJoCo vs rigid: {s}", ok, v, tol, "relative", None, "error",
                                f"closed loop MuJoCo vs rigid: {s} max relative error {v} "
                                f"{'<=' if ok else '>'} {tol:g}"))
        v, tol = r["path_max"], TARGETS["path"]
        ok = v is not None and v <= tol
        checks.append(Check("closed loop MuJoCo vs rigid: path of B", ok, v, tol, "m", None, "error",
                            f"closed loop MuJoCo vs rigid: path of B apart by {v} m {'<=' if ok else '>'} {tol:g} m"))
        if sc.name == "step_v":
            tol = TARGETS["step_rel"]
            for k, v in cl["step_vs_prediction"]["relative_difference"].items():
                ok = v is not None and v <= tol
                checks.append(Check(f"step metrics vs the linear prediction: {k}", ok, v, tol, "relative", None,
                                    "error", f"step metrics: MuJoCo's {k} differs from the linear prediction by {v} "
                                    f"{'<=' if ok else '>'} {tol:g}"))
    failures, findings = failures_of(checks), findings_of(checks)
    status, reason = status_of(checks)
    ev = emergent(tr, p)
    cl["events"] = [{"kind": e.kind, "contact": e.contact, "t": e.t, "note": e.note} for e in ev]
    metrics = {"target": sc.name, "kind": "closed_loop", "dt": dt, "integrator": integrator, "motor": "plugin",
               "physics": physics, "t_end": float(tr.t[-1]), "params": p.as_dict(), "targets": TARGETS,
               "notes": tr.meta.get("notes", []), "mujoco_warnings": tr.meta.get("warnings", {}),
               "feasibility": feas.as_dict(), "closed_loop": cl, "checks": [c.to_dict() for c in checks],
               "findings": findings, "failures": failures, "ok": not failures, "status": status,
               "status_reason": reason}
    timings["comparison"] = time.perf_counter() - t0
    table = format_table(metrics)
    res = CompareResult(metrics, table, not failures, failures, tr, {k: runs[k].trajectory for k in ("rigid", "paper")},
                        {}, sc, p, feas, timings, checks, physics)
    res.logs = {k: r.log for k, r in runs.items()}
    res.drake = runs["drake"].trajectory if "drake" in runs else None
    return res


def _versus(tr, runs: dict, p: Params) -> dict:
    """A simulator's closed loop against both analytic closed loops: signal errors and B's path distance."""
    out = {}
    n = len(tr.t)
    for model in ("rigid", "paper"):
        ref = runs[model].trajectory
        m = min(n, len(ref.t))
        d = np.hypot(tr["x_B"][:m] - ref["x_B"][:m], tr["y_B"][:m] - ref["y_B"][:m])
        out[model] = {"signals": signal_errors(tr, ref, p), "path_max": _f(np.max(d)), "path_final": _f(d[-1])}
    return out


def format_table(metrics: dict) -> str:
    """The printed closed-loop table: scores per model, MuJoCo against both closed loops, verdict.

    Args:
        metrics: the comparison's metrics.json content (its ``closed_loop`` section, ``integrator`` and ``dt``).

    Returns:
        The table's text.
    """
    cl = metrics["closed_loop"]
    pr = cl["prediction"]
    lines = [f"{cl['scenario']}: the controller designed on (16)-(18) (T_s = {pr['T_s'] * 1e3:g} ms) on MuJoCo "
             f"({metrics['integrator']}, dt = {metrics['dt']:g} s, physics {cl['physics']}) and the analytic models",
             f"prediction: spectral radius {pr['spectral_radius']:.5f}; input margins (loop at a time) u_L "
             f"{pr['margins']['u_L']['gain_margin_db']:.1f} dB / {pr['margins']['u_L']['phase_margin_deg']:.1f} deg, "
             f"u_P {pr['margins']['u_P']['gain_margin_db']:.1f} dB / {pr['margins']['u_P']['phase_margin_deg']:.1f} deg"]
    header = ["model", "pos RMS [mm]", "pos max [mm]", "head max [mrad]", "u RMS", "sat [s]", "odo drift [mm]"]
    rows = []
    for k, s in cl["models"].items():
        t = s.get("tracking", {})
        o = s.get("odometry_drift", {})

        def mm(x):
            return "-" if x is None else f"{x * 1e3:.3f}"
        rows.append([k, mm(t.get("position_rms")), mm(t.get("position_max")), mm(t.get("heading_max")),
                     f"{s['effort']['u_rms']:.3f}", f"{s['saturation']['time']:.2f}", mm(o.get("position_max"))])
    lines += _table(rows, header)
    for model, r in cl["mujoco_vs"].items():
        worst = max(r["signals"].items(), key=lambda kv: -1 if kv[1]["max_rel"] is None else kv[1]["max_rel"])
        lines.append(f"MuJoCo vs {model} closed loop: worst signal {worst[0]} {worst[1]['max_rel']:.2e} of its peak; "
                     f"path of B apart by at most {r['path_max'] * 1e3:.4f} mm")
    for model, r in cl.get("drake_vs", {}).items():
        worst = max(r["signals"].items(), key=lambda kv: -1 if kv[1]["max_rel"] is None else kv[1]["max_rel"])
        lines.append(f"Drake vs {model} closed loop (first-order step, not judged): worst signal {worst[0]} "
                     f"{worst[1]['max_rel']:.2e} of its peak; path of B apart by at most {r['path_max'] * 1e3:.4f} mm")
    if "step_vs_prediction" in cl:
        sv = cl["step_vs_prediction"]
        def g(x, f):
            return "nan" if x is None or not np.isfinite(x) else format(x, f)

        lines.append("step: " + ", ".join(f"{k} predicted {g(sv['predicted'][k], '.4g')}, MuJoCo "
                                          f"{g(sv['mujoco'][k], '.4g')}" for k in ("rise", "settling", "peak"))
                     + " (relative differences " + ", ".join(f"{k} {g(v, '.2e')}" for k, v in
                                                             sv["relative_difference"].items()) + ")")
    for e in cl["events"]:
        lines.append(f"event {e['kind']} {e['contact']} at t = {e['t']:.3f} s ({e['note']})")
    for f in metrics["findings"]:
        lines.append(f"finding: {f}")
    lines.append("verdict: " + ("OK" if metrics["ok"] else "FAILED"))
    lines += [f"  - {f}" for f in metrics["failures"]]
    return "\n".join(lines)
