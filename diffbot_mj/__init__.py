"""diffbot-mj, the MuJoCo side.

Public API (each name lives in the module given; importing the package imports none of
them, so ``import mujoco``, which loads this package's plugin through the
``mujoco.plugins`` entry point, stays cheap):

* :func:`simulate_scenario` (:mod:`.runner`): a paper scenario on the MuJoCo robot.
* :func:`compare`, :class:`CompareResult` (:mod:`.comparison`): MuJoCo against both
  analytic models, one experiment's result (trajectory, references, steady states,
  metrics, verdict).
* :func:`build_model`, :func:`build_spec` (:mod:`.robot`): the MjModel of a
  :class:`analytic.Params`, with the callback, builtin or native-plugin motors.
* :func:`motor_callbacks` (:mod:`.motors`), :func:`assess` (:mod:`.comparison`).
"""

import os as _os
import sys as _sys

from .lazy import front_door

# MuJoCo picks its OpenGL backend when it is first imported. Without a display (CI,
# servers) the only one that works is OSMesa, so make it the default before anything
# here imports mujoco. An explicit MUJOCO_GL always wins; once mujoco is imported
# (e.g. this package is being loaded by mujoco's plugin entry point) the choice is
# made and the environment is left alone.
if ("mujoco" not in _sys.modules and "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY")
        and not _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ["MUJOCO_GL"] = "osmesa"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

__version__ = "0.1.0"

#: public name -> the module that owns it
_EXPORTS = {
    "simulate_scenario": "simulation", "ALL_COLUMNS": "simulation", "EXTRA": "simulation",
    "compare": "comparison", "CompareResult": "comparison", "TOLERANCES": "comparison",
    "STEADY_TOLERANCES": "comparison", "settle_time": "comparison", "case_scenario": "comparison",
    "Feasibility": "comparison", "Finding": "comparison", "Thresholds": "comparison", "assess": "comparison",
    "MJCF_DIR": "robot", "SCENE_XML": "robot", "BuiltModel": "robot", "ModelBuildError": "robot",
    "build_model": "robot", "build_spec": "robot", "cog_inside_support": "robot", "inertia_report": "robot",
    "mass_layout": "robot",
    "MotorHandler": "motors", "installed": "motors", "motor_callbacks": "motors", "registered_models": "motors",
}


__all__ = ["__version__", *_EXPORTS]


__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
