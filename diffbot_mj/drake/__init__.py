"""The second simulator: the same robot, from the same parameters, in Drake (the optional ``drake`` extra).

The front door, lazy: importing it loads nothing (pydrake itself only inside the functions that use it, so a
machine without Drake runs everything else and is told how to install it: :data:`INSTALL_HINT`,
:class:`DrakeMissing`, :func:`require_drake`). Behind it:

* ``_robot``: the robot built in Drake (:func:`build`, :class:`DrakeRobot`): plant, motors (11a,b) with R_z,
  drag, the contact law as Drake's point contact.
* ``_session``: stepping it and recording it (:class:`Session`; :func:`settle` before t = 0, one row of
  MuJoCo's columns at a time).
* ``_law``: the contact law measured on it (:func:`measure_drake`: sag at rest, undamped heave frequency).
* ``_sim``: a scenario's run (:func:`simulate_drake`, :func:`run_start`, the SAP stall check).
* ``_closedloop``: the controller in the loop with the Drake robot (:func:`simulate_closed_loop_drake`).
"""

from __future__ import annotations

from ..lazy import front_door

#: public name -> the private module that owns it
_EXPORTS = {
    "DRAKE_VERSION": "_robot", "INSTALL_HINT": "_robot", "DrakeMissing": "_robot", "require_drake": "_robot",
    "DrakeRobot": "_robot", "build": "_robot",
    "Session": "_session", "settle": "_session",
    "measure_drake": "_law",
    "simulate_drake": "_sim", "run_start": "_sim",
    "simulate_closed_loop_drake": "_closedloop",
}

__all__ = [*_EXPORTS]

__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
