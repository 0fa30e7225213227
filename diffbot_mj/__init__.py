"""diffbot-mj, the MuJoCo side.

Public API: :func:`simulate_scenario` (a paper scenario on the MuJoCo robot),
:func:`compare` (MuJoCo vs the analytic models), :func:`build_model` (the
MjModel built from a :class:`analytic.Params` via MjSpec),
:func:`motor_callbacks` (the per-model callback context), :func:`assess`
(feasibility findings).
"""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported. Without a display
# (CI, servers) the only one that works is OSMesa, so make it the default here,
# before anything below imports mujoco. An explicit MUJOCO_GL always wins.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ["MUJOCO_GL"] = "osmesa"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

__version__ = "0.1.0"

from ._compare import STEADY_TOLERANCES, TOLERANCES, CompareResult, compare, settle_time
from ._feasibility import Feasibility, Finding, Limits, assess
from ._model import (MJCF_DIR, SCENE_XML, BuiltModel, ModelBuildError, build_model, build_spec, cog_inside_support,
                     inertia_report, mass_layout)
from ._motor import MotorHandler, installed, motor_callbacks, registered_models
from ._runner import ALL_COLUMNS, EXTRA, simulate_scenario

__all__ = ["__version__", "simulate_scenario", "compare", "CompareResult", "TOLERANCES", "STEADY_TOLERANCES",
           "settle_time", "Feasibility", "Finding", "Limits", "assess", "MJCF_DIR", "SCENE_XML", "BuiltModel",
           "ModelBuildError", "build_model", "build_spec", "cog_inside_support", "inertia_report", "mass_layout",
           "MotorHandler", "installed", "motor_callbacks", "registered_models", "ALL_COLUMNS", "EXTRA"]
