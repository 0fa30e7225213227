"""One experiment, run and judged once, and physics or simulator for its first event: the front door.

:func:`run_experiment` runs the target on MuJoCo, judges it against both analytic models, sets the predicted and
emergent events beside each other and, when asked, runs the second simulator (:data:`SIMULATORS`) beside it
(:func:`drake_run` is Drake's run of the same experiment). The first event's verdict from two simulators and the
prediction: :func:`event_verdict` (its labels :data:`LABELS`, the stiffness sweep's scales
:data:`STIFFNESS_SCALES`, a table's rows :func:`label_rows`), one simulator's onset converged in dt
(:func:`converged_first_event`) and the window simulated around an onset (:func:`verdict_window`). Behind it:

* ``_run``: :func:`run_experiment`, what ``diffbot compare`` and every experiment of run-all produce.
* ``_converge``: one simulator's first event converged in dt, and over the stiffness sweep.
* ``_verdict``: physics or simulator, the first event from two simulators and the prediction.
"""

from __future__ import annotations

from ._run import run_experiment
from ._converge import SIMULATORS, STIFFNESS_SCALES, converged_first_event
from ._verdict import LABELS, drake_run, event_verdict, label_rows, verdict_window

__all__ = ["run_experiment", "SIMULATORS", "drake_run", "event_verdict", "LABELS", "STIFFNESS_SCALES", "label_rows",
           "converged_first_event", "verdict_window"]
