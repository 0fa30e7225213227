"""One simulator's first event, converged in dt, and the same over a stiffness sweep.

At the stated contact law (``physics="real"``, ``contact="law"``) a simulator's first event is timed from its own
contact forces (:func:`diffbot_mj.events.emergent`, the thresholds the prediction uses) and **converged in dt**:
dt is halved (at most :data:`MAX_HALVINGS` times) until the onset moves less than the tolerance max(5 ms, 2 %)
(:func:`diffbot_mj.events.onset_tolerance`), or the study says it did not converge
(:func:`converged_first_event`). :func:`stiffness_curve` does the same at every scale of
:data:`STIFFNESS_SCALES` (every contact's k scaled by s, its damping by sqrt(s), so each damping ratio stays the
law's). :func:`same_event` says whether two onsets are one event within that tolerance. The verdict that sets
them beside the prediction is :mod:`diffbot_mj.experiment._verdict`'s.
"""

from __future__ import annotations

import math

from analytic import Params
from analytic.limits import Event

from ..events import first_tie, contact_trust, crossings, onset_tolerance
from ..simulation import simulate_scenario
from ..drake import simulate_drake

__all__ = ["SIMULATORS", "STIFFNESS_SCALES", "MAX_HALVINGS", "run_simulator", "first_event", "converged_first_event",
           "stiffness_curve", "same_event", "key_times", "event_json", "tie_of"]

#: the simulators a first event can come from, MuJoCo first
SIMULATORS = ("mujoco", "drake")


#: Stiffness scales of the sweep: two decades from the law upward, five points
STIFFNESS_SCALES = (1.0, 3.0, 10.0, 30.0, 100.0)


#: dt is halved at most this often (1 ms -> 0.125 ms)
MAX_HALVINGS = 3


def _scaled(base: Params, scale: float) -> Params:
    r = math.sqrt(scale)
    return base.replace(k_wheel=base.k_wheel * scale, k_caster=base.k_caster * scale,
                        c_wheel=base.c_wheel * r, c_caster=base.c_caster * r)


def run_simulator(sim: str, sc, base: Params, dt: float, t_end: float, physics: str = "real"):
    """One run of ``sc`` on ``sim``, at the contact of its world.

    Under ``physics="real"`` at the stated contact law, under ``"paper"`` at the paper world's stiff
    contact (each simulator's default contact of that world).

    Args:
        sim: ``mujoco`` or ``drake``.
        sc: the scenario.
        base: the base parameters (the scenario's geometry is applied).
        dt: the step [s].
        t_end: how much of the scenario is simulated [s].
        physics: ``real`` or ``paper``.

    Returns:
        The run's trajectory.

    Raises:
        ValueError: an unknown simulator.
    """
    if sim == "mujoco":
        return simulate_scenario(sc, base, dt=dt, t_end=t_end, model_kwargs={"physics": physics})
    if sim == "drake":
        return simulate_drake(sc, base, dt=dt, t_end=t_end, physics=physics)
    raise ValueError(f"unknown simulator {sim!r}; known: {', '.join(SIMULATORS)}")


def first_event(sim: str, sc, base: Params, dt: float, t_end: float,
                physics: str = "real") -> tuple[list[Event], bool]:
    """(the first event's tie by first crossing, whether the run can be trusted) of one run.

    Trusted: no divergence, and the settled contacts carry the robot's weight
    (:func:`diffbot_mj.events.contact_trust`): a contact too stiff for the step chatters silently.

    Args:
        sim: ``mujoco`` or ``drake``.
        sc: the scenario.
        base: the base parameters.
        dt: the step [s].
        t_end: how much of the scenario is simulated [s].
        physics: ``real`` or ``paper``.

    Returns:
        (tie, trusted): the first event's tie (empty: no event) and whether the run can be trusted.
    """
    tie, ok, _ = _run_events(sim, sc, base, dt, t_end, physics)
    return tie, ok


def _run_events(sim: str, sc, base: Params, dt: float, t_end: float, physics: str = "real"):
    """(first tie, trusted, every event's first crossing) of one run (:func:`first_event`)."""
    tr = run_simulator(sim, sc, base, dt, t_end, physics)
    p = sc.params(base)
    ok, _ = contact_trust(tr, p)
    ok = ok and tr.meta.get("diverged_at") is None
    x = crossings(tr, p)
    return first_tie(x), bool(ok), x


def key_times(tie) -> dict:
    """The onset of each (kind, contact) of a tie.

    Args:
        tie: the events of one first event (:class:`Event` list).

    Returns:
        {(kind, contact): t [s]}.
    """
    return {(e.kind, e.contact): e.t for e in tie}


