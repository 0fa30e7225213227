"""The onsets of events: MuJoCo's own, the analytic prediction for the robot as built, the two side by side.

* :func:`emergent` times, from the recorded contact forces of a MuJoCo run, the
  first friction saturation of each wheel, the first lift-off of each contact and
  the tip (thresholds and hysteresis: docs/limits.md, "Emergent events");
  :func:`crossings` the first crossing of each threshold, without the hold.
* :func:`predict_for` is :func:`analytic.limits.predict` for a scenario on the MuJoCo
  robot of a physics variant (its compiled CoG height and products of inertia).
* :func:`compare_events` pairs them with :class:`analytic.limits.Prediction`
  events in the ``metrics.json`` ``"events"`` format; :func:`first_by_crossing`
  judges the first event by first crossings, :func:`sweep_columns` reduces both
  sides to a sweep point's validity-map columns.

Whether an onset is the physics or the simulator's (its convergence under dt/2 and
the other refinements) is :mod:`diffbot_mj.events._convergence`'s.
"""

from __future__ import annotations

import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_PHYSICS
from analytic import Params, Trajectory
from analytic import limits as _limits
from analytic.limits import (CONTACTS, HOLD, LIFT_FRACTION, SATURATION_FRACTION, Event, Prediction, first_run,
                             tip_pair)

from ..robot import MIN_SUPPORT_MARGIN, WHEEL_MASS, build_model, cog_inside_support, inertia_report
import analytic


__all__ = ["TIP_ANGLE", "PredictionUnavailable", "wheel_spin_inertia", "compiled_cog_height", "compiled_products",
           "predict_for", "emergent", "onset_tolerance", "compare_events", "sweep_columns", "first_event_agrees",
           "crossings", "predicted_crossings", "first_tie", "first_by_crossing"]


# LIFT_FRACTION, SATURATION_FRACTION and HOLD (imported above) are analytic.limits': the prediction
# and MuJoCo's events share one threshold and one hysteresis for each event.
#: The robot has tipped when its tilt exceeds this [rad].
TIP_ANGLE = 0.1

_KEYS = {"left_wheel": "L", "right_wheel": "P", "caster": "K"}


class PredictionUnavailable(ValueError):
    """The three-contact load balance does not apply to this world (named reason)."""


def wheel_spin_inertia(p: Params) -> float:
    """The MuJoCo wheel body's own spin inertia [kg m^2] (thin disc).

    Args:
        p: the parameters (the wheel radius ``r`` [m]).

    Returns:
        0.5 WHEEL_MASS r^2 [kg m^2].
    """
    return 0.5 * WHEEL_MASS * p.r**2


def compiled_cog_height(p: Params, physics: str = DEFAULT_PHYSICS) -> float:
    """Height of the compiled robot's CoG above the ground [m] (``h_T`` of the world that is built).

    Args:
        p: the parameters.
        physics: the physics variant of the MuJoCo robot, ``paper`` | ``real``.

    Returns:
        The height [m].
    """
    bm = build_model(p, physics=physics, outrigger=False if physics == "real" else "auto")
    return p.r + inertia_report(bm.model, bm.ids["chassis"])["z_T"]


def compiled_products(p: Params, physics: str = DEFAULT_PHYSICS) -> tuple[float, float]:
    """The compiled robot's products of inertia (I_xz, I_yz) about its CoG [kg m^2] (the caster below the axle).

    Args:
        p: the parameters.
        physics: the physics variant of the MuJoCo robot, ``paper`` | ``real``.

    Returns:
        (I_xz, I_yz) [kg m^2].
    """
    bm = build_model(p, physics=physics, outrigger=False if physics == "real" else "auto")
    rep = inertia_report(bm.model, bm.ids["chassis"])
    return rep["I_xz"], rep["I_yz"]


