"""Events that emerge in MuJoCo, set beside the analytic prediction; physics-or-artifact verdicts (the front door).

What each part owns, and where its code is:

* :mod:`diffbot_mj.event_onsets`: the onsets of events, MuJoCo's own (:func:`emergent`, from the recorded
  contact forces; :func:`crossings`, without the hold), the prediction for the robot as built
  (:func:`predict_for`), the two side by side in the ``metrics.json`` ``"events"`` format
  (:func:`compare_events`, :func:`first_by_crossing`) and a sweep point's columns (:func:`sweep_columns`).
* :mod:`diffbot_mj.event_convergence`: physics or artifact, a quantity's convergence under the simulator's
  own refinements (:class:`Verdict`, :func:`convergence`, :func:`verdicts`, :func:`judge_first_event`),
  and the settled-contact trust check (:func:`contact_trust`).

Every name is re-exported here: ``from diffbot_mj.events import ...`` keeps working.
"""

from __future__ import annotations

from .event_convergence import (FRACTION_ABS_TOL, MAGNITUDE_REL_TOL, SETTLED_LOAD_TOL, Verdict, attach_verdict,
                                contact_trust, convergence, first_event_status, judge_first_event, onset_quantity,
                                standard_quantities, verdicts)
from .event_onsets import (TIP_ANGLE, PredictionUnavailable, compare_events, compiled_cog_height, compiled_products,
                           crossings, emergent, first_by_crossing, first_event_agrees, first_tie, onset_tolerance,
                           predict_for, predicted_crossings, sweep_columns, wheel_spin_inertia)


__all__ = ["TIP_ANGLE", "PredictionUnavailable", "wheel_spin_inertia", "compiled_cog_height", "compiled_products",
           "predict_for",
           "emergent", "onset_tolerance", "compare_events", "sweep_columns", "first_event_agrees", "Verdict",
           "convergence", "MAGNITUDE_REL_TOL", "FRACTION_ABS_TOL", "standard_quantities", "verdicts",
           "SETTLED_LOAD_TOL", "contact_trust", "onset_quantity", "attach_verdict",
           "first_event_status", "judge_first_event", "crossings", "predicted_crossings", "first_tie", "first_by_crossing"]
