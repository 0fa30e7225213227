"""MuJoCo against both analytic models, judged: the front door.

:func:`compare` runs a scenario (or a steady-state case, :func:`case_scenario`) on the MuJoCo robot and sets it
beside the paper's model and the rigid-body model: metrics, a printed table and every check, judged for the world
it ran in (a :class:`CompareResult`; the tolerances :data:`TOLERANCES` and :data:`STEADY_TOLERANCES` are measured
error budgets; the steady state is read after :func:`settle_time`; the contact points compared are
:data:`POINTS`). :func:`judge_run` is the one judge of a simulator run's own checks (the paper's assumptions,
warnings, divergence, a jump in B's path, contacts that carry the robot) and :func:`judge_experiment` judges a run
simulated elsewhere as :func:`compare` judges its own; :func:`signal_errors` is the agreement of one signal.
The paper's assumptions checked on a run: :func:`assess` (a :class:`Feasibility` of :class:`Finding` s, at the
:class:`Thresholds`). Behind it:

* ``_compare``: the comparison, its metrics, checks and agreement budget (the contacts' share plus RK4's
  truncation error).
* ``_feasibility``: the paper's assumptions checked (the wheels roll without slip and stay on the ground, the
  chassis stays planar, friction supplies the forces the model needs, the simulation is sound).
"""

from __future__ import annotations

from ._compare import (POINTS, STEADY_TOLERANCES, TOLERANCES, CompareResult, case_scenario, compare, judge_experiment,
                       judge_run, settle_time, signal_errors)
from ._feasibility import Feasibility, Finding, Thresholds, assess

__all__ = ["compare", "CompareResult", "judge_run", "judge_experiment", "signal_errors", "case_scenario",
           "settle_time", "POINTS", "TOLERANCES", "STEADY_TOLERANCES", "Feasibility", "Finding", "Thresholds",
           "assess"]
