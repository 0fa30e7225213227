"""Physics or artifact: a run's quantities under the simulator's own refinements, and the trust of its contacts.

* :func:`convergence` reruns a case at dt/2, with the contact time constant
  halved (refsafe off where it drops below 2 dt) and with the other friction
  cone, and calls a quantity converged only if it moves less than a tolerance
  (a :class:`Verdict`); :func:`verdicts` does so for a scenario's
  :func:`standard_quantities` (event onsets, peaks, fractions).
* :func:`attach_verdict` and :func:`judge_first_event` give the first event of
  :func:`diffbot_mj.events._onsets.compare_events` its verdict, :func:`first_event_status` its status.
* :func:`contact_trust`: does the settled robot's contacts carry its weight (a chatter no
  warning shows)?
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_MOTOR, DEFAULT_PHYSICS
from analytic import Params, Trajectory
from analytic.limits import CONTACTS, LIFT_FRACTION

from ._onsets import emergent, onset_tolerance
from ..robot import cog_inside_support
import analytic
from ..simulation import simulate_scenario


__all__ = ["Verdict", "convergence", "MAGNITUDE_REL_TOL", "FRACTION_ABS_TOL", "standard_quantities", "verdicts",
           "SETTLED_LOAD_TOL", "contact_trust", "onset_quantity", "attach_verdict",
           "first_event_status", "judge_first_event"]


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
    """Rerun at dt/2, with the contact time constant halved and with the other cone; a verdict per quantity.

    The halved time constant with ``vary_timeconst``, the other cone with ``vary_cone``.

    Args:
        run: ``run(dt=..., contact_timeconst=..., cone=...) -> Trajectory``, e.g. a
            lambda around :func:`diffbot_mj.simulate_scenario` passing the last two
            through ``model_kwargs`` / ``contact_timeconst``.
        quantities: ``f(trajectory) -> {name: value}``.
        tolerances: name -> allowed absolute change, or a function of the base value
            returning it (e.g. :func:`onset_tolerance` for an event time).
        dt: base timestep [s].
        contact_timeconst: base time constant [s] (None: 2 dt at every dt, the paper world's default).
        cone: base cone.
        vary_timeconst: False where the contact is the stated law (physics="real"): its
            stiffness is a property of the wheel, not a solver setting to refine (the
            stiffness curve of :func:`diffbot_mj.experiment._converge.stiffness_curve` studies it).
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

    Args:
        p: the run's parameters (mu, m, g: the events' thresholds).

    Returns:
        (``f(trajectory) -> {name: value}``, name -> tolerance: an absolute change, or a function of the base
        value returning it), as :func:`convergence` takes them.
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
    as ``simulator-dependent``.

    Args:
        sc: the scenario, a Scenario or its name; its geometry is applied to ``base``.
        base: the base parameters.
        physics: the physics variant of the MuJoCo robot, ``paper`` | ``real``.
        dt: the base timestep [s] (rerun at dt/2).
        t_end: the duration of each run [s]; None: the scenario's.
        contact_timeconst: the base contact time constant [s]. None: 2 dt (paper), halved in the
            rerun; on ``real`` None is the stated contact law (``build_model``'s default there),
            rerun at dt/2 only (its stiffness is the wheel's, its friction Coulomb's circle); a time
            constant given on ``real`` studies MuJoCo's solver contact and is halved as on ``paper``.
        motor: the motor model of the runs, ``plugin`` | ``callback`` | ``builtin``.

    Returns:
        One :class:`Verdict` per quantity of :func:`standard_quantities` (event onsets, peaks, fractions).
    """
    sc = analytic.get_scenario(sc) if isinstance(sc, str) else sc
    p = sc.params(base)
    law = physics == "real" and contact_timeconst is None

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

    Args:
        tr: a MuJoCo run (:func:`diffbot_mj.simulate_scenario`); its first sample (t = 0) is read: N_L, N_P,
            N_K, N_K2 [N] and n_other_contacts.
        p: its parameters, the scenario's geometry applied (m, g and the support triangle).

    Returns:
        ``(trusted, why)``: False for an empty run or a settled load off m g by more than
        :data:`SETTLED_LOAD_TOL`; True, with the reason, where the check is skipped or the load balance holds.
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


def onset_quantity(kind: str, contact: str) -> str:
    """The :func:`standard_quantities` name of an event's onset (``t_slip_left_wheel``, ``t_tip``, ...).

    Args:
        kind: the event's kind (``slip``, ``lift_off``, ``tip``).
        contact: its contact (``left_wheel``, ...; ignored for ``tip``).

    Returns:
        The quantity's name.
    """
    return "t_tip" if kind == "tip" else f"t_{kind}_{contact}"


def attach_verdict(rows: list[dict], verdicts_: list[Verdict]) -> list[dict]:
    """Mark the first event of ``rows`` with the convergence verdict of its MuJoCo onset, in place.

    The first-event row gains ``"verdict"``: ``converged`` or ``simulator-dependent`` (its onset moves
    by more than the onset tolerance under dt/2, half the contact time constant or the other cone), and
    ``"status"`` (:func:`first_event_status`). A disagreement whose MuJoCo onset is simulator-dependent
    is not a disagreement of the physics: the note says so, with the changes. A first-event row without a
    MuJoCo onset, or whose onset has no verdict, is left as it is.

    Args:
        rows: metrics.json ``events`` rows (:func:`compare_events`), changed in place.
        verdicts_: the verdicts of :func:`verdicts` on the same run.

    Returns:
        ``rows``.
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
    """The status of the first event of metrics.json ``events`` rows (the run's ``first_event``).

    A first event labelled at the contact law (``label``,
    :func:`diffbot_mj.experiment.event_verdict`) has that label, except MuJoCo's own ``converged``,
    which says no more than that the agreement or disagreement below stands.

    Args:
        rows: metrics.json ``events`` rows (:func:`compare_events`); the first event's are those marked
            ``"first"`` (a tie's members).

    Returns:
        ``tips at rest`` (a first-event row marked ``tips_at_rest``), the first event's ``label``, ``agrees``,
        ``simulator-dependent`` (disagrees, and MuJoCo's onset does not converge under the
        simulator's refinements, so the disagreement is the simulator's), ``does not agree``, or None (no
        event on either side).
    """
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
    """Where the first event disagrees, run :func:`verdicts` (4 MuJoCo runs) long enough to time it.

    (``margin`` past the later of the two onsets, at most ``t_end``) and :func:`attach_verdict`.

    Args:
        sc: the scenario, a Scenario or its name.
        base: the base parameters.
        physics: the physics variant of the MuJoCo robot, ``paper`` | ``real``.
        rows: metrics.json ``events`` rows (:func:`compare_events`), changed in place.
        dt: the base timestep [s].
        motor: the motor model of the runs.
        t_end: the longest the runs may be [s]; None: no limit but the margin.
        margin: how long past the later onset the runs go [s].
        contact_timeconst: as :func:`verdicts` (on ``real`` a value studies MuJoCo's solver contact).

    Returns:
        ``rows``; unchanged where no first event disagrees (it agrees, tips at rest, or has no MuJoCo onset).
    """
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