def predict_for(sc, base: Params, physics: str = DEFAULT_PHYSICS, dt: float = DEFAULT_DT, t_end: float | None = None,
                tip_hold: float = 0.05, rigid: Trajectory | None = None) -> Prediction:
    """The analytic prediction for a scenario as the MuJoCo robot of ``physics`` is built.

    Under ``paper`` the predictor uses the compiled robot's CoG height (its caster
    sits below the axle); under ``real`` the robot is built with its CoG at h_T.

    Args:
        sc: the scenario, a Scenario or its name (``fig8`` | ``fig9`` | ``fig10``, ...); its geometry is applied
            to ``base``.
        base: the base parameters.
        physics: the physics variant of the MuJoCo robot, ``paper`` | ``real``.
        dt: the timestep [s] of the rigid-body trajectory the prediction is made along.
        t_end: the duration [s]; None: the scenario's.
        tip_hold: how long a lift-off must last to be a tip [s] (:func:`analytic.limits.predict`).
        rigid: the caller's rigid-body reference of this scenario on this grid (at least ``round(T / dt) + 1``
            samples, T the duration; the first that many are used), not integrated a second time (``h_T``,
            changed under ``paper``, enters only the loads, not the planar motion); None, or too short: the
            rigid-body model is integrated here.

    Returns:
        The :class:`analytic.limits.Prediction` (loads, friction demand and events) along the rigid-body
        trajectory, with the MuJoCo wheel's spin inertia and the compiled robot's products of inertia.

    Raises:
        PredictionUnavailable: under ``paper`` where the world adds its outrigger caster
            (cases C, D, l_T = 0): four contacts are statically indeterminate, and the
            three-contact balance of docs/limits.md does not apply.
    """
    sc = analytic.get_scenario(sc) if isinstance(sc, str) else sc
    p = sc.params(base)
    if physics == "paper":
        if cog_inside_support(p)[1] < MIN_SUPPORT_MARGIN:
            raise PredictionUnavailable(
                f"physics='paper' adds an outrigger caster for {sc.name} (CoG margin "
                f"{cog_inside_support(p)[1] * 1e3:.1f} mm < {MIN_SUPPORT_MARGIN * 1e3:g} mm): four contacts are "
                "statically indeterminate, no load prediction; use physics='real'")
        p = p.replace(h_T=compiled_cog_height(p, "paper"))
    T = sc.t_end if t_end is None else float(t_end)
    n = int(round(T / dt)) + 1
    if rigid is not None and len(rigid.t) >= n:
        # the caller's rigid-body reference of this scenario on this grid (h_T, changed above, enters only
        # the loads, not the planar motion): not integrated a second time
        rig = Trajectory(rigid.data[:n], rigid.columns, rigid.meta)
    else:
        rig = analytic.simulate(p, sc.u_L, sc.u_P, T, dt=dt, model="rigid", alpha0=sc.alpha0)
    return _limits.predict(p, rig, physics, wheel_spin_inertia(p), tip_hold, compiled_products(p, physics))


def emergent(tr: Trajectory, p: Params, hold: float = HOLD, lift_fraction: float = LIFT_FRACTION,
             saturation: float = SATURATION_FRACTION, tip_angle: float = TIP_ANGLE) -> list[Event]:
    """Events timed from a MuJoCo run's own contact forces (sorted by onset time).

    Args:
        tr: a run of :func:`diffbot_mj.simulate_scenario` (columns N_L, N_P, N_K,
            fd_L, fd_P, tilt).
        p: its parameters (mu, m, g).
        hold: a state must last this long [s] (or to the end of the run) to count;
            the event's time is the onset of that run, to the step.
        lift_fraction: unloaded below ``lift_fraction * m g``.
        saturation: saturated at friction demand >= ``saturation * mu`` on a loaded wheel.
        tip_angle: tipped at tilt >= this [rad]; the event's time is the onset of the
            lift-off the tilt grew out of (comparable with the predicted onset).

    Returns:
        The first lift-off of each contact, the first slip of each wheel and the tip, those that occur, as
        :class:`analytic.limits.Event`, sorted by onset time (ties by kind: slip, lift_off, tip).
    """
    t = tr.t
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    n_hold = max(1, int(round(hold / dt)))
    n_min = lift_fraction * p.m * p.g
    out = []
    unloaded = {}
    for name, k in _KEYS.items():
        unloaded[name] = np.asarray(tr[f"N_{k}"]) < n_min
        i = first_run(unloaded[name], n_hold)
        if i is not None:
            out.append(Event("lift_off", name, float(t[i]),
                             f"N < {lift_fraction:g} m g for >= {hold * 1e3:g} ms"))
    for name in CONTACTS[:2]:
        k = _KEYS[name]
        sat = (np.asarray(tr[f"fd_{k}"]) >= saturation * p.mu) & ~unloaded[name]
        i = first_run(sat, n_hold)
        if i is not None:
            out.append(Event("slip", name, float(t[i]),
                             f"|F| / N >= {saturation:g} mu on a loaded wheel for >= {hold * 1e3:g} ms"))
    j = np.flatnonzero(np.asarray(tr["tilt"]) >= tip_angle)
    if j.size:
        jt = int(j[0])
        lifted = [nm for nm in CONTACTS if unloaded[nm][jt]]
        onset, who = float(t[jt]), None
        for nm in lifted:
            # the lift-off run that reaches the tilt crossing
            i = jt
            while i > 0 and unloaded[nm][i - 1]:
                i -= 1
            if who is None or t[i] < onset:
                onset, who = float(t[i]), nm
        pair = tip_pair(who) if who else "unknown"
        out.append(Event("tip", pair, onset, f"tilt reaches {tip_angle:g} rad at t = {t[jt]:.4g} s; "
                         "timed at the onset of the lift-off it grew from"))
    return sorted(out, key=lambda e: (e.t, _limits.KINDS.index(e.kind)))


