"""One MuJoCo run of a scenario, recorded like the analytic models: the front door.

:func:`simulate_scenario` settles the robot at rest (:func:`settle`), feeds it the scenario's controls
(:func:`scenario_controls`) and records it (columns :data:`ALL_COLUMNS`, MuJoCo's extras :data:`EXTRA`), stopped
at the first untrustworthy step. Its pieces, for the other rollouts (the closed loop, the batched sweep):
:class:`Recorder` and :func:`add_sensors` (a run recorded through ``mujoco.rollout`` in chunks of
:data:`CHUNK_STEPS` steps and sensors), :func:`first_anomaly` (the one divergence check, against
:func:`speed_bound` times :data:`RUNAWAY_MARGIN`), MuJoCo's warnings routed and read (:func:`mujoco_warnings`,
:func:`warnings_of`, :func:`log_mujoco_warning`, :func:`warning_cause`). Behind it:

* ``_runner``: a scenario's run, its settling, its controls and MuJoCo's warnings.
* ``_recording``: the recorder, the sensors it adds and the divergence check.
"""

from __future__ import annotations

from ._recording import (CHUNK_STEPS, RUNAWAY_MARGIN, Recorder, add_sensors, first_anomaly, speed_bound,
                         warning_cause)
from ._runner import (ALL_COLUMNS, EXTRA, log_mujoco_warning, mujoco_warnings, scenario_controls, settle,
                      simulate_scenario, warnings_of)

__all__ = ["simulate_scenario", "settle", "scenario_controls", "ALL_COLUMNS", "EXTRA", "Recorder", "add_sensors",
           "CHUNK_STEPS", "first_anomaly", "speed_bound", "RUNAWAY_MARGIN", "mujoco_warnings", "warnings_of",
           "log_mujoco_warning", "warning_cause"]
