"""Events that emerge in MuJoCo, set beside the analytic prediction; physics-or-artifact verdicts.

* :func:`emergent` times, from the recorded contact forces of a MuJoCo run, the
  first friction saturation of each wheel, the first lift-off of each contact and
  the tip (thresholds and hysteresis: docs/limits.md, "Emergent events").
* :func:`compare_events` pairs them with :class:`analytic.limits.Prediction`
  events in the ``metrics.json`` ``"events"`` format.
* :func:`convergence` reruns a case at dt/2, with the contact time constant
  halved (refsafe off where it drops below 2 dt) and with the other friction
  cone, and calls a quantity converged only if it moves less than a tolerance.
* :func:`richardson` extrapolates runs at dt, dt/2 (and dt/4) to dt -> 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_MOTOR, DEFAULT_PHYSICS
from analytic import Params, Trajectory
from analytic import limits as _limits
from analytic.limits import (CONTACTS, HOLD, LIFT_FRACTION, SATURATION_FRACTION, Event, Prediction, first_run,
                             tip_pair)

from .robot import MIN_SUPPORT_MARGIN, WHEEL_MASS, build_model, cog_inside_support, inertia_report


__all__ = ["TIP_ANGLE", "PredictionUnavailable", "wheel_spin_inertia", "compiled_cog_height", "compiled_products",
           "predict_for",
           "emergent", "onset_tolerance", "compare_events", "sweep_columns", "first_event_agrees", "Verdict",
           "convergence", "MAGNITUDE_REL_TOL", "FRACTION_ABS_TOL", "standard_quantities", "verdicts",
           "SETTLED_LOAD_TOL", "contact_trust", "richardson", "onset_quantity", "attach_verdict",
           "first_event_status", "judge_first_event", "crossings", "predicted_crossings", "first_tie", "first_by_crossing"]


# LIFT_FRACTION, SATURATION_FRACTION and HOLD (imported above) are analytic.limits': the prediction
# and MuJoCo's events share one threshold and one hysteresis for each event.
#: The robot has tipped when its tilt exceeds this [rad].
TIP_ANGLE = 0.1

_KEYS = {"left_wheel": "L", "right_wheel": "P", "caster": "K"}


class PredictionUnavailable(ValueError):
    """The three-contact load balance does not apply to this world (named reason)."""


def wheel_spin_inertia(p: Params) -> float:
    """The MuJoCo wheel body's own spin inertia [kg m^2] (thin disc)."""
    return 0.5 * WHEEL_MASS * p.r**2


def compiled_cog_height(p: Params, physics: str = DEFAULT_PHYSICS) -> float:
    """Height of the compiled robot's CoG above the ground [m] (``h_T`` of the world that is built)."""
    bm = build_model(p, physics=physics, outrigger=False if physics == "real" else "auto")
    return p.r + inertia_report(bm.model, bm.ids["chassis"])["z_T"]


def compiled_products(p: Params, physics: str = DEFAULT_PHYSICS) -> tuple[float, float]:
    """The compiled robot's products of inertia (I_xz, I_yz) about its CoG [kg m^2] (the caster below the axle)."""
    bm = build_model(p, physics=physics, outrigger=False if physics == "real" else "auto")
    rep = inertia_report(bm.model, bm.ids["chassis"])
    return rep["I_xz"], rep["I_yz"]


def predict_for(sc, base: Params, physics: str = DEFAULT_PHYSICS, dt: float = DEFAULT_DT, t_end: float | None = None,
                tip_hold: float = 0.05, rigid: Trajectory | None = None) -> Prediction:
    """The analytic prediction for a scenario as the MuJoCo robot of ``physics`` is built.

    Under ``paper`` the predictor uses the compiled robot's CoG height (its caster
    sits below the axle); under ``real`` the robot is built with its CoG at h_T.

    Raises:
        PredictionUnavailable: under ``paper`` where the world adds its outrigger caster
            (cases C, D, l_T = 0): four contacts are statically indeterminate, and the
            three-contact balance of docs/limits.md does not apply.
    """
    import analytic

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
    """max(5 ms, 2 %) of the onset time [s]."""
    return max(abs_tol, rel_tol * abs(t))