def same_event(a, b, t_ref: float | None = None) -> bool:
    """Two first events are the same: they share a kind and contact whose onsets are within max(5 ms, 2 %).

    Args:
        a: an :class:`Event`, a tie (a list of them) or None.
        b: the same.
        t_ref: the time the 2 % is of [s]; None: the later onset of each shared kind and contact.

    Returns:
        True when they share such an event, or when neither has one.
    """
    a = [] if a is None else ([a] if isinstance(a, Event) else list(a))
    b = [] if b is None else ([b] if isinstance(b, Event) else list(b))
    if not a or not b:
        return not a and not b
    ta, tb = key_times(a), key_times(b)
    for key in set(ta) & set(tb):
        tol = onset_tolerance(max(ta[key], tb[key]) if t_ref is None else t_ref)
        if abs(ta[key] - tb[key]) <= tol:
            return True
    return False


def event_json(tie) -> dict | None:
    """JSON of a first event: its earliest member, and the whole tie.

    Args:
        tie: the events of one first event (:class:`Event` list), or empty.

    Returns:
        {"kind", "contact", "t" [s], "tie": [{"kind", "contact", "t"}, ...]}, or None for no event.
    """
    if not tie:
        return None
    e = min(tie, key=lambda x: x.t)
    return {"kind": e.kind, "contact": e.contact, "t": e.t,
            "tie": [{"kind": x.kind, "contact": x.contact, "t": x.t} for x in tie]}


def tie_of(d: dict | None) -> list[Event]:
    """The tie of a first event read back from its JSON (:func:`event_json`).

    Args:
        d: the event's JSON, with or without its "tie", or None.

    Returns:
        Its events (empty for None).
    """
    if d is None:
        return []
    return [Event(x["kind"], x["contact"], x["t"]) for x in d.get("tie", [d])]


def converged_first_event(sim: str, sc, base: Params, dt: float, t_end: float,
                          max_halvings: int = MAX_HALVINGS, physics: str = "real") -> dict:
    """The first event at dt, dt/2, ... until two successive trusted runs give the same event (:func:`same_event`).

    ``physics``: ``"real"`` (the contact law, default) or ``"paper"`` (its stiff contact).

    Args:
        sim: ``mujoco`` or ``drake``.
        sc: the scenario.
        base: the base parameters.
        dt: the first step [s].
        t_end: how much of the scenario is simulated [s].
        max_halvings: how often dt is halved at most.
        physics: as above.

    Returns:
        ``{"converged", "event" (the finest run's), "dt" (its step), "runs": [{"dt", "event", "trusted"}]}``;
        each run also lists every event's first crossing (``"events"``).
    """
    runs, prev = [], None
    h = dt
    for k in range(max_halvings + 1):
        tie, ok, every = _run_events(sim, sc, base, h, t_end, physics)
        # every event's first crossing too: the per-event labels (:func:`event_labels`) reuse these runs
        runs.append({"dt": h, "event": event_json(tie), "trusted": ok,
                     "events": [{"kind": e.kind, "contact": e.contact, "t": e.t} for e in every]})
        if ok and prev is not None and same_event(prev, tie):
            return {"converged": True, "event": event_json(tie), "dt": h, "runs": runs}
        prev = tie if ok else None
        h *= 0.5
    return {"converged": False, "event": runs[-1]["event"], "dt": runs[-1]["dt"], "runs": runs}


def stiffness_curve(sim: str, sc, base: Params, dt: float, t_end: float,
                    scales: tuple = STIFFNESS_SCALES, at_law: dict | None = None) -> list[dict]:
    """The converged first event at each stiffness scale (k x s, c x sqrt(s)).

    ``at_law``: :func:`converged_first_event` of the same simulator, scenario, ``dt`` and ``t_end`` at the law
    itself, if the caller has it: the scale 1 point is then that study (the same runs, not run again).

    Args:
        sim: ``mujoco`` or ``drake``.
        sc: the scenario.
        base: the base parameters at the law.
        dt: the first step of each point's dt halving [s].
        t_end: how much of the scenario is simulated [s].
        scales: the stiffness scales s.
        at_law: as above; None: the scale 1 point is run too.

    Returns:
        One :func:`converged_first_event` dict per scale, with ``scale``, ``k_wheel`` and ``k_caster`` [N/m].
    """
    import copy

    out = []
    for s in scales:
        b = _scaled(base, s)
        c = copy.deepcopy(at_law) if s == 1.0 and at_law is not None else converged_first_event(sim, sc, b, dt, t_end)
        out.append({"scale": s, "k_wheel": b.k_wheel, "k_caster": b.k_caster, **c})
    return out


def _as_event(d: dict | None) -> Event | None:
    return None if d is None else Event(d["kind"], d["contact"], d["t"])
