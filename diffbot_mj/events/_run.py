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
    """The prediction for the robot as built beside MuJoCo's own events of one run, judged by first crossings.

    Args:
        sc: the scenario (a Scenario, not its name: its geometry is applied to ``params`` here).
        params: the base parameters of the run.
        physics: the physics variant of the run, ``paper`` | ``real``.
        tr: the MuJoCo run (:func:`diffbot_mj.simulate_scenario`); its last sample time is the prediction's
            ``t_end`` (with one sample or none, the scenario's).
        dt: the prediction's timestep [s] (:func:`~diffbot_mj.events.predict_for`).
        rigid: the caller's rigid-body reference of this scenario on this grid (a Trajectory), not integrated a
            second time; None: the prediction integrates its own.

    Returns:
        ``(prediction or None, metrics.json events rows, why there is no prediction or "")``: the rows of
        :func:`~diffbot_mj.events.compare_events`, the first event judged by first crossings
        (:func:`~diffbot_mj.events._onsets.first_by_crossing`) where there is a prediction; MuJoCo's events
        alone where there is none (:class:`~diffbot_mj.events.PredictionUnavailable`, its message the reason).
    """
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

    A first event that disagrees gets the convergence verdict of its MuJoCo onset
    (:func:`~diffbot_mj.events._convergence.judge_first_event`) when ``judge``: ``first_event`` is then
    ``simulator-dependent`` where that onset moves under dt/2, half the contact time constant or the other
    cone (4 short MuJoCo runs); at the stated contact law (``real``), whose stiffness is the wheel's and whose
    cone is Coulomb's circle, under dt/2 alone (2 runs).

    Args:
        sc: the scenario (a Scenario; see :func:`events_side_by_side`).
        params: the base parameters of the run.
        physics: the physics variant of the run, ``paper`` | ``real``.
        tr: the MuJoCo run (:func:`diffbot_mj.simulate_scenario`); with one sample or none, nothing is judged.
        dt: the run's timestep [s]: the prediction's, and the base timestep of the verdict's reruns.
        rigid: as for :func:`events_side_by_side`.
        motor: the motor model of the verdict's reruns, ``plugin`` | ``callback`` | ``builtin``.
        judge: give a disagreeing first event its convergence verdict where there is a prediction (the
            reruns, to the run's last sample time at most); False: no reruns.

    Returns:
        ``{"events": rows, "events_note": why there is no prediction or "", "first_event_agrees": bool or
        None (no prediction), "first_event": the first event's status or None}``.
    """
    pred, rows, note = events_side_by_side(sc, params, physics, tr, dt, rigid=rigid)
    if judge and pred is not None and len(tr.t) > 1:
        judge_first_event(sc, params, physics, rows, dt=dt, motor=motor, t_end=float(tr.t[-1]))
    return {"events": rows, "events_note": note, "first_event_agrees": None if pred is None else
            first_event_agrees(rows), "first_event": first_event_status(rows)}