def compare_events(prediction: Prediction | list, emergent_events: list[Event]) -> list[dict]:
    """Predicted and emergent events side by side, in the ``metrics.json`` ``"events"`` format.

    Returns one dict per (kind, contact) seen on either side, sorted by the earlier
    time: ``{"kind", "contact", "predicted_t", "mujoco_t", "note"}``; the first
    event also carries ``"first": True`` and ``"agrees"`` (onsets within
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
    """The validity-map columns of one grid point: ``predicted``, ``emergent`` (``valid`` or the
    first event's kind), ``first_event_t_predicted``, ``first_event_t_mujoco`` (seconds or None)."""
    first_e = emergent_events[0] if emergent_events else None
    return {"predicted": prediction.verdict(),
            "emergent": "valid" if first_e is None else first_e.kind,
            "first_event_t_predicted": prediction.first.t if prediction.first else None,
            "first_event_t_mujoco": first_e.t if first_e else None}


def first_event_agrees(rows: list[dict]) -> bool:
    """True when no event on either side, or the first event agrees (see :func:`compare_events`)."""
    firsts = [r for r in rows if r.get("first")]
    return all(r["agrees"] for r in firsts) if firsts else True


@dataclass(frozen=True)
class Verdict:
    """Physics or artifact: a quantity's change under the simulator's own refinements.

    Attributes:
        quantity: name.
        value: at the base settings.
        changes: variant name -> |value_variant - value| (absolute, the quantity's units).
        tolerance: allowed change (absolute).
        converged: every change <= tolerance.
    """

    quantity: str
    value: float
    changes: dict = field(default_factory=dict)
    tolerance: float = 0.0
    converged: bool = False

    @property
    def label(self) -> str:
        return "converged" if self.converged else "simulator-dependent"


def convergence(run: Callable[..., Trajectory], quantities: Callable[[Trajectory], dict],
                tolerances: dict, dt: float = DEFAULT_DT, contact_timeconst: float | None = None,
                cone: str = "elliptic", vary_timeconst: bool = True, vary_cone: bool = True) -> list[Verdict]:
    """Rerun at dt/2, with the contact time constant halved (``vary_timeconst``) and with the other cone
    (``vary_cone``).

    Args:
        run: ``run(dt=..., contact_timeconst=..., cone=...) -> Trajectory``, e.g. a
            lambda around :func:`diffbot_mj.simulate_scenario` passing the last two
            through ``model_kwargs`` / ``contact_timeconst``.
        quantities: ``f(trajectory) -> {name: value}``.
        tolerances: name -> allowed absolute change, or a function of the base value
            returning it (e.g. :func:`onset_tolerance` for an event time).
        dt: base timestep [s]; contact_timeconst: base time constant [s] (None: 2 dt
            at every dt, the paper world's default); cone: base cone.
        vary_timeconst: False where the contact is the stated law (physics="real"): its
            stiffness is a property of the wheel, not a solver setting to refine (the
            stiffness curve of :func:`diffbot_mj.verdicts.stiffness_curve` studies it).
        vary_cone: False there too: the law states Coulomb's friction circle (the elliptic cone), and
            ``build_model`` refuses the pyramidal cone with it.

    Returns:
        one :class:`Verdict` per quantity. The halved time constant below 2 dt runs
        with MuJoCo's refsafe clamp off (``build_model(refsafe="auto")``).
    """
    tc = 2.0 * dt if contact_timeconst is None else contact_timeconst
    other = "pyramidal" if cone == "elliptic" else "elliptic"
    variants = {
        "base": dict(dt=dt, contact_timeconst=contact_timeconst, cone=cone),
        "dt/2": dict(dt=0.5 * dt, contact_timeconst=contact_timeconst, cone=cone),
        "timeconst/2": dict(dt=dt, contact_timeconst=0.5 * tc, cone=cone),
        other: dict(dt=dt, contact_timeconst=contact_timeconst, cone=other),
    }
    if not vary_timeconst:
        del variants["timeconst/2"]
    if not vary_cone:
        del variants[other]
    values = {k: quantities(run(**kw)) for k, kw in variants.items()}
    out = []
    for q, v0 in values["base"].items():
        # equal values (an event absent in both runs: inf == inf) have not changed
        ch = {k: 0.0 if values[k][q] == v0 else float(abs(values[k][q] - v0)) for k in variants if k != "base"}
        tol = tolerances[q]
        tol = float(tol(v0) if callable(tol) else tol)
        out.append(Verdict(q, float(v0), ch, tol, all(c <= tol for c in ch.values())))
    return out


#: Stated convergence tolerances of :func:`verdicts` (docs/limits.md, "Physics or artifact").
MAGNITUDE_REL_TOL = 0.05      # peak slip speed, peak tilt: 5 % of the base value
FRACTION_ABS_TOL = 0.02       # fractions of samples: 2 percentage points


def standard_quantities(p: Params) -> tuple[Callable[[Trajectory], dict], dict]:
    """The quantities a result outside the no-slip regime is judged by, and their tolerances.

    Event onsets (first slip per wheel, first lift-off per contact, tip) with the onset
    tolerance max(5 ms, 2 %); peak slip speed per wheel and peak tilt with 5 %; the
    fraction of samples with some contact unloaded and with the robot airborne (no load
    anywhere) with 0.02. An event missing in a run counts as t = inf.
    """
    names = [f"t_slip_{c}" for c in CONTACTS[:2]] + [f"t_lift_off_{c}" for c in CONTACTS] + ["t_tip"]

    def q(tr: Trajectory) -> dict:
        ev = emergent(tr, p)
        out = {n: np.inf for n in names}
        for e in ev:
            key = "t_tip" if e.kind == "tip" else f"t_{e.kind}_{e.contact}"
            out[key] = min(out[key], e.t)
        N = np.column_stack([tr["N_L"], tr["N_P"], tr["N_K"]])
        n_min = LIFT_FRACTION * p.m * p.g
        out["max_slip_L"] = float(np.max(tr["slip_L"]))
        out["max_slip_P"] = float(np.max(tr["slip_P"]))
        out["max_tilt"] = float(np.max(tr["tilt"]))
        out["unloaded_fraction"] = float(np.mean(np.any(N < n_min, axis=1)))
        out["airborne_fraction"] = float(np.mean((N.sum(axis=1) + tr["N_K2"] < n_min) & (tr["n_other_contacts"] == 0)))
        return out

    def onset(v0: float) -> float:
        return onset_tolerance(v0) if np.isfinite(v0) else 0.0

    tol = {n: onset for n in names}
    tol.update({k: (lambda v0: MAGNITUDE_REL_TOL * abs(v0)) for k in ("max_slip_L", "max_slip_P", "max_tilt")})
    tol.update({k: FRACTION_ABS_TOL for k in ("unloaded_fraction", "airborne_fraction")})
    return q, tol


def verdicts(sc, base: Params, physics: str = DEFAULT_PHYSICS, dt: float = DEFAULT_DT, t_end: float | None = None,
             contact_timeconst: float | None = None, motor: str = DEFAULT_MOTOR) -> list[Verdict]:
    """Convergence verdicts of :func:`standard_quantities` for a scenario (4 MuJoCo runs; 2 at the law).

    A quantity is a prediction only if it is ``converged``; otherwise it is reported
    as ``simulator-dependent``. ``contact_timeconst`` None: 2 dt (paper), halved in the
    rerun; on ``real`` None is the stated contact law (``build_model``'s default there),
    rerun at dt/2 only (its stiffness is the wheel's, its friction Coulomb's circle); a time
    constant given on ``real`` studies MuJoCo's solver contact and is halved as on ``paper``.
    """
    import analytic

    sc = analytic.get_scenario(sc) if isinstance(sc, str) else sc
    p = sc.params(base)
    law = physics == "real" and contact_timeconst is None
    from .runner import simulate_scenario

    def run(dt, contact_timeconst, cone):
        return simulate_scenario(sc, base, dt=dt, t_end=t_end, motor=motor,
                                 contact_timeconst=None if law else contact_timeconst,
                                 model_kwargs={"physics": physics, "cone": cone})

    q, tol = standard_quantities(p)
    return convergence(run, q, tol, dt=dt, contact_timeconst=contact_timeconst, vary_timeconst=not law,
                       vary_cone=not law)


#: The settled robot carries its weight: |sum of normal loads - m g| at t = 0, relative.
SETTLED_LOAD_TOL = 0.01


def contact_trust(tr: Trajectory, p: Params) -> tuple[bool, str]:
    """Can the run's contacts be trusted? A check the runner's divergence tests miss.

    A contact time constant below MuJoCo's stable range (tc = 0.5 ms at dt = 1 ms with
    refsafe off) makes the contacts chatter without any warning, NaN or runaway speed:
    the settled robot at t = 0 then does not carry its weight (measured 26.9 N against
    12.26 N). Measured on sound runs: |sum N - m g| / m g <= 1e-4 (paper and real
    worlds, fig9); tolerance :data:`SETTLED_LOAD_TOL`. A robot already resting on its
    chassis (tipped while settling) is judged by the same sum plus its other contacts'
    presence: then the check is skipped and says so. So is a robot that tips at rest (its CoG
    outside the L-P-K support triangle, no outrigger carrying it): it is mid-fall at t = 0, its
    contacts carry m (g + a_z), not m g (case C on the robot of real parts at the contact law:
    11.93 N on the left wheel alone, roll -0.049 rad, pitch -0.056 rad).
    """
    if len(tr.t) == 0:
        return False, "empty run"
    if tr["n_other_contacts"][0] > 0:
        return True, "settled on other contacts (chassis): load balance not checked"
    inside, margin = cog_inside_support(p)
    if not inside and not tr["N_K2"][0] > 0:
        return True, (f"tips at rest (CoG {-margin * 1e3:.1f} mm outside the support triangle): mid-fall at t = 0, "
                      "load balance not checked")
    total = float(tr["N_L"][0] + tr["N_P"][0] + tr["N_K"][0] + tr["N_K2"][0])
    mg = p.m * p.g
    err = abs(total - mg) / mg
    if not err <= SETTLED_LOAD_TOL:
        return False, (f"settled robot carries {total:.4g} N at t = 0, not its weight m g = {mg:.4g} N "
                       f"(off by {err:.2%} > {SETTLED_LOAD_TOL:.0%}): the contacts chatter (time constant too "
                       f"small for dt?)")
    return True, f"settled load balance within {err:.1e} of m g"


def richardson(coarse: Trajectory, fine: Trajectory, reference: Trajectory,
               signals: tuple = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"),
               finest: Trajectory | None = None) -> dict:
    """Richardson extrapolation of runs at dt, dt/2 (and dt/4) against a reference.

    The extrapolation 2 y(dt/2) - y(dt) is formed on the coarse grid (every other
    fine sample). With ``finest`` (a run at dt/4) also the second-order one,
    (y(dt) - 6 y(dt/2) + 8 y(dt/4)) / 3, which removes an error a dt + b dt^2.

    With the paper world's tc = 2 dt the residual against the rigid model is the soft
    contact's (docs/limits.md section 7): a sideslip linear in tc on every signal, plus
    on v_B a creep (tc/2)^2 omega_B^2 v_B quadratic in tc, of which the linear
    extrapolation leaves (dt omega_B)^2 v_B / 2 (7.8e-7 over fig9); the three-level one
    meets the rigid model to <= 8.6e-9 on every signal.

    Returns:
        per signal ``{"coarse", "fine", "extrapolated"[, "finest", "extrapolated2"]}``:
        max|y - ref| / peak|ref| for the signals, the absolute error [m] for the
        contact points x_L ... y_K.
    """
    n = min(len(coarse.t), (len(fine.t) + 1) // 2, len(reference.t))
    if finest is not None:
        n = min(n, (len(finest.t) + 3) // 4)
    if not np.allclose(fine.t[:2 * n - 1:2], coarse.t[:n], atol=1e-12):
        raise ValueError("fine run must have half the coarse step on the same time axis")
    if finest is not None and not np.allclose(finest.t[:4 * n - 3:4], coarse.t[:n], atol=1e-12):
        raise ValueError("finest run must have a quarter of the coarse step on the same time axis")
    out = {}
    for s in signals + ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        if s not in coarse or s not in reference:
            continue
        c = np.asarray(coarse[s][:n])
        f = np.asarray(fine[s][:2 * n - 1:2])
        r = np.asarray(reference[s][:n])
        series = [("coarse", c), ("fine", f), ("extrapolated", 2.0 * f - c)]
        if finest is not None:
            q = np.asarray(finest[s][:4 * n - 3:4])
            series += [("finest", q), ("extrapolated2", (c - 6.0 * f + 8.0 * q) / 3.0)]
        ok = np.isfinite(r)
        for _, y in series:
            ok &= np.isfinite(y)
        scale = 1.0 if s.startswith(("x_", "y_")) else float(np.max(np.abs(r[ok])))
        out[s] = {k: float(np.max(np.abs(y[ok] - r[ok])) / scale) for k, y in series}
    return out


def onset_quantity(kind: str, contact: str) -> str:
    """The :func:`standard_quantities` name of an event's onset (``t_slip_left_wheel``, ``t_tip``, ...)."""
    return "t_tip" if kind == "tip" else f"t_{kind}_{contact}"


def attach_verdict(rows: list[dict], verdicts_: list[Verdict]) -> list[dict]:
    """Mark the first event of ``rows`` (:func:`compare_events`) with the convergence verdict of its
    MuJoCo onset (``verdicts_`` of :func:`verdicts` on the same run), in place; returns ``rows``.

    The first-event row gains ``"verdict"``: ``converged`` or ``simulator-dependent`` (its onset moves
    by more than the onset tolerance under dt/2, half the contact time constant or the other cone), and
    ``"status"`` (:func:`first_event_status`). A disagreement whose MuJoCo onset is simulator-dependent
    is not a disagreement of the physics: the note says so, with the changes.
    """
    by_name = {v.quantity: v for v in verdicts_}
    for r in rows:
        if not r.get("first"):
            continue
        v = by_name.get(onset_quantity(r["kind"], r["contact"]))
        if v is None or r["mujoco_t"] is None:
            continue
        r["verdict"] = v.label
        ch = ", ".join(f"{k} {f'{c * 1e3:.1f} ms' if np.isfinite(c) else '(event gone)'}"
                       for k, c in v.changes.items())
        r["note"] += (f"; MuJoCo's onset moves by {ch} (tolerance {v.tolerance * 1e3:.1f} ms): {v.label}")
        r["status"] = first_event_status([r])
    return rows


def first_event_status(rows: list[dict]) -> str | None:
    """``agrees``, ``simulator-dependent`` (disagrees, and MuJoCo's onset does not converge under the
    simulator's refinements, so the disagreement is the simulator's), ``does not agree``, or None (no
    event on either side). A first event labelled at the contact law (``label``,
    :func:`diffbot_mj.verdicts.event_verdict`) has that label, except MuJoCo's own ``converged``,
    which says no more than that the agreement or disagreement below stands."""
    firsts = [r for r in rows if r.get("first")]
    if not firsts:
        return None
    if any(r.get("tips_at_rest") for r in firsts):
        return "tips at rest"
    label = next((r["label"] for r in firsts if r.get("label") not in (None, "converged")), None)
    if label is not None:
        return label
    if any(r.get("agrees") for r in firsts):
        return "agrees"
    # a tie's members share one verdict: a simulator-dependent onset makes the tie's disagreement the simulator's
    return ("simulator-dependent" if any(r.get("verdict") == "simulator-dependent" for r in firsts)
            else "does not agree")


def judge_first_event(sc, base: Params, physics: str, rows: list[dict], dt: float = DEFAULT_DT,
                      motor: str = DEFAULT_MOTOR, t_end: float | None = None, margin: float = 0.1,
                      contact_timeconst: float | None = None) -> list[dict]:
    """Where the first event disagrees, run :func:`verdicts` (4 MuJoCo runs) long enough to time it
    (``margin`` past the later of the two onsets, at most ``t_end``) and :func:`attach_verdict`.
    ``contact_timeconst``: as :func:`verdicts` (on ``real`` a value studies MuJoCo's solver contact)."""
    first = next((r for r in rows if r.get("first")), None)
    if first is None or first.get("agrees") or first.get("tips_at_rest") or first["mujoco_t"] is None:
        return rows
    ts = [t for t in (first["predicted_t"], first["mujoco_t"]) if t is not None]
    T = max(ts) + margin
    if t_end is not None:
        T = min(T, float(t_end))
    T = max(dt, round(T / dt) * dt)
    return attach_verdict(rows, verdicts(sc, base, physics, dt=dt, t_end=T, motor=motor,
                                         contact_timeconst=contact_timeconst))


def crossings(tr: Trajectory, p: Params) -> list[Event]:
    """MuJoCo's (or Drake's) first crossing of each event's threshold: :func:`emergent` without the hold."""
    return emergent(tr, p, hold=0.0)


def predicted_crossings(pred: Prediction, p: Params, tip_hold: float = 0.05) -> list[Event]:
    """The prediction's first crossing of each threshold (:func:`analytic.limits.events_of` without the hold)."""
    return list(_limits.events_of(pred.t, pred.normal, pred.demand, pred.mu, tip_hold, p.m * p.g, hold=0.0))


def first_tie(events: list[Event]) -> list[Event]:
    """The first event and every other one within max(5 ms, 2 %) of it: near-simultaneous firsts are one tie."""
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