def onset_tolerance(t: float, abs_tol: float = 5e-3, rel_tol: float = 0.02) -> float:
    """max(5 ms, 2 %) of the onset time [s].

    Args:
        t: the onset time [s].
        abs_tol: the least tolerance [s] (default 5 ms).
        rel_tol: the tolerance as a fraction of ``|t|`` (default 0.02: 2 %).

    Returns:
        ``max(abs_tol, rel_tol * |t|)`` [s].
    """
    return max(abs_tol, rel_tol * abs(t))


def compare_events(prediction: Prediction | list, emergent_events: list[Event]) -> list[dict]:
    """Predicted and emergent events side by side, in the ``metrics.json`` ``"events"`` format.

    Args:
        prediction: the :class:`analytic.limits.Prediction`, or a list of events sorted by time (``[]``: no
            prediction).
        emergent_events: MuJoCo's events (:func:`emergent`), sorted by onset time: the first is MuJoCo's first
            event.

    Returns:
        One dict per (kind, contact) seen on either side, sorted by the earlier
        time: ``{"kind", "contact", "predicted_t", "mujoco_t", "note"}`` (times [s], None on the side
        without the event); the first event also carries ``"first": True`` and ``"agrees"`` (onsets within
        max(5 ms, 2 %) and the same kind and contact).
    """
    pred = list(prediction.events) if isinstance(prediction, Prediction) else list(prediction)
    pmap = {(e.kind, e.contact): e for e in pred}
    emap = {(e.kind, e.contact): e for e in emergent_events}
    # ties in time by kind and contact: a set's order of strings changes with every process (hash seed),
    # and metrics.json must not
    keys = sorted(set(pmap) | set(emap), key=lambda k: (min(x.t for x in (pmap.get(k), emap.get(k)) if x), k))
    first_p = pred[0] if pred else None
    first_e = emergent_events[0] if emergent_events else None
    t_first = min([x.t for x in (first_p, first_e) if x], default=None)
    rows = []
    for key in keys:
        ep, em = pmap.get(key), emap.get(key)
        row = {"kind": key[0], "contact": key[1], "predicted_t": ep.t if ep else None,
               "mujoco_t": em.t if em else None}
        is_first = (first_p is not None and key == (first_p.kind, first_p.contact)) or \
                   (first_e is not None and key == (first_e.kind, first_e.contact))
        if ep and em:
            d = em.t - ep.t
            tol = onset_tolerance(ep.t)
            within = abs(d) <= tol
            row["note"] = (f"MuJoCo {d * 1e3:+.1f} ms from the prediction (tolerance {tol * 1e3:.1f} ms: "
                           f"{'within' if within else 'OUTSIDE'})")
        elif ep:
            row["note"] = f"predicted only ({ep.note}); MuJoCo shows no such event"
        else:
            row["note"] = f"MuJoCo only ({em.note}); the rigid-body prediction has none"
        if is_first:
            row["first"] = True
            row["agrees"] = bool(ep and em and first_p and first_e and
                                 (first_p.kind, first_p.contact) == (first_e.kind, first_e.contact) and
                                 abs(em.t - ep.t) <= onset_tolerance(ep.t))
            row["note"] += "; first event: ends the prediction's validity, must agree"
        elif t_first is not None:
            row["note"] += (f"; later than the first event at {t_first:.4g} s: the rigid trajectory no longer "
                            "describes the robot there, no agreement is required")
        rows.append(row)
    return rows


