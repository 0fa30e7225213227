"""Offscreen renders with MuJoCo's own renderer (OSMesa on a machine without a display).

The front door: the rest of the package and its users import ``from diffbot_mj import render`` and call
``render.X``. Behind it, each private module owns one part:

* ``_scene``: what stills and videos share: colours, render settings, the projector of a rendered frame,
  :class:`Track` (a run's planar motion), :class:`Actor` (a track with its colour and label), the robot and its
  ghosts added to a scene; :data:`ROBOTS`, each model's label and colour.
* ``_still``: :func:`topdown`, an orthographic top view like the paper's trajectory figures.
* ``_overlay``: what Pillow draws over a frame (a still's scale bar, legend and clock; a video's boxes, legend
  and overview inset).
* ``_chase``: the pieces of a chase-camera frame: the camera, the offscreen renderer on a pixel box, the
  robots' pixel boxes, the trails, the shadow and the floor's grid.
* ``_video``: :func:`video`, an H.264 MP4 of several :class:`Actor` s seen by a camera that follows the MuJoCo
  robot.
* ``_jobs``: :func:`render_experiment` and :func:`render_closed_loop`, the main job's renders of one run as
  plain-data jobs (:func:`compare_job`, :func:`closed_loop_job`), run in a worker process by
  :class:`RenderPool` while the main process simulates.

``MUJOCO_GL`` defaults to ``osmesa`` when no display is set (the package's ``__init__``, which runs before
these modules); the caller may set it (``egl``, ``glfw``) before importing mujoco.
"""

from __future__ import annotations

from ._jobs import (EXTRA_VIDEO_SECONDS, ROBOTS, RenderJob, RenderPool, RenderResult, closed_loop_job, compare_job,
                    render_closed_loop, render_experiment, video_title)
from ._scene import Actor, Track
from ._still import topdown
from ._video import VIDEO_SECONDS, video

__all__ = ["topdown", "video", "Track", "Actor", "ROBOTS", "VIDEO_SECONDS", "EXTRA_VIDEO_SECONDS", "video_title",
           "RenderJob", "RenderResult", "RenderPool", "compare_job", "closed_loop_job", "render_experiment",
           "render_closed_loop"]
