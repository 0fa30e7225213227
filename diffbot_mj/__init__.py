"""diffbot-mj, the MuJoCo side."""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported. Without a display
# (CI, servers) the only one that works is OSMesa, so make it the default here,
# before anything below imports mujoco. An explicit MUJOCO_GL always wins.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY"):
    _os.environ["MUJOCO_GL"] = "osmesa"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

__version__ = "0.1.0"
