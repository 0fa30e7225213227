"""The main job (``diffbot run-all``): every experiment of the paper on both models, and its report: the front door.

:func:`run_all` runs the steady states A-D and the scenarios fig8, fig9 and fig10 (:data:`MAIN_JOB_SCENARIOS`;
:data:`FAST_T_END` their lengths in the tests' fast mode; :data:`VIDEOS` the scenarios with a video), the closed
loop's section and the section "Where the paper's model holds" (its real-physics runs of :data:`REAL_T_END`, with
the videos :data:`REAL_VIDEOS`; convergence verdicts of :data:`VERDICT_T_END`; three-way verdicts of
:data:`THREE_WAY_T_END`; the validity map over :data:`MAP_GRID`), and writes report.md, report.html and
summary.json; :class:`Timer` and :class:`Progress` are its phase clock and its progress lines. Behind it:

* ``_run_all``: the job itself, a scenario's and a case's outputs, figures and report.
* ``_holds``: the section "Where the paper's model holds".
"""

from __future__ import annotations

from ._holds import MAP_GRID, REAL_T_END, REAL_VIDEOS, THREE_WAY_T_END, VERDICT_T_END
from ._run_all import FAST_T_END, MAIN_JOB_SCENARIOS, VIDEOS, Progress, Timer, run_all

__all__ = ["run_all", "MAIN_JOB_SCENARIOS", "FAST_T_END", "VIDEOS", "Timer", "Progress", "REAL_T_END",
           "REAL_VIDEOS", "VERDICT_T_END", "THREE_WAY_T_END", "MAP_GRID"]
