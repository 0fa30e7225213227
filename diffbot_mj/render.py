"""Offscreen renders with MuJoCo's own renderer (OSMesa on a machine without a display): the front door.

The rest of the package and its users import ``from diffbot_mj import render`` and call ``render.X``; the
names live in the module that owns them, and this one re-exports them:

* :mod:`.render_scene` — what stills and videos share: colours, :class:`RenderSettings`,
  :class:`Projector`, :class:`Track`, :func:`qpos_from_row`, :class:`Actor`, the robot and its ghosts.
* :mod:`.render_still` — :func:`topdown`, an orthographic top view like the paper's trajectory figures.
* :mod:`.render_overlay` — what Pillow draws over a frame: :func:`annotate` (a still's scale bar, legend
  and clock), :func:`text_patch`, :func:`video_layout` and a video's legend and overview inset.
* :mod:`.render_chase` — the pieces of a chase-camera frame: the camera, :class:`Offscreen`, the robots'
  pixel boxes, the trails, the shadow and the floor's grid.
* :mod:`.render_video` — :func:`video`, an H.264 MP4 of several :class:`Actor` s seen by a camera that
  follows the MuJoCo robot.
* :mod:`.render_jobs` — :func:`render_experiment` and :func:`render_closed_loop`, the main job's renders of
  one run, run in a worker process by :class:`RenderPool` while the main process simulates.

``MUJOCO_GL`` defaults to ``osmesa`` when no display is set (the package's ``__init__``, which runs before
these modules); the caller may set it (``egl``, ``glfw``) before importing mujoco.
"""

from __future__ import annotations

from .render_chase import (BACKGROUND_LEVEL, CHASE_ELEVATION, CHASE_FILL, FLOOR_RGB, GHOST_SHRINK, GRID_M,
                           GRID_RGB, SHADOW_RGB, TRAIL_STEP, TRAILS, Offscreen, chase_camera, chase_distance,
                           geoms_box, robot_reach, robots_box)
from .render_jobs import (EXTRA_VIDEO_SECONDS, REFERENCE_COLOUR, ROBOTS, RenderJob, RenderPool, RenderResult,
                          closed_loop_job, compare_job, comparison_actors, reference_track, render_closed_loop,
                          render_experiment, video_title)
from .render_overlay import SUPERSAMPLE, Box, Overlay, annotate, nice_length, text_patch, video_layout
from .render_scene import (ANALYTIC_TRACE, COG_TRACE, DRAKE_COLOUR, FAST, GHOST_FILL, GHOST_SCALE, MUJOCO_COLOUR,
                           MUJOCO_DEFAULTS, MUJOCO_TRACE, PAPER_COLOUR, RIGID_COLOUR, ROBOT_EMISSION, ROBOT_PARTS,
                           TRACK_COLUMNS, Actor, Projector, RenderSettings, Track, add_robot, ensure_framebuffer,
                           light_gain, projector, qpos_from_row, wheel_angles)
from .render_still import STILL_SLICES, topdown
from .render_video import VIDEO_FPS, VIDEO_SECONDS, VIDEO_SIZE, VideoInfo, video, video_frames


__all__ = [
    # render_scene
    "MUJOCO_TRACE", "COG_TRACE", "ANALYTIC_TRACE", "MUJOCO_COLOUR", "RIGID_COLOUR", "PAPER_COLOUR",
    "GHOST_SCALE", "RenderSettings", "MUJOCO_DEFAULTS", "FAST", "Projector", "projector", "wheel_angles",
    "TRACK_COLUMNS", "Track", "qpos_from_row", "light_gain", "add_robot", "ensure_framebuffer", "Actor",
    "GHOST_FILL", "ROBOT_PARTS", "ROBOT_EMISSION", "DRAKE_COLOUR",
    # render_still
    "STILL_SLICES", "topdown",
    # render_overlay
    "nice_length", "Box", "Overlay", "annotate", "text_patch", "SUPERSAMPLE", "video_layout",
    # render_chase
    "TRAILS", "CHASE_ELEVATION", "CHASE_FILL", "FLOOR_RGB", "GRID_RGB", "SHADOW_RGB", "GRID_M", "TRAIL_STEP",
    "GHOST_SHRINK", "chase_distance", "chase_camera", "BACKGROUND_LEVEL", "Offscreen", "robot_reach",
    "robots_box", "geoms_box",
    # render_video
    "VIDEO_SIZE", "VIDEO_FPS", "VIDEO_SECONDS", "VideoInfo", "video_frames", "video",
    # render_jobs
    "EXTRA_VIDEO_SECONDS", "video_title", "ROBOTS", "RenderJob", "RenderResult", "render_experiment",
    "comparison_actors", "compare_job", "RenderPool", "REFERENCE_COLOUR", "reference_track", "closed_loop_job",
    "render_closed_loop",
]
