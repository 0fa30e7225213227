"""Events that emerge in MuJoCo, set beside the analytic prediction; physics-or-artifact verdicts: the front door.

A run's events (:func:`events_side_by_side`, :func:`events_of_run`: the ``events`` of ``metrics.json``), their
parts (MuJoCo's own onsets, :func:`emergent` and :func:`crossings`; the prediction for the robot as built,
:func:`predict_for` and :func:`predicted_crossings`, or :class:`PredictionUnavailable`; the two side by side,
:func:`compare_events`; the first of them, :func:`first_tie`; a sweep point's columns, :func:`sweep_columns`; the
onsets' tolerance, :func:`onset_tolerance`), the convergence verdicts of a run's quantities (:func:`verdicts`,
:func:`attach_verdict`, :func:`first_event_status`) and the settled-contact trust check (:func:`contact_trust`).
Behind it:

* ``_onsets``: the onsets of events, MuJoCo's own from its contact forces and the prediction for the robot as
  built, side by side in the ``metrics.json`` ``"events"`` format.
* ``_convergence``: physics or artifact, a quantity's convergence under the simulator's own refinements (dt/2,
  half the contact time constant, the other cone), and the trust of a run's contacts.
* ``_run``: a run's events, both of the above put together.
"""

from __future__ import annotations

from ._convergence import attach_verdict, contact_trust, first_event_status, verdicts
from ._onsets import (PredictionUnavailable, compare_events, crossings, emergent, first_tie, onset_tolerance,
                      predict_for, predicted_crossings, sweep_columns)
from ._run import events_of_run, events_side_by_side

__all__ = ["events_side_by_side", "events_of_run", "emergent", "crossings", "predict_for", "predicted_crossings",
           "PredictionUnavailable", "compare_events", "first_tie", "sweep_columns", "onset_tolerance", "verdicts",
           "attach_verdict", "first_event_status", "contact_trust"]
