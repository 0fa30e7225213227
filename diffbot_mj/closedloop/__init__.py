"""The paper's purpose: the designed controller in the loop with the MuJoCo robot, scored against the analytic
closed loops, and the main job's "Closed loop" section.

The front door, lazy: importing it loads nothing; a name is imported from its module when first used. Behind it:

* ``_mujoco``: the controller in the loop with the MuJoCo robot (:func:`simulate_closed_loop`: rollout blocks
  of the sample period T_s) and its :func:`scores`.
* ``_compare``: the closed loop on MuJoCo (and Drake) against both analytic closed loops, judged by checks
  (:func:`compare_closed_loop`).
* ``_section``: the main job's "Closed loop" section (:func:`run_closed_loop`, :func:`closed_loop_markdown`,
  :func:`write_controller_csv`; its run lengths :data:`T_END`, :data:`FAST_T_END`, :data:`REAL_T_END`).
"""

from __future__ import annotations

from ..lazy import front_door

#: public name -> the private module that owns it
_EXPORTS = {
    "simulate_closed_loop": "_mujoco", "scores": "_mujoco",
    "compare_closed_loop": "_compare",
    "T_END": "_section", "FAST_T_END": "_section", "REAL_T_END": "_section", "write_controller_csv": "_section",
    "run_closed_loop": "_section", "closed_loop_markdown": "_section",
}

__all__ = [*_EXPORTS]

__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
