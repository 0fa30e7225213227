"""Physics or simulator: a verdict on the first event from two simulators and the prediction.

At the stated contact law (``physics="real"``, ``contact="law"``) each simulator's first event is
timed from its own contact forces (:func:`diffbot_mj.events.emergent`, the thresholds the
prediction uses) and **converged in dt**: dt is halved until the onset moves less than the
tolerance max(5 ms, 2 %) (:func:`diffbot_mj.events.onset_tolerance`), or the study says it did not
converge. The same is done over a stiffness sweep (every contact's k scaled by s, its damping by
sqrt(s), so each damping ratio stays the law's) and set beside the rigid-body prediction (those studies:
:mod:`diffbot_mj.experiment._converge`). Labels:

* ``physics``: both simulators agree with each other and with the prediction;
* ``contact-dependent``: both agree with each other at the law but not with the rigid prediction,
  and approach it as the contact stiffens (the answer depends on the wheel: the curve is reported);
* ``model-disagrees``: both agree with each other at the law and do not approach the prediction as
  the contact stiffens (the rigid prediction misses something both simulators do);
* ``simulators-disagree``: the simulators disagree at the same law (the note names the one that
  approaches the prediction in the stiff limit);
* ``unresolved``: a simulator is not converged in dt at the law.

Without Drake the verdict is MuJoCo's alone: ``converged`` or ``unresolved`` beside the prediction,
and the result says the second opinion is missing. Only the first ``t_end`` seconds are simulated
(the event's neighbourhood): these studies never need the whole run.
"""

from __future__ import annotations

import time

import numpy as np

from analytic import Params
from analytic.limits import Event

from ..robot import cog_inside_support
from ..events import first_event_status, first_tie, emergent, predict_for, predicted_crossings
from ..drake import simulate_drake, DrakeMissing, require_drake
from ..comparison import POINTS, signal_errors
from ._converge import (SIMULATORS, STIFFNESS_SCALES, converged_first_event, event_json, key_times, same_event,
                        stiffness_curve, tie_of)


__all__ = ["LABELS", "approaches", "label_of", "event_verdict", "verdict_window", "drake_run", "drake_beside",
           "attach_first_event_verdict", "event_labels", "label_rows"]


LABELS = ("physics", "contact-dependent", "model-disagrees", "simulators-disagree", "unresolved")
def approaches(curve: list[dict], pred) -> bool:
    """Does the stiffest converged point agree with the prediction, or come at least halfway closer to it?

    Halfway closer than the law's point, on an event they share.

    Args:
        curve: a :func:`stiffness_curve`, softest first.
        pred: the predicted first event (an :class:`Event` or a tie), or None.

    Returns:
        The answer; False without a converged point or a prediction.
    """
    pred = [] if pred is None else ([pred] if isinstance(pred, Event) else list(pred))
    pts = [c for c in curve if c["converged"]]
    if not pts or not pred:
        return False
    law, stiff = tie_of(pts[0]["event"]), tie_of(pts[-1]["event"])
    if same_event(stiff, pred, min(e.t for e in pred)):
        return True
    tp, tl, ts = key_times(pred), key_times(law), key_times(stiff)
    return any(abs(ts[k] - tp[k]) <= 0.5 * abs(tl[k] - tp[k]) for k in set(tp) & set(tl) & set(ts))