def sweep_columns(prediction: Prediction, emergent_events: list[Event]) -> dict:
    """The validity-map columns of one grid point, the prediction's and MuJoCo's.

    Args:
        prediction: the point's :class:`analytic.limits.Prediction`.
        emergent_events: MuJoCo's events of the point (:func:`emergent`), sorted by onset time.

    Returns:
        ``{"predicted", "emergent", "first_event_t_predicted", "first_event_t_mujoco"}``: ``predicted`` and
        ``emergent`` are ``valid`` or the first event's kind, the two times the first event's onset [s] or
        None.
    """
    first_e = emergent_events[0] if emergent_events else None
    return {"predicted": prediction.verdict(),
            "emergent": "valid" if first_e is None else first_e.kind,
            "first_event_t_predicted": prediction.first.t if prediction.first else None,
            "first_event_t_mujoco": first_e.t if first_e else None}


def first_event_agrees(rows: list[dict]) -> bool:
    """True when no event on either side, or the first event agrees (see :func:`compare_events`).

    Args:
        rows: the rows of :func:`compare_events` (or :func:`first_by_crossing`).

    Returns:
        Whether every row marked ``first`` agrees (True without such a row).
    """
    firsts = [r for r in rows if r.get("first")]
    return all(r["agrees"] for r in firsts) if firsts else True


def crossings(tr: Trajectory, p: Params) -> list[Event]:
    """MuJoCo's (or Drake's) first crossing of each event's threshold: :func:`emergent` without the hold.

    Args:
        tr: a run with the columns of :func:`emergent` (N_L, N_P, N_K, fd_L, fd_P, tilt).
        p: its parameters (mu, m, g).

    Returns:
        The events of :func:`emergent` at ``hold=0`` (one sample beyond the threshold counts), sorted by
        onset time.
    """
    return emergent(tr, p, hold=0.0)


def predicted_crossings(pred: Prediction, p: Params, tip_hold: float = 0.05) -> list[Event]:
    """The prediction's first crossing of each threshold (:func:`analytic.limits.events_of` without the hold).

    Args:
        pred: the prediction (:func:`predict_for`); its own ``mu`` is the friction coefficient compared with.
        p: its parameters; only the weight m g enters (the lift-off threshold).
        tip_hold: how long a lift-off must last to be a tip [s] (this hold is kept).

    Returns:
        The events of :func:`analytic.limits.events_of` at ``hold=0``, sorted by time.
    """
    return list(_limits.events_of(pred.t, pred.normal, pred.demand, pred.mu, tip_hold, p.m * p.g, hold=0.0))


def first_tie(events: list[Event]) -> list[Event]:
    """The first event and every other one within max(5 ms, 2 %) of it: near-simultaneous firsts are one tie.

    Args:
        events: events in any order (e.g. :func:`crossings`).

    Returns:
        The events within :func:`onset_tolerance` of the earliest onset, in their given order; ``[]`` for no
        events.
    """
    if not events:
        return []
    t0 = min(e.t for e in events)
    return [e for e in events if e.t <= t0 + onset_tolerance(t0)]


