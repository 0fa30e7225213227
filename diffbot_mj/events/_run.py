"""A run's events, predicted and emergent, side by side: the ``events`` of ``metrics.json``.

:func:`events_side_by_side` sets the prediction for the robot as built beside MuJoCo's own events of one run
(the rows of :func:`~diffbot_mj.events.compare_events`, the first event by first crossings);
:func:`events_of_run` adds the first event's convergence verdict where prediction and MuJoCo disagree, and
the run's ``first_event`` status. An experiment, the main job's real-physics runs and their tests read them.
"""

from __future__ import annotations

from analytic import Params
from analytic.conventions import DEFAULT_DT, DEFAULT_MOTOR

from ._convergence import first_event_status, judge_first_event
from ._onsets import (PredictionUnavailable, compare_events, crossings, emergent, first_by_crossing,
                      first_event_agrees, predict_for, predicted_crossings)

__all__ = ["events_side_by_side", "events_of_run"]


def events_side_by_side(sc, params: Params, physics: str, tr, dt: float = DEFAULT_DT, rigid=None):
    """(prediction or None, metrics.json ``events`` rows, why there is no prediction or "") of a MuJoCo run."""
    em = emergent(tr, sc.params(params))
    try:
        pred = predict_for(sc, params, physics, dt=dt, t_end=float(tr.t[-1]) if len(tr.t) > 1 else None,
                           rigid=rigid)
    except PredictionUnavailable as e:
        return None, compare_events([], em), str(e)
    p = sc.params(params)
    rows = first_by_crossing(compare_events(pred, em), predicted_crossings(pred, p), crossings(tr, p), p,
                             physics, pred, tr)
    return pred, rows, ""


def events_of_run(sc, params: Params, physics: str, tr, dt: float, rigid=None, motor: str = DEFAULT_MOTOR,
                  judge: bool = True) -> dict:
    """Predicted and emergent events side by side (metrics.json ``events``), or why there is no prediction.

    A first event that disagrees gets the convergence verdict of its MuJoCo onset (4 short MuJoCo runs,
    :func:`~diffbot_mj.events._convergence.judge_first_event`) when ``judge``: ``first_event`` is then
    ``simulator-dependent`` where that onset moves under dt/2, half the contact time constant or the other
    cone.

    Returns:
        ``{"events": rows, "events_note": why there is no prediction or "", "first_event_agrees": bool or
        None (no prediction), "first_event": the first event's status or None}``.
    """
    pred, rows, note = events_side_by_side(sc, params, physics, tr, dt, rigid=rigid)
    if judge and pred is not None and len(tr.t) > 1:
        judge_first_event(sc, params, physics, rows, dt=dt, motor=motor, t_end=float(tr.t[-1]))
    return {"events": rows, "events_note": note, "first_event_agrees": None if pred is None else
            first_event_agrees(rows), "first_event": first_event_status(rows)}