def label_of(pred, law: dict, curves: dict) -> tuple[str, str]:
    """(label, note) from the prediction, each simulator's converged onset at the law and its stiffness curve.

    Args:
        pred: the predicted first event (an :class:`Event` or a tie), or None.
        law: {simulator: :func:`converged_first_event` at the law}.
        curves: {simulator: :func:`stiffness_curve`} (empty with one simulator).

    Returns:
        (label, note): a label of :data:`LABELS`, or ``converged`` / ``unresolved`` with one simulator, and
        a sentence saying why.
    """
    pred = [] if pred is None else ([pred] if isinstance(pred, Event) else list(pred))
    t_ref = min((e.t for e in pred), default=None)
    sims = list(law)
    if any(not law[s]["converged"] for s in sims):
        bad = [s for s in sims if not law[s]["converged"]]
        return "unresolved", f"{', '.join(bad)} not converged in dt at the contact law (down to dt = " \
                             f"{min(law[s]['dt'] for s in bad) * 1e3:g} ms)"
    ev = {s: tie_of(law[s]["event"]) for s in sims}
    if len(sims) == 1:
        s = sims[0]
        agrees = same_event(ev[s], pred, t_ref)
        return "converged", (f"{s} {_fmt(ev[s])} converged in dt, {'agrees' if agrees else 'disagrees'} with the "
                             f"prediction {_fmt(pred)}; the second opinion (Drake) is missing: "
                             "pip install 'diffbot-mj[drake]'")
    a, b = sims[:2]
    if not same_event(ev[a], ev[b]):
        near = [s for s in sims if approaches(curves.get(s, []), pred)]
        who = (f"{' and '.join(near)} approach{'es' if len(near) == 1 else ''} the prediction in the stiff limit"
               if near else "neither approaches the prediction in the stiff limit")
        return "simulators-disagree", f"{a} {_fmt(ev[a])}, {b} {_fmt(ev[b])} at the same law; {who}"
    if same_event(ev[a], pred, t_ref) and same_event(ev[b], pred, t_ref):
        return "physics", f"both simulators {_fmt(ev[a])} / {_fmt(ev[b])}, the prediction {_fmt(pred)}"
    if all(approaches(curves.get(s, []), pred) for s in sims):
        return "contact-dependent", (f"both simulators {_fmt(ev[a])} / {_fmt(ev[b])} at the law, the rigid prediction "
                                     f"{_fmt(pred)}; both approach it as the contact stiffens")
    return "model-disagrees", (f"both simulators {_fmt(ev[a])} / {_fmt(ev[b])} at the law, the rigid prediction "
                               f"{_fmt(pred)}; they do not approach it as the contact stiffens")


def _fmt(e) -> str:
    tie = [] if e is None else ([e] if isinstance(e, Event) else list(e))
    if not tie:
        return "no event"
    return " = ".join(f"{x.kind} {x.contact} at {x.t * 1e3:.2f} ms" for x in sorted(tie, key=lambda x: x.t))


def event_verdict(sc, base: Params, t_end: float, dt: float = 1e-3, simulators: tuple = SIMULATORS,
                  scales: tuple = STIFFNESS_SCALES, curve_dt: float | None = None) -> dict:
    """The first event's verdict (metrics.json ``"first_event_verdict"``), Drake dropped if not installed.

    ``curve_dt``: the first step of each stiffness point's dt halving (default ``dt``).

    Args:
        sc: the scenario.
        base: the base parameters (physics ``real``, the contact law).
        t_end: how much of the scenario the studies simulate [s].
        dt: the first step of the law's dt halving [s].
        simulators: the simulators asked for.
        scales: the stiffness scales of the curve.
        curve_dt: as above.

    Returns:
        The verdict: ``scenario``, ``t_end``, ``prediction``, ``label``, ``note``, ``events`` (a label per event),
        ``law`` and ``stiffness_curve`` per simulator, the contact law, ``wall_s``; ``second_opinion`` when
        Drake is missing. A robot whose CoG is outside its support is labelled ``tips at rest``.
    """
    t0 = time.perf_counter()
    sims = list(simulators)
    missing = None
    if "drake" in sims:
        try:
            require_drake()
        except DrakeMissing as e:
            sims.remove("drake")
            missing = str(e)
    p = sc.params(base)
    inside, margin = cog_inside_support(p)
    if not inside:
        return {"scenario": sc.name, "t_end": t_end, "prediction": None, "label": "tips at rest",
                "note": f"the CoG is {-margin * 1e3:.1f} mm outside the support triangle: the robot falls before "
                        "t = 0 in every simulator and the rigid prediction does not apply (no event to time)",
                "static_margin_m": margin, "law": {}, "stiffness_curve": {}, "wall_s": time.perf_counter() - t0}
    pr = predict_for(sc, base, "real", dt=dt, t_end=t_end)
    pred_x = predicted_crossings(pr, p)
    pred = first_tie(pred_x)
    law = {s: converged_first_event(s, sc, base, dt, t_end) for s in sims}
    # the curve's scale 1 at the same dt is the law's own study: its runs are reused, not repeated
    same = curve_dt is None or curve_dt == dt
    curves = {s: stiffness_curve(s, sc, base, curve_dt or dt, t_end, scales, at_law=law[s] if same else None)
              for s in sims} if len(sims) > 1 else {}
    label, note = label_of(pred, law, curves)
    out = {"scenario": sc.name, "t_end": t_end, "prediction": event_json(pred), "label": label, "note": note,
           "events": event_labels(pred_x, law, curves),
           "first_by": "first crossing (no hold); near-simultaneous events within the tolerance are one tie",
           "tolerance": "max(5 ms, 2 %)", "law": {s: law[s] for s in sims}, "stiffness_curve": curves,
           "contact_law": {k: getattr(base, k) for k in ("k_wheel", "c_wheel", "k_caster", "c_caster", "mu", "mu_caster")},
           "wall_s": time.perf_counter() - t0}
    if missing:
        out["second_opinion"] = f"missing: {missing}"
    return out