def first_by_crossing(rows: list[dict], pred_x: list[Event], em_x: list[Event], p: Params, physics: str,
                      pred: Prediction | None = None, tr: Trajectory | None = None) -> list[dict]:
    """Judge the first event by first crossings, in place (docs/limits.md "Event definitions").

    Every row gains ``predicted_t_first`` and ``mujoco_t_first`` (the first sample beyond the threshold,
    however briefly) beside ``predicted_t`` / ``mujoco_t`` (the first episode that persists for the
    hold). The first event of each side is its earliest crossing; crossings within max(5 ms, 2 %) of
    it form one ``tie`` (a race of near-simultaneous events is not a disagreement). It ``agrees`` when
    the two ties share an event whose crossings are within the tolerance. Slip rows gain the wheel's
    peak friction demand on each side and the slip boundary in mu (peak / 0.999): the well-conditioned
    quantity where the demand approaches mu slowly. A robot whose CoG is outside its support triangle
    under ``physics="real"`` ``tips at rest``: reported with its static margin, never as an agreement.

    Args:
        rows: the rows of :func:`compare_events`, changed in place (a row is added for a crossing that never
            persists for the hold).
        pred_x: the prediction's crossings (:func:`predicted_crossings`).
        em_x: MuJoCo's crossings (:func:`crossings`).
        p: the parameters (m, g, and the support triangle's geometry).
        physics: the physics variant, ``paper`` | ``real``.
        pred: the prediction, for the slip rows' predicted peak demand; None: not added.
        tr: MuJoCo's run, for the slip rows' peak demand on its side; None: not added.

    Returns:
        ``rows``, sorted by their earliest onset, then by kind.
    """
    px = {(e.kind, e.contact): e for e in pred_x}
    ex = {(e.kind, e.contact): e for e in em_x}
    keyed = {(r["kind"], r["contact"]): r for r in rows}
    for key in set(px) | set(ex):
        if key not in keyed:
            r = {"kind": key[0], "contact": key[1], "predicted_t": None, "mujoco_t": None,
                 "note": "a crossing that never persists for the hold"}
            rows.append(r)
            keyed[key] = r
    for key, r in keyed.items():
        r["predicted_t_first"] = px[key].t if key in px else None
        r["mujoco_t_first"] = ex[key].t if key in ex else None
        r.pop("first", None)
        r.pop("agrees", None)
    tp, te = first_tie(pred_x), first_tie(em_x)
    agrees = any((e.kind, e.contact) in ex and abs(ex[(e.kind, e.contact)].t - e.t) <= onset_tolerance(e.t)
                 for e in tp if (e.kind, e.contact) in {(x.kind, x.contact) for x in te})
    tie = sorted({(e.kind, e.contact) for e in tp} | {(e.kind, e.contact) for e in te})
    for key in tie:
        r = keyed[key]
        r["first"] = True
        r["agrees"] = bool(agrees)
        if len(tie) > 1:
            r["tie"] = [f"{k} {c}" for k, c in tie]
        r["note"] += "; first event (by first crossing" + (", a tie of " + ", ".join(r["tie"]) if len(tie) > 1 else "") + ")"
    inside, margin = cog_inside_support(p)
    if physics == "real" and not inside:
        for key in tie:
            keyed[key]["agrees"] = None
            keyed[key]["tips_at_rest"] = True
            keyed[key]["note"] += (f"; tips at rest: the CoG is {-margin * 1e3:.1f} mm outside the support triangle "
                                   "(static margin), the robot falls before t = 0: not an agreement")
    if pred is not None:
        for w, name in enumerate(CONTACTS[:2]):
            r = keyed.get(("slip", name))
            if r is None:
                continue
            loaded = pred.normal[:, w] >= LIFT_FRACTION * p.m * p.g
            pk = float(np.max(np.where(loaded, pred.demand[:, w], 0.0)))
            r["peak_demand_predicted"] = pk
            r["mu_boundary_predicted"] = pk / SATURATION_FRACTION
            if tr is not None:
                k = _KEYS[name]
                ok = np.asarray(tr[f"N_{k}"]) >= LIFT_FRACTION * p.m * p.g
                pm = float(np.max(np.where(ok, np.asarray(tr[f"fd_{k}"]), 0.0)))
                r["peak_demand_mujoco"] = pm
                r["mu_boundary_mujoco"] = pm / SATURATION_FRACTION
    rows.sort(key=lambda r: (min([t for t in (r.get("predicted_t_first"), r.get("mujoco_t_first"), r["predicted_t"],
                                             r["mujoco_t"]) if t is not None], default=np.inf),
                             _limits.KINDS.index(r["kind"])))
    return rows