def _keyed(runs: list[dict], key: tuple) -> dict:
    """One event's convergence in dt (the converged_first_event dict of the event ``key``) from a study's runs:
    converged where the last two trusted runs time it alike (or both lack it)."""
    def ev(r):
        m = [e for e in r.get("events", []) if (e["kind"], e["contact"]) == key]
        return None if not m else {**m[0], "tie": [m[0]]}

    trusted = [r for r in runs if r["trusted"]]
    last = runs[-1]
    if len(trusted) >= 2 and trusted[-1] is last:
        a, b = ev(trusted[-2]), ev(trusted[-1])
        ok = same_event(tie_of(a), tie_of(b))
    else:
        ok = False
    return {"converged": ok, "event": ev(last), "dt": last["dt"],
            "runs": [{"dt": r["dt"], "event": ev(r), "trusted": r["trusted"]} for r in runs]}


def event_labels(pred_x: list[Event], law: dict, curves: dict) -> list[dict]:
    """A label per event: every kind and contact that the prediction or a simulator crosses in the window.

    None, with the reason in ``note``, where a simulator does not show it within the window.

    Each event is judged as the first one is (:func:`label_of`), on its own first crossing in the same
    runs: its convergence in dt from the study's last two trusted runs (a later event may need more
    halvings than the first one got: then it is ``unresolved``), its stiffness curve from the curve's
    runs. Past the first predicted event the rigid prediction describes a robot that did not have it,
    so a later label against it says only whether the simulators still meet the rigid model there.

    Args:
        pred_x: every predicted event's first crossing.
        law: {simulator: :func:`converged_first_event` at the law}.
        curves: {simulator: :func:`stiffness_curve`}.

    Returns:
        One row per event, by time of its earliest onset: kind, contact, ``predicted_t`` and ``<simulator>_t``
        [s] (None: not seen), ``converged``, ``stiffness_curve``, ``label``, ``note``.
    """
    keys = {(e.kind, e.contact) for e in pred_x}
    for s in law:
        for r in law[s]["runs"]:
            keys |= {(e["kind"], e["contact"]) for e in r.get("events", [])}
    first_pred = {(e.kind, e.contact): e for e in sorted(pred_x, key=lambda e: e.t, reverse=True)}
    out = []
    for key in keys:
        p = first_pred.get(key)
        lk = {s: _keyed(law[s]["runs"], key) for s in law}
        ck = {s: [{"scale": c["scale"], **_keyed(c["runs"], key)} for c in curves.get(s, [])] for s in curves}
        missing = [s for s in lk if lk[s]["event"] is None]
        if missing:
            # a later event may simply come after the window: its absence there decides nothing
            label, note = None, (f"not judged: {', '.join(missing)} show{'s' if len(missing) == 1 else ''} no "
                                 f"{key[0]} {key[1]} within the studies' "
                                 "window (an onset after it is not seen)")
        else:
            label, note = label_of(p, lk, ck)
        t = [x for x in [p.t if p else None] + [lk[s]["event"]["t"] if lk[s]["event"] else None for s in lk]
             if x is not None]
        out.append({"kind": key[0], "contact": key[1], "predicted_t": p.t if p else None,
                    **{f"{s}_t": lk[s]["event"]["t"] if lk[s]["event"] else None for s in lk},
                    "converged": {s: lk[s]["converged"] for s in lk},
                    "stiffness_curve": {s: [(c["scale"], c["event"]["t"] if c["event"] else None, c["converged"])
                                            for c in ck[s]] for s in ck},
                    "label": label, "note": note, "_t": min(t, default=float("inf"))})
    out.sort(key=lambda r: (r.pop("_t"), r["kind"], r["contact"]))
    return out


def verdict_window(pred: Event | None, t_end: float) -> float:
    """How much of the run the event studies simulate [s]: 0.1 s or 4x the predicted first onset, within the run.

    Args:
        pred: the predicted first event, or None.
        t_end: the run's length [s].

    Returns:
        The window [s].
    """
    return float(min(t_end, max(0.1, 4.0 * (pred.t if pred else 0.0))))


def drake_run(sc, params, dt: float, physics: str):
    """Drake's run of an experiment's scenario.

    The contact law under ``real`` (its only compliant contact), the stiff contact under ``paper``
    (:func:`drake_beside` sets it beside MuJoCo's; a streamed log draws it).

    Args:
        sc: the scenario.
        params: the base parameters.
        dt: the step [s].
        physics: ``real`` or ``paper``.

    Returns:
        Drake's trajectory.
    """
    return simulate_drake(sc, params, dt=dt, physics=physics, contact="law" if physics == "real" else "solver")


def drake_beside(res, dt: float, physics: str, trajectory=None) -> dict:
    """Drake's run of a :func:`diffbot_mj.compare` result's experiment, set beside MuJoCo's (in place and returned).

    Adds ``metrics["simulators"]["drake"]``: Drake against the rigid model (the same per-signal
    measure, :func:`diffbot_mj.comparison.signal_errors`, and final contact-point distances) for a
    scenario, or its final sample against the rigid steady state for a case; ``drake_t`` on every
    ``metrics["events"]`` row (Drake's own events, rows for Drake-only events added); under
    ``physics="real"`` the first event's :func:`event_verdict` (``metrics["first_event_verdict"]``) and its
    ``label`` on the first-event row. Under ``real`` Drake runs the contact law (its only compliant
    contact); under ``paper`` its stiff contact. ``trajectory``: Drake's run if the caller has it already
    (:func:`drake_run`; a streamed log draws it while MuJoCo runs); it is kept in ``res.simulations["drake"]``.

    Args:
        res: the comparison's result, changed in place.
        dt: the run's step [s].
        physics: ``real`` or ``paper``.
        trajectory: as above; None: Drake runs here.

    Returns:
        The block added as ``metrics["simulators"]["drake"]``.
    """

    sc, p = res.scenario, res.params
    tr = drake_run(sc, res.params, dt, physics) if trajectory is None else trajectory
    res.simulations["drake"] = tr
    block = {"contact": tr.meta["contact"], "contact_approximation": tr.meta["contact_approximation"],
             "drake": tr.meta["drake"], "stalled_at": tr.meta["stalled_at"], "wall_s": tr.meta["wall_s"]}
    rigid = res.references.get("rigid")
    if rigid is not None:
        block["signals"] = signal_errors(tr, rigid, p)
        n = len(tr.t)
        block["points"] = {k: float(np.hypot(tr[f"x_{k}"][-1] - rigid[f"x_{k}"][n - 1],
                                             tr[f"y_{k}"][-1] - rigid[f"y_{k}"][n - 1])) for k in POINTS}
    elif res.steady_states:
        ss = res.steady_states["rigid"]
        block["steady_rel"] = {s: abs(float(tr[s][-1]) - ss[s]) / max(abs(ss[s]), 1e-300)
                               for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")}
    res.metrics.setdefault("simulators", {})["drake"] = block
    rows = res.metrics.get("events") or []
    if rows or physics == "real":
        dev = {(e.kind, e.contact): e for e in emergent(tr, p)}
        seen = set()
        for r in rows:
            e = dev.get((r["kind"], r["contact"]))
            r["drake_t"] = e.t if e else None
            seen.add((r["kind"], r["contact"]))
        for key, e in dev.items():
            if key not in seen:
                rows.append({"kind": e.kind, "contact": e.contact, "predicted_t": None, "mujoco_t": None,
                             "drake_t": e.t, "note": f"Drake only ({e.note})"})
        res.metrics["events"] = rows
    if physics == "real":
        attach_first_event_verdict(res, dt, SIMULATORS)
    return block


def attach_first_event_verdict(res, dt: float, simulators: tuple = SIMULATORS) -> dict | None:
    """The first event's :func:`event_verdict` on a ``physics="real"`` :func:`diffbot_mj.compare` result, in place.

    Sets ``metrics["first_event_verdict"]`` and the ``label`` of the first-event rows; with
    ``simulators=("mujoco",)`` (no Drake asked for, or none installed) the label is MuJoCo's alone,
    ``converged`` or ``unresolved``, and the verdict says the second opinion is missing.

    Args:
        res: the comparison's result, changed in place.
        dt: the run's step [s] (the first of the dt halving).
        simulators: the simulators asked for.

    Returns:
        The verdict, or None where there is neither a predicted event nor a robot that tips at rest.
    """
    sc = res.scenario
    try:
        pr = predict_for(sc, res.params, "real", dt=dt)
        pred = first_tie(predicted_crossings(pr, sc.params(res.params)))
    except ValueError:
        pred = []
    if not pred and cog_inside_support(sc.params(res.params))[0]:
        return None
    t_first = min((e.t for e in pred), default=0.0)
    v = event_verdict(sc, res.params, verdict_window(Event("tip", "", t_first) if pred else None,
                                                     float(res.trajectory.t[-1])), dt=dt, simulators=simulators)
    if "drake" not in simulators:
        v.setdefault("second_opinion", "missing: not asked for (--simulators mujoco,drake)")
    res.metrics["first_event_verdict"] = v
    rows = res.metrics.get("events") or []
    label_rows(rows, v)
    res.metrics["first_event"] = first_event_status(rows)
    return v


def label_rows(rows: list[dict], v: dict) -> list[dict]:
    """Put :func:`event_verdict`'s labels on event rows (metrics.json ``events``), in place.

    The first event's row(s) get the verdict's label, every other row its own (:func:`event_labels`) or None
    with ``label_note``; a row the studies saw also gains ``converged_in_dt`` and ``stiffness_curve`` per
    simulator.

    Args:
        rows: the event rows, changed in place.
        v: the verdict.

    Returns:
        ``rows``.
    """
    per = {(e["kind"], e["contact"]): e for e in v.get("events", [])}
    for r in rows:
        e = per.get((r["kind"], r["contact"]))
        if e is not None:
            # each simulator's onset converged in dt, and against stiffness: (scale, onset [s] or None, converged)
            r["converged_in_dt"], r["stiffness_curve"] = e["converged"], e["stiffness_curve"]
        if r.get("first"):
            r["label"] = v["label"]
        elif e is not None:
            r["label"], r["label_note"] = e["label"], e["note"]
        else:
            r["label"] = None
            r["label_note"] = f"not judged: no crossing within the verdict's first {v['t_end']:g} s"
    return rows
