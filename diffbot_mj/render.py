"""Offscreen renders with MuJoCo's own renderer (OSMesa on a machine without a display).

* :func:`topdown` — an orthographic top view like the paper's trajectory figures:
  the MuJoCo robot at its final pose (solid, in its legend blue) and start pose
  (translucent), the analytic models as outlines around it at their final poses,
  and every trace (the models' narrower, on top); :func:`annotate` adds a scale
  bar, a legend and a clock (Pillow).
* :func:`video` — an H.264 MP4 (the ffmpeg bundled by ``imageio-ffmpeg``) of
  several :class:`Actor` s at once, seen by a camera that follows the MuJoCo
  robot (solid, blue); the analytic models as outlined ghosts that never cover
  it, each with growing anti-aliased trails of both wheels and the caster (the
  models' dashed), an overview inset of the whole path and a legend.
* :func:`render_experiment` — the main job's renders of one experiment, run in
  a worker process by :class:`RenderPool` while the main process simulates.

``MUJOCO_GL`` defaults to ``osmesa`` when no display is set (the package's
``__init__``, which runs before this module); the caller may set it (``egl``,
``glfw``) before importing mujoco.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from analytic import Trajectory


__all__ = ["MUJOCO_TRACE", "COG_TRACE", "ANALYTIC_TRACE", "MUJOCO_COLOUR", "RIGID_COLOUR", "PAPER_COLOUR",
           "GHOST_SCALE", "VIDEO_SIZE", "VIDEO_FPS", "VIDEO_SECONDS", "EXTRA_VIDEO_SECONDS", "RenderSettings", "MUJOCO_DEFAULTS", "FAST",
           "Projector", "projector", "wheel_angles", "TRACK_COLUMNS", "Track", "qpos_from_row",
           "light_gain", "add_robot", "ensure_framebuffer", "STILL_SLICES", "topdown", "nice_length", "Box", "Overlay", "annotate",
           "text_patch", "Actor", "TRAILS", "CHASE_ELEVATION", "CHASE_FILL", "FLOOR_RGB", "GRID_RGB", "SHADOW_RGB",
           "GRID_M", "SUPERSAMPLE", "TRAIL_STEP", "GHOST_FILL", "GHOST_SHRINK", "chase_distance", "chase_camera", "video_layout",
           "VideoInfo", "video_frames", "BACKGROUND_LEVEL", "ROBOT_PARTS", "ROBOT_EMISSION", "Offscreen",
           "robot_reach", "robots_box", "geoms_box", "video", "video_title", "ROBOTS", "RenderJob", "RenderResult",
           "render_experiment", "comparison_actors", "DRAKE_COLOUR", "compare_job", "RenderPool", "REFERENCE_COLOUR", "reference_track", "closed_loop_job",
           "render_closed_loop"]


MUJOCO_TRACE = (0.10, 0.10, 0.45, 1.0)
COG_TRACE = (0.85, 0.05, 0.05, 1.0)
ANALYTIC_TRACE = (1.0, 0.55, 0.0, 1.0)
#: colours of the robots in videos and stills (saturated: a channel leads the
#: others by > 100/255, so H.264's 4:2:0 chroma keeps them apart)
MUJOCO_COLOUR = (0.10, 0.30, 1.0, 1.0)
RIGID_COLOUR = ANALYTIC_TRACE
PAPER_COLOUR = (0.05, 0.80, 0.15, 1.0)
#: the second simulator's robot (an outlined ghost): a neutral dark grey, a colour no blend of the others
#: gives (every mix of the blue, green, orange and magenta with the light floor is brighter than 90 levels or
#: hued), and one that H.264's 4:2:0 chroma cannot smear (it lives in the full-resolution luma)
DRAKE_COLOUR = (0.15, 0.15, 0.15, 1.0)

#: size of a ghost robot's geoms relative to the robot's
GHOST_SCALE = 1.04
#: video defaults: 960x544 at 30 frames per second. The chase camera keeps the robot about 210 pixels
#: tall at this size; 1280x720 cost 2.5 x the time a frame (measured: 132 against 52 ms at load 12 on
#: 2 cores), which the main job's four videos cannot pay
VIDEO_SIZE = (960, 544)
VIDEO_FPS = 30
#: a video lasts the simulated time, clamped to this range [s] of video time
VIDEO_SECONDS = (10.0, 20.0)
#: the length of the main job's videos beyond the comparisons' (the robot of real parts, the closed loop's
#: square) [s]: 8 s (240 frames) each, which the render worker pays for while those sections simulate
EXTRA_VIDEO_SECONDS = (8.0, 8.0)


@dataclass(frozen=True)
class RenderSettings:
    """OpenGL features of a frame (MuJoCo's mjtRndFlag and offscreen multisampling).

    Defaults are what ``benchmarks/bench_render.py`` measured fastest at 1280x720
    under OSMesa, with nothing lost that these flat-floor scenes need: shadows,
    reflections, skybox and 4 x multisampling off, fog and haze off. Measured
    (load 6 on 2 cores): MuJoCo's defaults 344 ms a frame; shadows off 0.45 x,
    multisampling off 0.61 x, skybox off 0.78 x, reflections off 0.81 x, all
    off 0.068 x (23.5 ms); fog or haze on over all-off costs 1.7-1.9 x that.
    """

    shadows: bool = False
    reflections: bool = False
    skybox: bool = False
    fog: bool = False
    haze: bool = False
    offsamples: int = 0       # multisample anti-aliasing samples of the offscreen buffer

    def __post_init__(self) -> None:
        if not 0 <= self.offsamples <= 16:
            raise ValueError(f"RenderSettings.offsamples is {self.offsamples}; allowed 0..16")

    def apply_model(self, model: mujoco.MjModel) -> None:
        """Set the model-level part (read when the renderer's context is made)."""
        model.vis.quality.offsamples = self.offsamples

    def apply_scene(self, scene: mujoco.MjvScene) -> None:
        """Set the scene flags (after every ``update_scene``, which keeps them)."""
        f = mujoco.mjtRndFlag
        scene.flags[f.mjRND_SHADOW] = self.shadows
        scene.flags[f.mjRND_REFLECTION] = self.reflections
        scene.flags[f.mjRND_SKYBOX] = self.skybox
        scene.flags[f.mjRND_FOG] = self.fog
        scene.flags[f.mjRND_HAZE] = self.haze


#: MuJoCo's own defaults (shadows, reflections, skybox on; 4 samples): the benchmark's baseline
MUJOCO_DEFAULTS = RenderSettings(shadows=True, reflections=True, skybox=True, offsamples=4)
FAST = RenderSettings()


@dataclass(frozen=True)
class Projector:
    """World -> pixel mapping of a rendered frame (from the frame's own OpenGL camera)."""

    pos: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    right: np.ndarray
    near: float
    bottom: float
    top: float
    center: float
    width: int
    height: int
    orthographic: bool = False

    def __call__(self, xyz: np.ndarray) -> np.ndarray:
        """(n, 3) world points [m] -> (n, 2) pixel (column, row), row 0 at the top."""
        d = np.atleast_2d(xyz) - self.pos
        z = d @ self.forward
        x = d @ self.right
        y = d @ self.up
        # perspective: the frustum is given at the near plane; orthographic: in world units at any depth
        s = 1.0 if self.orthographic else self.near / z
        half_h = 0.5 * (self.top - self.bottom)
        half_w = half_h * self.width / self.height
        u = (x * s - self.center + half_w) / (2 * half_w) * self.width
        v = (1 - (y * s - self.bottom) / (self.top - self.bottom)) * self.height
        return np.stack([u, v], axis=1)

    def metres_per_pixel(self, depth: float | None = None) -> float:
        """Size of a pixel [m] (orthographic) or at ``depth`` [m] along the view (perspective)."""
        span = self.top - self.bottom
        if not self.orthographic:
            span *= depth / self.near
        return span / self.height


def projector(scene: mujoco.MjvScene, width: int, height: int) -> Projector:
    cams = [scene.camera[0], scene.camera[1]]
    pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
    fwd = np.array(cams[0].forward, float)
    up = np.array(cams[0].up, float)
    right = np.cross(fwd, up)
    c = cams[0]
    return Projector(pos, fwd, up, right, float(c.frustum_near), float(c.frustum_bottom), float(c.frustum_top),
                     float(c.frustum_center), width, height, bool(c.orthographic))


def wheel_angles(tr: Trajectory, p) -> np.ndarray:
    """(n, 2) wheel spin angles [rad]: the trapezoid integral of omega / p_G."""
    w = tr.select(("omega_L", "omega_P")) / p.p_G
    dt = np.diff(tr.t)[:, None]
    return np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * dt * (w[1:] + w[:-1]), axis=0)])


def _qpos(model: mujoco.MjModel, x: float, y: float, alpha: float, r: float, spins=None, pitch: float = 0.0,
          roll: float = 0.0) -> np.ndarray:
    q = model.qpos0.copy()
    q[0:3] = [x, y, r]
    # heading, then nose up by ``pitch`` (about the body's -y) and left side up by ``roll`` (about its x)
    qa = np.array([math.cos(alpha / 2), 0, 0, math.sin(alpha / 2)])
    qp = np.array([math.cos(pitch / 2), 0, -math.sin(pitch / 2), 0])
    qr = np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    tmp, out = np.empty(4), np.empty(4)
    mujoco.mju_mulQuat(tmp, qa, qp)
    mujoco.mju_mulQuat(out, tmp, qr)
    q[3:7] = out
    if spins is not None:
        for side, col in (("left", 0), ("right", 1)):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_wheel_joint")
            if j >= 0:
                q[model.jnt_qposadr[j]] = spins[col]
    return q


#: columns of a :class:`Track`
TRACK_COLUMNS = ("t", "x_B", "y_B", "alpha", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K", "x_T", "y_T",
                 "spin_L", "spin_P", "z_B", "pitch", "roll")


@dataclass(frozen=True)
class Track:
    """A run's planar motion, all a render needs (small enough to send to a worker process).

    Attributes:
        data: (n_steps, len(TRACK_COLUMNS)) time [s], pose of B [m, m, rad], wheel
            contacts L, P, caster K and CoG T [m], wheel spin angles [rad], and the height of B [m],
            pitch (nose up) and roll (left side up) [rad] of a run that records them (MuJoCo's; an
            analytic model's robot stays flat: B at the wheel radius, no tilt).
    """

    data: np.ndarray

    def __post_init__(self) -> None:
        d = np.asarray(self.data, float)
        if d.ndim != 2 or d.shape[1] != len(TRACK_COLUMNS) or len(d) < 2:
            raise ValueError(f"Track.data has shape {d.shape}; expected (n >= 2, {len(TRACK_COLUMNS)})")
        if not np.all(np.diff(d[:, 0]) > 0):
            raise ValueError("Track.data: time must increase")
        object.__setattr__(self, "data", d)

    @classmethod
    def from_trajectory(cls, tr: Trajectory, p, max_rows: int = 4000) -> "Track":
        """Every ``ceil(n / max_rows)``-th sample of ``tr`` (and its last); CoG from B's pose (the chassis is
        rigid: T = B + l_T h), wheel spins integrated at the full rate before thinning."""
        n = len(tr.t)
        spins = wheel_angles(tr, p)
        a = tr["alpha"]
        has = set(tr.columns)
        tilt = [tr["z_B"] if "z_B" in has else np.full(n, p.r)]
        tilt += [np.unwrap(np.nan_to_num(tr[k])) if k in has else np.zeros(n) for k in ("pitch", "roll")]
        cols = [tr.t, tr["x_B"], tr["y_B"], a, tr["x_L"], tr["y_L"], tr["x_P"], tr["y_P"], tr["x_K"], tr["y_K"],
                tr["x_B"] + p.l_T * np.cos(a), tr["y_B"] + p.l_T * np.sin(a), spins[:, 0], spins[:, 1], *tilt]
        step = max(1, math.ceil(n / max_rows))
        rows = np.unique(np.r_[np.arange(0, n, step), n - 1])
        return cls(np.column_stack(cols)[rows])

    def col(self, name: str) -> np.ndarray:
        """(n,) one column."""
        return self.data[:, TRACK_COLUMNS.index(name)]

    def xy(self, point: str) -> np.ndarray:
        """(n, 2) path of point B, L, P, K or T [m]."""
        return np.column_stack([self.col(f"x_{point}"), self.col(f"y_{point}")])

    def at(self, t: np.ndarray) -> np.ndarray:
        """(len(t), n_columns) linear interpolation at times t [s] (angles too: they are unwrapped)."""
        ts = self.col("t")
        return np.column_stack([np.interp(t, ts, self.data[:, i]) for i in range(self.data.shape[1])])


def qpos_from_row(model: mujoco.MjModel, row: np.ndarray, r: float) -> np.ndarray:
    """qpos drawing a :class:`Track` row (B pose, tilt and wheel spins); ``r`` the wheel radius [m]."""
    i = TRACK_COLUMNS.index
    alpha, pitch, roll = row[i("alpha")], row[i("pitch")], row[i("roll")]
    if math.cos(pitch) < 0:
        # pitched past the vertical (the robot of real parts somersaults): the recorded heading is that of
        # the nose's horizontal part, which now points backwards, and roll, read against an up axis that
        # points down, is off by pi
        alpha += math.pi
        roll = math.remainder(roll - math.pi, 2 * math.pi)
    # the recorded pitch is atan2 of the nose's height against the up axis' height, which roll shortens
    pitch = math.atan2(math.sin(pitch) * math.cos(roll), math.cos(pitch))
    q = _qpos(model, row[i("x_B")], row[i("y_B")], alpha, r, (row[i("spin_L")], row[i("spin_P")]), pitch, roll)
    q[2] = row[i("z_B")]
    return q


def light_gain(model: mujoco.MjModel) -> np.ndarray:
    """(3,) factor OpenGL's fixed lighting multiplies a geom's colour by on a face seen head-on and lit
    head-on by every light: emission 1 + the headlight's and each light's ambient and diffuse."""
    g = 1.0 + np.asarray(model.vis.headlight.ambient) + np.asarray(model.vis.headlight.diffuse)
    for i in range(model.nlight):
        if model.light_active[i]:
            g = g + model.light_ambient[i] + model.light_diffuse[i]
    return g


def _add_segments(scene: mujoco.MjvScene, pts: np.ndarray, rgba, radius: float, z: float,
                  gain: np.ndarray | None = None) -> None:
    # a trace is data, not a lit object: emissive, its colour divided by the lights' gain so the
    # pixel shows the colour asked for (else every channel saturates)
    c = np.asarray(rgba, np.float32).copy()
    if gain is not None:
        c[:3] = np.clip(c[:3] / gain, 0.0, 1.0)
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    for a, b, length in zip(pts[:-1], pts[1:], d):
        if scene.ngeom >= scene.maxgeom:
            return
        if length < 1e-12:
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), c)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.array([a[0], a[1], z]),
                             np.array([b[0], b[1], z]))
        g.emission = 1.0
        g.specular = 0.0
        g.shininess = 0.0
        scene.ngeom += 1


def _add_polyline(scene: mujoco.MjvScene, pts: np.ndarray, rgba, radius: float, z: float, budget: int,
                  gain: np.ndarray | None = None) -> None:
    if len(pts) < 2:
        return
    step = max(1, int(math.ceil((len(pts) - 1) / budget)))
    _add_segments(scene, np.vstack([pts[::step], pts[-1:]]), rgba, radius, z, gain)


def add_robot(model: mujoco.MjModel, data: mujoco.MjData, scene: mujoco.MjvScene, rgba=None,
               alpha: float = 1.0) -> None:
    """Add the robot's geoms at ``data``'s pose; ``rgba`` tints them (a ghost), ``alpha`` its opacity."""
    opt = mujoco.MjvOption()
    n0 = scene.ngeom
    mujoco.mjv_addGeoms(model, data, opt, mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
    for i in range(n0, scene.ngeom):
        g = scene.geoms[i]
        if rgba is not None:
            g.rgba[:3] = rgba[:3]
            # a ghost where the models agree coincides with the robot: a shell 4 % larger shows both
            # rather than their faces fighting for the same depth
            g.size[:] = np.asarray(g.size) * GHOST_SCALE
        g.rgba[3] = alpha


def ensure_framebuffer(model: mujoco.MjModel, width: int, height: int) -> None:
    # The offscreen buffer size is a model setting (visual/global offwidth);
    # raise it for large frames rather than asking every MJCF to carry it.
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)


def _static_scene(model: mujoco.MjModel, settings: RenderSettings) -> tuple[mujoco.MjData, mujoco.MjvOption]:
    settings.apply_model(model)
    d = mujoco.MjData(model)
    return d, mujoco.MjvOption()


#: (slices, stacks) of the top-down still's curved geoms (MuJoCo's default 28, 16): the still draws each trace as
#: up to 400 capsules 3-9 pixels wide, whose triangles dominate its render on OSMesa (measured: 3,700 capsules
#: cost 2.06 s of CPU at 28 x 16, 0.50 s at 12 x 6); at 16 x 9 a still's pixels differ from the default's only in
#: the shading bands of the wheels (fig9: 1,418 of 409,600 pixels by more than 16 levels)
STILL_SLICES = (16, 9)


def topdown(model: mujoco.MjModel, qpos_start: np.ndarray, qpos_final: np.ndarray,
            traces: list[tuple[np.ndarray, tuple]], width: int = 720, height: int = 720,
            margin: float = 0.15, max_segments: int = 400, ghosts: list[tuple[np.ndarray, tuple]] = (),
            settings: RenderSettings = FAST) -> tuple[np.ndarray, Projector]:
    """Render the orthographic top view (image x = world +x, image up = world +y, one scale everywhere).

    Args:
        model: the compiled robot scene (its fovy is set to the view's height for the render).
        qpos_start, qpos_final: (nq,) states to draw the robot at (start translucent, final solid).
        traces: list of ((n, 2) xy points [m], rgba[, width factor]); drawn just above the floor, 3.2 pixels
            wide times the factor.
        ghosts: list of ((nq,) state, rgba): more robots, drawn as outlines and a faint fill around the
            robot (in the legend's blue), never over it.
        margin: empty border around everything drawn, as a fraction of the drawn extent.
    Returns:
        (height, width, 3) uint8 image and its :class:`Projector`.
    """
    allpts = np.vstack([t[0] for t in traces] + [qpos_start[None, :2], qpos_final[None, :2]]
                       + [q[None, :2] for q, _ in ghosts])
    # pad by the robot's own size (its bodies extend ~0.1 m around B)
    lo, hi = allpts.min(0) - 0.1, allpts.max(0) + 0.1
    aspect = width / height
    span = max(float(hi[1] - lo[1]), float(hi[0] - lo[0]) / aspect, 0.3) * (1 + 2 * margin)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.orthographic = 1
    cam.lookat[:] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]
    cam.elevation = -90.0
    cam.azimuth = 90.0
    cam.distance = 3.0            # above everything; an orthographic view's scale does not depend on it
    fovy = model.vis.global_.fovy
    quality = (model.vis.quality.numslices, model.vis.quality.numstacks)
    # MuJoCo 4.1's orthographic free camera frames what the perspective one would at the lookat
    # distance: view height 2 distance tan(global/fovy / 2), fovy in degrees (4.0 read global/fovy as
    # the height in metres); checked against the scene's frustum below
    model.vis.global_.fovy = 2.0 * math.degrees(math.atan(0.5 * span / cam.distance))
    d, opt = _static_scene(model, settings)
    ds = []
    for q in [qpos_final, qpos_start] + [q for q, _ in ghosts]:
        dd = mujoco.MjData(model)
        dd.qpos[:] = q
        mujoco.mj_forward(model, dd)
        ds.append(dd)
    radius = span / height * 1.6
    gain = light_gain(model)
    ensure_framebuffer(model, width, height)
    try:
        # the context tessellates every capsule of the traces (thousands, a few pixels wide) as finely as the
        # robot's wheels: at STILL_SLICES the still costs 0.38 x (fig9: 3.0 -> 1.1 s of CPU)
        model.vis.quality.numslices, model.vis.quality.numstacks = STILL_SLICES
        with mujoco.Renderer(model, height, width, max_geom=20000) as r:
            r.update_scene(ds[0], camera=cam, scene_option=opt)
            top = float(r.scene.camera[0].frustum_top)
            if not math.isclose(top, 0.5 * span, rel_tol=1e-5):
                raise RuntimeError(f"topdown: MuJoCo {mujoco.__version__} framed the orthographic view "
                                   f"{2 * top:.6g} m high instead of {span:.6g} m (its free-camera rule changed)")
            settings.apply_scene(r.scene)
            _tint_solid(r.scene, _part_colours(model))
            add_robot(model, ds[1], r.scene, alpha=0.35)
            budget = max(200, (r.scene.maxgeom - r.scene.ngeom - 10) // max(len(traces), 1))
            widths = [radius * (w[0] if w else 1.0) for _, _, *w in traces]
            for rank, k in enumerate(sorted(range(len(traces)), key=lambda k: -widths[k])):
                pts, rgba = traces[k][:2]
                # a narrower trace lies on top of a wider one: its capsules' tops are the higher
                _add_polyline(r.scene, pts, rgba, widths[k], z=0.002 + max(widths) - widths[k] + 1e-4 * rank,
                              budget=min(budget, max_segments), gain=gain)
            img = r.render().copy()
            proj = projector(r.scene, width, height)
            if ghosts:
                # the ghosts as outlines around the solid robot, never over it (segmentation renders of the
                # robot and of each ghost alone, the floor hidden)
                bare = mujoco.MjvOption()
                bare.geomgroup[0] = 0
                r.enable_segmentation_rendering()
                r.update_scene(ds[0], camera=cam, scene_option=bare)
                robot = r.render()[..., 0] >= 0
                for k, (dd, (_, rgba)) in enumerate(zip(ds[2:], ghosts)):
                    r.update_scene(dd, camera=cam, scene_option=bare)
                    ids = r.render()[..., 0].astype(np.int32) + 1
                    ring, sil = _outline(ids, max(1, 4 - 2 * k), 1)     # each later ghost's outline inside
                    _paint_ghost(img, robot, ring, sil, rgba)
                r.disable_segmentation_rendering()
    finally:
        model.vis.global_.fovy = fovy
        model.vis.quality.numslices, model.vis.quality.numstacks = quality
    return img, proj


def _font(size: int):

    return ImageFont.load_default(size=size)


def nice_length(target: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``target`` [m] (a scale bar's length)."""
    if not target > 0:
        raise ValueError(f"nice_length: target is {target}; must be > 0")
    k = math.floor(math.log10(target))
    return max(m * 10.0 ** k for m in (1, 2, 5) if m * 10.0 ** k <= target * (1 + 1e-12))


def _fmt_m(x: float) -> str:
    return f"{x * 100:g} cm" if x < 1 else f"{x:g} m"


@dataclass(frozen=True)
class Box:
    """A pixel rectangle drawn over a frame: columns [u0, u1), rows [v0, v1)."""

    u0: int
    v0: int
    u1: int
    v1: int

    def contains(self, uv: np.ndarray) -> np.ndarray:
        """(n,) whether pixels (n, 2) lie inside."""
        uv = np.atleast_2d(uv)
        return (uv[:, 0] >= self.u0) & (uv[:, 0] < self.u1) & (uv[:, 1] >= self.v0) & (uv[:, 1] < self.v1)


@dataclass(frozen=True)
class Overlay:
    """What :func:`annotate` drew, and where (tests check the frame outside these boxes)."""

    boxes: tuple[Box, ...] = ()
    scale_m: float | None = None       # the scale bar's length [m]
    scale_px: float | None = None      # and in pixels


def _legend_size(legend, font, pad, swatch) -> tuple[int, int]:
    w = max(int(font.getlength(label)) for label, _ in legend) + swatch + 3 * pad
    h = len(legend) * (swatch + pad) + pad
    return w, h


def annotate(img: np.ndarray, proj: Projector | None, legend: list[tuple[str, tuple]], *,
             scale_bar: bool = False, clock: str | None = None, title: str | None = None,
             avoid: np.ndarray | None = None, font_px: int | None = None) -> tuple[np.ndarray, Overlay]:
    """Draw a legend, optionally a scale bar (orthographic frames only), a clock and a title.

    Args:
        img: (h, w, 3) uint8 frame.
        proj: the frame's projector (for the scale bar and ``avoid``).
        legend: (label, rgba) entries, one colour swatch each.
        avoid: (n, 2) pixels the legend and scale bar should not cover (the traces):
            they go into the image corner holding the fewest.
    Returns:
        the annotated (h, w, 3) uint8 frame and an :class:`Overlay` saying where the boxes are.
    """

    h, w = img.shape[:2]
    fs = font_px or max(12, h // 40)
    font = _font(fs)
    pad, sw = fs // 2, fs
    im = Image.fromarray(img)
    dr = ImageDraw.Draw(im, "RGBA")
    boxes = []
    lw, lh = _legend_size(legend, font, pad, sw) if legend else (0, 0)
    bar_m = bar_px = None
    if scale_bar:
        if proj is None or not proj.orthographic:
            raise ValueError("annotate: a scale bar needs an orthographic frame's projector")
        mpp = proj.metres_per_pixel()
        bar_m = nice_length(0.25 * w * mpp)
        bar_px = bar_m / mpp
        lw = max(lw, int(bar_px) + 2 * pad)
        lh += fs + 3 * pad
    corners = {"bl": (pad, h - pad - lh), "br": (w - pad - lw, h - pad - lh), "tl": (pad, pad),
               "tr": (w - pad - lw, pad)}
    if clock is not None or title is not None:
        corners.pop("tl")               # the clock and title live there
    if avoid is not None and len(avoid):
        counts = {k: int(Box(u, v, u + lw, v + lh).contains(avoid).sum()) for k, (u, v) in corners.items()}
        where = min(counts, key=lambda k: (counts[k], list(corners).index(k)))
    else:
        where = next(iter(corners))
    if legend or scale_bar:
        u, v = corners[where]
        box = Box(u, v, u + lw, v + lh)
        boxes.append(box)
        dr.rectangle([box.u0, box.v0, box.u1 - 1, box.v1 - 1], fill=(255, 255, 255, 255), outline=(60, 60, 60, 255))
        y = v + pad
        for label, rgba in legend:
            c = tuple(int(round(255 * x)) for x in rgba[:3])
            dr.rectangle([u + pad, y, u + pad + sw - 1, y + sw - 1], fill=c + (255,))
            dr.text((u + 2 * pad + sw, y + sw // 2), label, fill=(0, 0, 0, 255), font=font, anchor="lm")
            y += sw + pad
        if scale_bar:
            yb = y + pad
            dr.rectangle([u + pad, yb, u + pad + bar_px, yb + max(3, fs // 4)], fill=(0, 0, 0, 255))
            dr.text((u + pad, yb + max(3, fs // 4) + pad // 2), _fmt_m(bar_m), fill=(0, 0, 0, 255), font=font)
    out = np.asarray(im).copy()
    if clock is not None or title is not None:
        patch = text_patch([s for s in (title, clock) if s is not None], fs)
        box = Box(pad, pad, pad + patch.shape[1], pad + patch.shape[0])
        boxes.append(box)
        out[box.v0:box.v1, box.u0:box.u1] = patch
    return out, Overlay(tuple(boxes), bar_m, bar_px)


def text_patch(lines: list[str], font_px: int, width: int | None = None) -> np.ndarray:
    """(h, w, 3) uint8 white box with a grey border holding ``lines`` of black text (the clock and title);
    ``width`` [pixels] fixes its width (a clock's box keeps its size while the digits change)."""

    font = _font(font_px)
    pad = font_px // 2
    tw = width or max(int(font.getlength(s)) for s in lines) + 2 * pad
    th = len(lines) * (font_px + pad) + pad
    im = Image.new("RGB", (tw, th), (255, 255, 255))
    dr = ImageDraw.Draw(im)
    dr.rectangle([0, 0, tw - 1, th - 1], outline=(60, 60, 60))
    for i, s in enumerate(lines):
        dr.text((pad, pad + i * (font_px + pad)), s, fill=(0, 0, 0), font=font, anchor="lt")
    return np.asarray(im)


@dataclass(frozen=True)
class Actor:
    """One robot in a video: its motion, colour (its trails; its outline too when a ghost) and label.

    Attributes:
        trail_px: wheel trail width [pixels of the video]; the caster's is ``caster_px``.
        dash: (on, off) lengths [m] of a dashed trail, measured along the path on the floor (so the dashes
            stay put as the camera moves); None draws it solid.
        phase: where along the dash pattern the trail starts [m] (ghosts on one path dash out of step).
        halo_px: width of a ghost's outline [pixels], drawn around its silhouette but never over the
            solid robot: a ghost that coincides with the robot shows as a coloured rim around it.
    """

    track: Track
    rgba: tuple
    label: str
    ghost: bool = True
    trail_px: int = 5
    caster_px: int = 3
    dash: tuple[float, float] | None = None
    phase: float = 0.0
    halo_px: int = 3

    def __post_init__(self) -> None:
        if len(self.rgba) != 4 or not all(0 <= c <= 1 for c in self.rgba):
            raise ValueError(f"Actor.rgba is {self.rgba}; expected 4 values in [0, 1]")
        for name in ("trail_px", "caster_px", "halo_px"):
            if not 1 <= getattr(self, name) <= 50:
                raise ValueError(f"Actor.{name} is {getattr(self, name)}; allowed 1..50")
        if self.dash is not None and not (len(self.dash) == 2 and all(x > 0 for x in self.dash)):
            raise ValueError(f"Actor.dash is {self.dash}; expected (on, off) lengths > 0 [m] or None")


#: the trail points of every actor: both wheel contacts and the caster
TRAILS = ("L", "P", "K")

#: the chase camera: a fixed orientation (looking along +y, ``CHASE_ELEVATION`` [deg] down) whose look-at
#: point follows the MuJoCo robot's B; its distance makes the robot's bounding sphere span ``CHASE_FILL``
#: of the frame height (the robot's own silhouette is smaller: 0.3-0.45 of it, measured by the frame test)
CHASE_ELEVATION = -35.0
CHASE_FILL = 0.58
#: the video's floor (drawn, not rendered: the camera moves, and trails go under the robots) and its grid
#: (10 cm, faint: a finer or darker grid, moving under the camera, doubled the H.264 file)
FLOOR_RGB = (236, 236, 230)
GRID_RGB = (212, 212, 206)
SHADOW_RGB = (190, 190, 186)
GRID_M = 0.1
#: supersampling of the drawn floor, grid and trails (then box-filtered down: anti-aliased lines)
SUPERSAMPLE = 2
#: trail points closer than this along the path [m] are merged (the polylines stay smooth at the chase
#: camera's ~0.6 mm a pixel: one point per ~5 pixels)
TRAIL_STEP = 0.003
#: opacity of a ghost's fill (outside the solid robot)
GHOST_FILL = 0.22


def chase_distance(reach: float, fovy_deg: float, fill: float = CHASE_FILL) -> float:
    """Camera distance [m] at which a sphere of radius ``reach`` [m] at the look-at point spans ``fill`` of
    the frame height (perspective, vertical field of view ``fovy_deg``)."""
    if not 0 < fill < 1:
        raise ValueError(f"chase_distance: fill is {fill}; allowed (0, 1)")
    return 2 * reach / (fill * 2 * math.tan(math.radians(fovy_deg) / 2))


def chase_camera(lookat: np.ndarray, distance: float, elevation: float = CHASE_ELEVATION) -> mujoco.MjvCamera:
    """A free perspective camera looking along +y, down at ``elevation`` [deg], at ``lookat`` (3,) [m]."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.azimuth, cam.elevation, cam.distance = 90.0, elevation, distance
    return cam


def video_layout(width: int, height: int) -> dict[str, Box]:
    """Where a video's overlays are, from its size alone (a test of a decoded file needs nothing else):
    ``title`` (title and clock, top left), ``inset`` (the overview of the whole path, top right) and
    ``legend`` (bottom left)."""
    fs = _video_font_px(height)
    pad = fs // 2
    side = int(0.40 * height)
    title_h = 2 * (fs + pad) + pad
    legend_h = 3 * (fs + pad) + pad
    return {"title": Box(pad, pad, int(0.52 * width), pad + title_h),
            "inset": Box(width - pad - side, pad, width - pad, pad + side),
            "legend": Box(pad, height - pad - legend_h, int(0.60 * width), height - pad)}


def _video_font_px(height: int) -> int:
    return max(11, height // 40)


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`video` wrote.

    Attributes:
        frame_t: (n_frames,) simulated time [s] shown by each frame.
        projectors: each frame's world -> pixel map (the camera follows the robot).
        overlay: where the title/clock, legend and inset boxes are (:func:`video_layout`).
        poster: (height, width, 3) uint8 last frame (the whole trails).
        robot_px: (n_frames,) pixels of the solid robot drawn in each frame (a ghost's fill and outline
            are drawn only off them).
    """

    path: Path
    width: int
    height: int
    fps: int
    frame_t: np.ndarray
    projectors: tuple
    overlay: Overlay
    poster: np.ndarray = field(repr=False)
    seconds: float = 0.0                 # wall time of rendering and encoding
    robot_px: np.ndarray = field(default=None, repr=False)


def video_frames(t_end: float, fps: int = VIDEO_FPS, seconds: tuple[float, float] = VIDEO_SECONDS) -> np.ndarray:
    """Simulated times [s] of a video's frames: the run's length clamped to ``seconds`` of video, evenly."""
    if not t_end > 0:
        raise ValueError(f"video_frames: t_end is {t_end}; must be > 0")
    dur = min(max(t_end, seconds[0]), seconds[1])
    n = int(round(dur * fps))
    return np.linspace(0.0, t_end, n)


#: a pixel of the solid robot's render counts as the robot's when a channel exceeds this (the floor is not
#: rendered: the background is black, and the robot's emission keeps its darkest face above 30 levels)
BACKGROUND_LEVEL = 8
#: the solid robot's colours by part (all of the legend's hue: blue leads the other channels by > 60 levels
#: on every lit face), and their emission
ROBOT_PARTS = {"wheel": (0.05, 0.14, 0.62), "caster": (0.35, 0.55, 1.0), "rotor": (0.05, 0.14, 0.62)}
ROBOT_EMISSION = 0.3


class Offscreen:
    """MuJoCo's offscreen buffer in its own GL context (OSMesa here), rendering any pixel box of the full
    frame through a sub-frustum of the scene's camera: what lies outside the box costs nothing."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, max_geom: int = 2000):
        self.model, self.width, self.height = model, width, height
        self.gl = mujoco.GLContext(width, height)
        self.gl.make_current()
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.con)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._frustum = None

    def __enter__(self) -> "Offscreen":
        return self

    def __exit__(self, *exc) -> None:
        self.con.free()
        self.gl.free()

    def update(self, data: mujoco.MjData, opt: mujoco.MjvOption, cam: mujoco.MjvCamera,
               settings: RenderSettings) -> None:
        mujoco.mjv_updateScene(self.model, data, opt, mujoco.MjvPerturb(), cam, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)
        settings.apply_scene(self.scene)
        c = self.scene.camera[0]
        self._frustum = (float(c.frustum_bottom), float(c.frustum_top), float(c.frustum_center))

    def render_box(self, u0: int, v0: int, u1: int, v1: int, shrink: int = 1) -> np.ndarray:
        """(v1 - v0, u1 - u0, 3) uint8 pixels [v0, v1) x [u0, u1) of the full frame (row 0 at the top);
        ``shrink`` > 1: the same box at 1/shrink of the resolution (``(v1 - v0) // shrink`` rows...)."""
        bottom, top, centre = self._frustum
        half_w = 0.5 * (top - bottom) * self.width / self.height
        left = lambda u: centre - half_w + 2 * half_w * u / self.width   # noqa: E731
        down = lambda v: top - (top - bottom) * v / self.height           # noqa: E731
        for c in (self.scene.camera[0], self.scene.camera[1]):
            c.frustum_center = 0.5 * (left(u0) + left(u1))
            c.frustum_width = 0.5 * (left(u1) - left(u0))
            c.frustum_top, c.frustum_bottom = down(v0), down(v1)
        rect = mujoco.MjrRect(0, 0, (u1 - u0) // shrink, (v1 - v0) // shrink)
        mujoco.mjr_render(rect, self.scene, self.con)
        buf = np.empty((rect.height, rect.width, 3), np.uint8)
        mujoco.mjr_readPixels(buf, None, rect, self.con)
        for c in (self.scene.camera[0], self.scene.camera[1]):
            c.frustum_center, c.frustum_width, c.frustum_top, c.frustum_bottom = centre, 0.0, top, bottom
        return np.flipud(buf)


def robot_reach(model: mujoco.MjModel, r: float) -> tuple[float, float]:
    """(reach, height) [m]: the robot's geoms lie within ``reach`` of B in the plane and below ``height``
    (their bounding spheres at qpos0 with B at the wheel radius ``r``)."""
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    d.qpos[0:3] = [0.0, 0.0, r]
    mujoco.mj_kinematics(model, d)
    moving = model.geom_bodyid != 0
    c, rb = d.geom_xpos[moving], model.geom_rbound[moving]
    return float(np.max(np.hypot(c[:, 0], c[:, 1]) + rb)), float(np.max(c[:, 2] + rb))


def robots_box(proj: Projector, rows: list[np.ndarray], width: int, height: int,
                reach: tuple[float, float]) -> tuple[int, int, int, int]:
    """Pixel box (u0, v0, u1, v1) holding every robot drawn at these :class:`Track` rows (``reach`` from
    :func:`robot_reach`; a tilted robot stays within it: the height doubles as a margin)."""
    i = TRACK_COLUMNS.index
    rr, hh = reach
    c = np.array([[dx, dy, z] for dx in (-rr, rr) for dy in (-rr, rr) for z in (-0.5 * hh, 1.5 * hh)])
    pts = np.vstack([c + [row[i("x_B")], row[i("y_B")], 0.0] for row in rows])
    uv = proj(pts)
    u0, v0 = np.floor(uv.min(0)).astype(int) - 2
    u1, v1 = np.ceil(uv.max(0)).astype(int) + 2
    return max(u0, 0), max(v0, 0), min(max(u1, 0), width), min(max(v1, 0), height)


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


#: a ghost whose silhouette points (:func:`_silhouette_points`) all lie within this many pixels of the
#: robot's is drawn from the robot's own silhouette (no render): its outline would differ by under a pixel
COINCIDENT_PX = 0.75


def _geom_corners(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector) -> np.ndarray:
    """(8 n_geoms, 2) pixels of the corners of each visible robot geom's bounding box (MuJoCo's geom_aabb,
    in the geom's frame) at ``data``'s pose."""
    pts = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or model.geom_group[g] > 2:
            continue
        c, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = data.geom_xmat[g].reshape(3, 3)
        pts.append(data.geom_xpos[g] + (c + _CORNERS * half) @ R.T)
    return proj(np.vstack(pts))


def _silhouette_points(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector) -> np.ndarray:
    """Pixels that fix the robot's silhouette at ``data``'s pose: each cylinder's (wheel's, rotor's) centre
    and the ends of its axis (a spinning cylinder looks the same), every other geom's box corners."""
    pts = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or model.geom_group[g] > 2:
            continue
        R = data.geom_xmat[g].reshape(3, 3)
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
            ax = R[:, 2] * model.geom_size[g, 1]
            pts.append(data.geom_xpos[g] + np.array([0 * ax, ax, -ax]))
        else:
            c, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            pts.append(data.geom_xpos[g] + (c + _CORNERS * half) @ R.T)
    return proj(np.vstack(pts))


def geoms_box(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector, width: int, height: int,
              pad: int = 3) -> tuple[int, int, int, int]:
    """Pixel box (u0, v0, u1, v1) holding the robot's visible geoms at ``data``'s pose (the corners of
    :func:`_geom_corners`), padded by ``pad``."""
    uv = _geom_corners(model, data, proj)
    u0, v0 = np.floor(uv.min(0)).astype(int) - pad
    u1, v1 = np.ceil(uv.max(0)).astype(int) + pad
    return max(u0, 0), max(v0, 0), min(max(u1, 0), width), min(max(v1, 0), height)


def _thin(xy: np.ndarray, t: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points of a path at least ``step`` [m] apart along it (and the last); their times and arc length
    (a NaN point, a contact point while it is lifted, adds no length)."""
    s = np.r_[0.0, np.cumsum(np.nan_to_num(np.hypot(*np.diff(xy, axis=0).T)))]
    keep = np.r_[True, np.diff(np.floor(s / step)) > 0]
    keep[-1] = True
    return xy[keep], t[keep], s[keep]


@dataclass(frozen=True)
class _Trail:
    """A trail ready to draw: thinned floor points, their times [s], and which dash each lies in (-1: a gap)."""

    xyz: np.ndarray
    t: np.ndarray
    dash: np.ndarray
    width: int
    colour: tuple

    @classmethod
    def of(cls, actor: Actor, point: str) -> "_Trail":
        tr = actor.track
        xy, t, s = _thin(tr.xy(point), tr.col("t"), TRAIL_STEP)
        if actor.dash is None:
            dash = np.zeros(len(t), int)
        else:
            on, off = actor.dash
            k = np.floor((s + actor.phase) / (on + off))
            dash = np.where((s + actor.phase) - k * (on + off) < on, k, -1).astype(int)
        # no trace while a wheel or the caster is off the floor (MuJoCo's contact point is NaN then): a gap
        gap = ~np.all(np.isfinite(xy), axis=1)
        dash = np.where(gap, -2 - np.cumsum(gap), dash)
        w = actor.caster_px if point == "K" else actor.trail_px
        return cls(np.column_stack([xy, np.full(len(t), 0.0)]), t, dash,
                   w, tuple(int(round(255 * c)) for c in actor.rgba[:3]))

    def polylines(self, proj: Projector, t: float, head: np.ndarray, width: int, height: int) -> list[np.ndarray]:
        """The (m, 2) pixel polylines of the part drawn up to time ``t`` [s] (ending at ``head``, the point
        now), in the frame of ``proj``: one per dash, only those in front of the camera and in the frame."""
        n = int(np.searchsorted(self.t, t, side="right"))
        if n == 0:
            return []
        pts = np.vstack([self.xyz[:n], [head[0], head[1], 0.0]])
        dash = np.r_[self.dash[:n], self.dash[n - 1] if np.all(np.isfinite(head)) else -1]
        z = (pts - proj.pos) @ proj.forward
        uv = proj(pts)
        m = self.width
        inside = (uv[:, 0] > -m) & (uv[:, 0] < width + m) & (uv[:, 1] > -m) & (uv[:, 1] < height + m)
        ok = (z > proj.near) & (dash >= 0) & np.isfinite(z)
        # a point just outside keeps the segment into the frame: a run is kept where a point or its
        # neighbour is inside
        near = inside | np.r_[inside[1:], False] | np.r_[False, inside[:-1]]
        lab = np.where(ok & near, dash, -1)
        # a polyline per run of drawable points within one dash
        cut = np.r_[0, np.flatnonzero(lab[1:] != lab[:-1]) + 1, len(lab)]
        return [uv[a:b] for a, b in zip(cut[:-1].tolist(), cut[1:].tolist()) if b - a > 1 and lab[a] >= 0]


def _part_colours(model: mujoco.MjModel) -> dict[int, tuple]:
    """The solid robot's colour of every robot geom (by id): the legend's blue, wheels and caster shaded."""
    out = {}
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        part = next((k for k in ROBOT_PARTS if k in name), None)
        out[g] = ROBOT_PARTS[part] if part else MUJOCO_COLOUR[:3]
    return out


def _tint_solid(scene: mujoco.MjvScene, colours: dict[int, tuple]) -> None:
    for i in range(scene.ngeom):
        g = scene.geoms[i]
        if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in colours:
            g.rgba[:] = (*colours[g.objid], 1.0)
            g.emission = ROBOT_EMISSION


def _segment(scene: mujoco.MjvScene, on: bool) -> None:
    scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = on
    scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = on


#: ghosts are rendered (segmentation) at 1/GHOST_SHRINK of the frame's resolution: their outline is a few
#: pixels wide anyway, and the render and read-back cost falls by GHOST_SHRINK^2
GHOST_SHRINK = 2


def _ghost_masks(seg: np.ndarray, halo_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(outline, silhouette) masks at the frame's resolution from a ghost's segmentation render (MuJoCo's
    id colours) at 1/GHOST_SHRINK of it (:func:`_outline`)."""
    return _outline(seg.astype(np.int32) @ np.array([1, 256, 65536], np.int32), halo_px, GHOST_SHRINK)


def _outline(ids: np.ndarray, halo_px: int, shrink: int) -> tuple[np.ndarray, np.ndarray]:
    """(outline, silhouette) masks ``shrink`` x the size of ``ids`` (a segmentation image: 0 the background,
    else a geom's id): the outline grows ``halo_px`` [output pixels] outwards from the silhouette, plus the
    edges between the ghost's parts."""
    sil = ids > 0
    part_edge = sil & ((ids != np.roll(ids, 1, 0)) | (ids != np.roll(ids, 1, 1)))
    grown = sil.copy()
    for _ in range(max(1, round(halo_px / shrink))):
        g = grown.copy()
        g[1:] |= grown[:-1]
        g[:-1] |= grown[1:]
        g[:, 1:] |= grown[:, :-1]
        g[:, :-1] |= grown[:, 1:]
        grown = g
    ring = (grown & ~sil) | part_edge
    if shrink == 1:
        return ring, sil
    up = lambda m: np.repeat(np.repeat(m, shrink, 0), shrink, 1)   # noqa: E731
    return up(ring), up(sil)


def _paint_ghost(img: np.ndarray, robot: np.ndarray, ring: np.ndarray, sil: np.ndarray, rgba) -> None:
    """In place on ``img`` (a frame's box): a ghost's silhouette ``sil`` as a :data:`GHOST_FILL` fill and its
    outline ``ring`` in its colour, both only off the solid robot's pixels ``robot``."""
    free = ~robot
    c = np.array([int(round(255 * x)) for x in rgba[:3]], np.float32)
    fill = sil & free & ~ring
    img[fill] = (img[fill] * (1 - GHOST_FILL) + c * GHOST_FILL).astype(np.uint8)
    img[ring & free] = c.astype(np.uint8)


_RING = np.linspace(0, 2 * math.pi, 12, endpoint=False)


def _shadow(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector) -> list[list[float]]:
    """Polygons (frame pixels) of the robot's visible geoms' footprints on the floor, straight below them:
    a lifted wheel or caster rises off its shadow. A box or cylinder casts the rectangle of its two most
    horizontal axes, a sphere a circle."""
    polys = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or model.geom_group[g] > 2:
            continue
        c, R = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        s, t = model.geom_size[g], model.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            polys.append(c[:2] + s[0] * np.column_stack([np.cos(_RING), np.sin(_RING)]))
        else:
            half = np.array([s[0], s[0], s[1]]) if t == mujoco.mjtGeom.mjGEOM_CYLINDER else np.asarray(s[:3])
            k = np.argsort(np.abs(R[2]))[:2]                  # the local axes closest to the floor's plane
            a1, a2 = R[:2, k[0]] * half[k[0]], R[:2, k[1]] * half[k[1]]
            polys.append(c[:2] + np.array([a1 + a2, a1 - a2, -a1 - a2, -a1 + a2]))
    pts = np.vstack(polys)
    uv = proj(np.column_stack([pts, np.zeros(len(pts))]))
    out, k = [], 0
    for poly in polys:
        out.append(uv[k:k + len(poly)].ravel().tolist())
        k += len(poly)
    return out


def _floor_box(proj: Projector, width: int, height: int, around: np.ndarray, limit: float) -> np.ndarray:
    """(2, 2) [[x0, y0], [x1, y1]] world bounds of the floor a frame shows (its corners' rays meet z = 0),
    clamped to ``limit`` [m] around ``around``."""
    half_h = 0.5 * (proj.top - proj.bottom)
    half_w = half_h * width / height
    pts = []
    for su in (-1, 1):
        for sv in (-1, 1):
            ray = proj.forward * proj.near + proj.right * (proj.center + su * half_w) + proj.up * (
                proj.bottom + half_h + sv * half_h)
            if ray[2] < -1e-9:
                pts.append((proj.pos + ray * (-proj.pos[2] / ray[2]))[:2])
            else:
                pts.append(around + sv * limit)
    pts = np.clip(np.array(pts), around - limit, around + limit)
    return np.array([pts.min(0), pts.max(0)])


def _grid(pen, proj: Projector, box: np.ndarray) -> None:
    """The floor's grid lines every :data:`GRID_M` within ``box`` (world bounds), in one projection."""
    x0, y0 = np.floor(box[0] / GRID_M) * GRID_M
    x1, y1 = np.ceil(box[1] / GRID_M) * GRID_M
    xs = np.arange(x0, x1 + GRID_M / 2, GRID_M)
    ys = np.arange(y0, y1 + GRID_M / 2, GRID_M)
    ends = np.vstack([np.column_stack([np.repeat(xs, 2), np.tile([y0, y1], len(xs))]),
                      np.column_stack([np.tile([x0, x1], len(ys)), np.repeat(ys, 2)])])
    uv = proj(np.column_stack([ends, np.zeros(len(ends))])).reshape(-1, 4)
    for line in uv.tolist():
        pen.line(line, fill=GRID_RGB, width=1)


class _Inset:
    """The overview: every actor's path of B from above (the whole MuJoCo path faint, each actor's
    travelled part in its colour and style), the robots now, and the floor the main view shows."""

    def __init__(self, box: Box, actors: list[Actor], font_px: int, ss: int = SUPERSAMPLE):

        self.box, self.ss = box, ss
        w, h = box.u1 - box.u0, box.v1 - box.v0
        pts = np.vstack([a.track.xy(k) for a in actors for k in "BLPK"])
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
        span = max(float(np.max(hi - lo)), 0.2) * 1.15
        self.scale = min(w, h - font_px * 2) / span            # inset pixels a metre
        self.centre = 0.5 * (lo + hi)
        self.w, self.h, self.top = w, h, font_px * 2
        self.paths = [(a, a.track.xy("B"), a.track.col("t")) for a in actors]
        base = Image.new("RGB", (w * ss, h * ss), (255, 255, 255))
        pen = ImageDraw.Draw(base)
        pen.rectangle([0, 0, w * ss - 1, h * ss - 1], outline=(60, 60, 60), width=ss)
        font = _font(font_px * ss)
        pen.text((ss * font_px // 2, ss * font_px // 3), "overview: the whole path of B", fill=(0, 0, 0), font=font)
        mj = self.paths[0][1]
        pen.line(self.uv(mj).ravel().tolist(), fill=(190, 200, 235), width=ss)
        bar = nice_length(0.3 * w / self.scale)
        y = (h - font_px // 2 - 4) * ss
        x = font_px // 2 * ss
        pen.rectangle([x, y, x + bar * self.scale * ss, y + 2 * ss], fill=(0, 0, 0))
        pen.text((x, y - ss * 2), _fmt_m(bar), fill=(0, 0, 0), font=_font(int(font_px * 0.8) * ss), anchor="lb")
        # drawn supersampled once; each frame's marks go onto the 1 x copy (a small map: 2 ms less a frame)
        self.base = base.reduce(ss)
        self.ss = 1

    def uv(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) world [m] -> inset canvas pixels (north up)."""
        u = (xy[:, 0] - self.centre[0]) * self.scale + 0.5 * self.w
        v = (self.top + 0.5 * (self.h - self.top)) - (xy[:, 1] - self.centre[1]) * self.scale
        return np.column_stack([u, v]) * self.ss

    def draw(self, t: float, rows: list[np.ndarray], view: np.ndarray) -> np.ndarray:

        im = self.base.copy()
        pen = ImageDraw.Draw(im)
        ss = self.ss
        x0, y0 = view[0]
        x1, y1 = view[1]
        quad = self.uv(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]))
        pen.line(quad.ravel().tolist(), fill=(120, 120, 120), width=ss)
        iB = TRACK_COLUMNS.index("x_B")
        for k, ((a, xy, ts), row) in enumerate(zip(self.paths, rows)):
            n = int(np.searchsorted(ts, t, side="right"))
            pts = np.vstack([xy[:n], row[iB:iB + 2]])
            c = tuple(int(round(255 * x)) for x in a.rgba[:3])
            if len(pts) > 1:
                pen.line(self.uv(pts).ravel().tolist(), fill=c, width=max(1, 3 - k) * ss)
            u, v = self.uv(row[None, iB:iB + 2])[0]
            rad = (4 if not a.ghost else 3) * ss
            if a.ghost:
                pen.ellipse([u - rad, v - rad, u + rad, v + rad], outline=c, width=ss)
            else:
                pen.ellipse([u - rad, v - rad, u + rad, v + rad], fill=c)
        return np.asarray(im)


class _Legend:
    """The legend: per actor a sample of its trail (its colour, width and dashes) and its label, drawn
    once; per frame only each ghost's distance from the robot (:meth:`draw`)."""

    def __init__(self, box: Box, actors: list[Actor], font_px: int, ss: int = SUPERSAMPLE):

        w, h = box.u1 - box.u0, box.v1 - box.v0
        im = Image.new("RGB", (w * ss, h * ss), (255, 255, 255))
        pen = ImageDraw.Draw(im)
        pen.rectangle([0, 0, w * ss - 1, h * ss - 1], outline=(60, 60, 60), width=ss)
        font = _font(font_px * ss)
        pad = font_px // 2
        sw = 3 * font_px
        self.rows = []
        for i, a in enumerate(actors):
            y = pad + i * (font_px + pad) + font_px // 2
            c = tuple(int(round(255 * x)) for x in a.rgba[:3])
            x0, x1 = pad * ss, (pad + sw) * ss
            on, off = a.dash if a.dash is not None else (1.0, 0.0)
            k = sw * ss / 2.5 / (on + off)            # two and a half dash periods in the swatch
            x = x0
            while x < x1:
                pen.line([x, y * ss, min(x + on * k, x1), y * ss], fill=c, width=a.trail_px * ss)
                x += (on + off) * k
            pen.text(((2 * pad + sw) * ss, y * ss), a.label, fill=(0, 0, 0), font=font, anchor="lm")
            self.rows.append(y)
        self.x = 3 * pad + sw + max(int(_font(font_px).getlength(a.label)) for a in actors)
        self.base = im.reduce(ss)
        self.font = _font(font_px)

    def draw(self, readouts: list[str | None]) -> np.ndarray:

        im = self.base.copy()
        pen = ImageDraw.Draw(im)
        for y, text in zip(self.rows, readouts):
            if text:
                pen.text((self.x, y), text, fill=(0, 0, 0), font=self.font, anchor="lm")
        return np.asarray(im)


def _fmt_off(d: float) -> str:
    return f"{d * 1000:.2f} mm" if d < 0.01 else f"{d * 100:.1f} cm" if d < 1 else f"{d:.2f} m"


def video(model: mujoco.MjModel, actors: list[Actor], path: str | Path, t_end: float, r: float, *,
          fps: int = VIDEO_FPS, size: tuple[int, int] = VIDEO_SIZE, seconds: tuple[float, float] = VIDEO_SECONDS,
          settings: RenderSettings = FAST, title: str | None = None, elevation: float = CHASE_ELEVATION,
          crf: int = 27, preset: str = "veryfast") -> VideoInfo:
    """Render the actors over [0, t_end] into an H.264 MP4 (yuv420p, +faststart: plays in browsers; crf 27:
    a moving camera makes every frame new, and the flat colours stay clean at 0.52 x the bytes of crf 23).

    The camera follows the first actor that is not a ghost (the solid robot, drawn in its legend colour)
    at a distance where the robot spans about a third of the frame height (:data:`CHASE_FILL`). Per
    frame: the floor, its 5 cm grid, the robots' shadows and every trail are drawn by Pillow at
    :data:`SUPERSAMPLE` x the frame size and box-filtered down (anti-aliased); ghost trails are dashed
    along the path, out of step, so coincident paths show every colour. MuJoCo renders only the robots'
    pixel boxes (:class:`Offscreen`) with the floor hidden: the solid robot lit, each ghost as a
    segmentation image whose silhouette becomes a translucent fill and an outline, both drawn only where
    the solid robot is not. An inset shows the whole path from above; the legend gives each ghost's
    distance from the robot's B. The file is written next to ``path`` and renamed when complete.

    Args:
        r: wheel radius [m] (the height of B).
        seconds: (min, max) video duration [s]; simulated time is compressed or stretched to fit.
        elevation: the camera's angle below the horizon [deg] (negative).
    """

    t0 = time.perf_counter()
    path = Path(path)
    width, height = size
    if width % 16 or height % 16:
        raise ValueError(f"video: size is {size}; width and height must be multiples of 16 (H.264 macroblocks)")
    if not -89.0 <= elevation <= -5.0:
        raise ValueError(f"video: elevation is {elevation}; allowed -89..-5 degrees (looking down)")
    ft = video_frames(t_end, fps, seconds)
    n = len(ft)
    rows = [a.track.at(ft) for a in actors]
    solid = next((i for i, a in enumerate(actors) if not a.ghost), 0)
    order = [solid] + [i for i in range(len(actors)) if i != solid]
    ensure_framebuffer(model, width, height)
    settings.apply_model(model)
    opt = mujoco.MjvOption()
    opt.geomgroup[0] = 0                    # no floor: it is drawn, with the trails on it
    datas = [mujoco.MjData(model) for _ in actors]
    reach = robot_reach(model, r)
    dist = chase_distance(reach[0], model.vis.global_.fovy)
    colours = _part_colours(model)
    trails = [[_Trail.of(actors[i], k) for k in TRAILS] for i in order]
    layout = video_layout(width, height)
    fs = _video_font_px(height)
    inset = _Inset(layout["inset"], [actors[i] for i in order], fs)
    legend = _Legend(layout["legend"], [actors[i] for i in order], fs)
    speed = t_end / (n / fps)
    ss = SUPERSAMPLE
    iB = TRACK_COLUMNS.index("x_B")
    lookat_z = 0.6 * reach[1]
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.stem + ".part" + path.suffix)
    writer = imageio_ffmpeg.write_frames(
        str(part), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        macro_block_size=16, ffmpeg_log_level="error", quality=None,
        output_params=["-preset", preset, "-crf", str(crf), "-movflags", "+faststart"])
    writer.send(None)
    projs, robot_px = [], np.zeros(n, int)
    ok = False
    try:
        with Offscreen(model, width, height, max_geom=200) as rnd:
            robot = np.zeros((height, width), bool)
            rb = (0, 0, 0, 0)
            for j in range(n):
                for dd, rw in zip(datas, rows):
                    dd.qpos[:] = qpos_from_row(model, rw[j], r)
                    mujoco.mj_forward(model, dd)
                cam = chase_camera(np.r_[rows[solid][j, iB:iB + 2], lookat_z], dist, elevation)
                rnd.update(datas[solid], opt, cam, settings)
                proj = projector(rnd.scene, width, height)
                projs.append(proj)
                # the floor, its grid and the robot's shadow; then the trails, supersampled within their
                # pixel box only and box-filtered down (anti-aliased)
                canvas = Image.new("RGB", (width, height), FLOOR_RGB)
                pen = ImageDraw.Draw(canvas)
                view = _floor_box(proj, width, height, rows[solid][j, iB:iB + 2], 2.0)
                _grid(pen, proj, view)
                for poly in _shadow(model, datas[solid], proj):
                    pen.polygon(poly, fill=SHADOW_RGB)
                lines = []
                for i, tl in zip(order, trails):
                    for k, trail in zip(TRAILS, tl):
                        ik = TRACK_COLUMNS.index(f"x_{k}")
                        lines += [(uv, trail) for uv in trail.polylines(proj, ft[j], rows[i][j, ik:ik + 2],
                                                                        width, height)]
                if lines:
                    allp = np.vstack([uv for uv, _ in lines])
                    wmax = max(t.width for _, t in lines) + 2
                    pu0, pv0 = np.maximum(np.floor(allp.min(0)).astype(int) - wmax, 0)
                    pu1, pv1 = np.ceil(allp.max(0)).astype(int) + wmax
                    pu1, pv1 = min(pu1, width), min(pv1, height)
                    if pu1 > pu0 and pv1 > pv0:
                        patch = canvas.crop((pu0, pv0, pu1, pv1))
                        patch = patch.resize((patch.width * ss, patch.height * ss), Image.NEAREST)
                        ppen = ImageDraw.Draw(patch)
                        off = np.array([pu0, pv0])
                        for uv, t in lines:
                            ppen.line(((uv - off) * ss).ravel().tolist(), fill=t.colour, width=t.width * ss)
                        canvas.paste(patch.reduce(ss), (pu0, pv0))
                frame = np.array(canvas)
                # the solid robot, lit, over the trails
                robot[rb[1]:rb[3], rb[0]:rb[2]] = False
                rb = u0, v0, u1, v1 = geoms_box(model, datas[solid], proj, width, height)
                if u1 > u0 and v1 > v0:
                    _tint_solid(rnd.scene, colours)
                    sub = rnd.render_box(u0, v0, u1, v1)
                    m = sub[..., 2] > BACKGROUND_LEVEL          # blue leads on every face of the robot
                    robot[v0:v1, u0:u1] = m
                    frame[v0:v1, u0:u1][m] = sub[m]
                    robot_px[j] = int(np.count_nonzero(m))
                # each ghost: its silhouette (a segmentation render) as a fill and an outline around it,
                # never over the solid robot
                solid_uv = _silhouette_points(model, datas[solid], proj)
                for i in order[1:]:
                    a = actors[i]
                    if np.max(np.abs(_silhouette_points(model, datas[i], proj) - solid_uv)) < COINCIDENT_PX:
                        # where the ghost is the robot to within COINCIDENT_PX, its silhouette is the robot's:
                        # its outline grows from the robot's pixels, without a render
                        h0 = a.halo_px + 2
                        gu0, gv0 = max(rb[0] - h0, 0), max(rb[1] - h0, 0)
                        gu1, gv1 = min(rb[2] + h0, width), min(rb[3] + h0, height)
                        ring, sil = _outline(robot[gv0:gv1, gu0:gu1].astype(np.int32), a.halo_px, 1)
                    else:
                        gu0, gv0, gu1, gv1 = geoms_box(model, datas[i], proj, width, height, pad=3 + a.halo_px)
                        # a whole number of GHOST_SHRINK-pixel cells
                        gu1 = gu0 + (gu1 - gu0) // GHOST_SHRINK * GHOST_SHRINK
                        gv1 = gv0 + (gv1 - gv0) // GHOST_SHRINK * GHOST_SHRINK
                        if not (gu1 > gu0 and gv1 > gv0):
                            continue
                        rnd.update(datas[i], opt, cam, settings)
                        _segment(rnd.scene, True)
                        seg = rnd.render_box(gu0, gv0, gu1, gv1, shrink=GHOST_SHRINK)
                        _segment(rnd.scene, False)
                        ring, sil = _ghost_masks(seg, a.halo_px)
                    _paint_ghost(frame[gv0:gv1, gu0:gu1], robot[gv0:gv1, gu0:gu1], ring, sil, a.rgba)
                # the overlays
                lb, tb, ib = layout["legend"], layout["title"], layout["inset"]
                # the error, magnified: each ghost's B from the robot's, in numbers
                offs = [None if not actors[i].ghost else
                        "B " + _fmt_off(float(np.hypot(*(rows[i][j, iB:iB + 2] - rows[solid][j, iB:iB + 2]))))
                        + " off" for i in order]
                frame[lb.v0:lb.v1, lb.u0:lb.u1] = legend.draw(offs)
                clock = f"t = {ft[j]:6.2f} s   (x{speed:.2g} real time)"
                frame[tb.v0:tb.v1, tb.u0:tb.u1] = text_patch([title, clock] if title else [clock], fs,
                                                             width=tb.u1 - tb.u0)[:tb.v1 - tb.v0]
                frame[ib.v0:ib.v1, ib.u0:ib.u1] = inset.draw(ft[j], [rows[i][j] for i in order], view)
                writer.send(frame.tobytes())
        ok = True
    finally:
        writer.close()
        if ok:
            part.replace(path)
        else:
            part.unlink(missing_ok=True)
    overlay = Overlay(tuple(layout.values()))
    return VideoInfo(path, width, height, fps, ft, tuple(projs), overlay, frame, time.perf_counter() - t0,
                     robot_px)


# --- the main job's renders ------------------------------------------------------------------------------

#: labels and colours of the three robots of a comparison
ROBOTS = {"mujoco": ("MuJoCo", MUJOCO_COLOUR), "rigid": ("rigid-body model", RIGID_COLOUR),
          "paper": ("paper's model", PAPER_COLOUR), "drake": ("Drake", DRAKE_COLOUR)}

def video_title(name: str, figure: str = "", what: str | None = None) -> str:
    """A video's title from the experiment's own name and what it redraws, e.g. ``fig9: Fig. 9, Table IV
    inputs`` (the figure's parentheses become a comma: no nesting in a title), then ``what`` after a dash."""
    fig = figure.replace(" (", ", ").replace(")", "") if figure else ""
    return name + (f": {fig}" if fig else "") + (f" - {what}" if what else "")


@dataclass(frozen=True)
class RenderJob:
    """One experiment's renders (sent to a worker process: plain data only).

    Attributes:
        name: experiment name (a scenario fig8..fig10 or a case A..D).
        out: its output folder; files are ``NAME_topdown.png`` and with ``video``
            ``NAME_chase.mp4`` and its last frame ``NAME_chase.png``.
        tracks: model name ("mujoco", "rigid", "paper") -> :class:`Track`.
        params, dt, integrator, physics: what the MuJoCo model is built from.
        video_size: (width, height) of the video [pixels].
    """

    name: str
    out: Path
    tracks: dict
    params: object
    dt: float
    integrator: str
    t_end: float
    video: bool = True
    video_seconds: tuple[float, float] = VIDEO_SECONDS
    still_size: int = 640
    settings: RenderSettings = FAST
    title: str | None = None
    physics: str = "paper"
    video_size: tuple[int, int] = VIDEO_SIZE
    still: bool = True


@dataclass(frozen=True)
class RenderResult:
    """What a render job made: ``images``, ``files``, the worker's busy time [s] (simulations it ran for the
    job included), video ``frames``, the ``drawn`` tracks of its video and ``notes`` for the report."""

    images: list
    files: list
    seconds: float
    frames: int = 0
    drawn: tuple = ()
    notes: tuple = ()
    phase: str = "rendering"          # the run-all phase its seconds count in (plots drawn in the worker: plotting)


def _still(model, job: RenderJob) -> Path:
    p = job.params
    mj = job.tracks["mujoco"]
    q0, q1 = qpos_from_row(model, mj.data[0], p.r), qpos_from_row(model, mj.data[-1], p.r)
    # where the models agree their traces coincide: each is drawn narrower than the one below (9, 6, 3 px)
    traces = [(mj.xy(k), MUJOCO_COLOUR, 2.8) for k in "LPK"] + [(mj.xy("T"), COG_TRACE, 1.0)]
    ghosts, legend = [], [(f"{ROBOTS['mujoco'][0]}: wheels L, P and caster K (end solid, start faint)",
                           MUJOCO_COLOUR), ("MuJoCo: centre of gravity T", COG_TRACE)]
    for m in ("rigid", "paper"):
        if m in job.tracks:
            tr = job.tracks[m]
            label, rgba = ROBOTS[m]
            traces += [(tr.xy(k), rgba, {"rigid": 1.9, "paper": 1.0}[m]) for k in "LPK"]
            ghosts.append((qpos_from_row(model, tr.data[-1], p.r), rgba))
            legend.append((f"{label}: L, P, K (outline at the end)", rgba))
    from dataclasses import replace

    # 4 x multisampling: anti-aliased traces (1.6 x the cost of a frame; one still per experiment)
    img, proj = topdown(model, q0, q1, traces, width=job.still_size, height=job.still_size, ghosts=ghosts,
                        settings=replace(job.settings, offsamples=4))
    pts = np.vstack([t[0] for t in traces])
    avoid = proj(np.column_stack([pts, np.zeros(len(pts))]))
    img, _ = annotate(img, proj, legend, scale_bar=True, avoid=avoid, font_px=max(11, job.still_size // 55))
    path = job.out / f"{job.name}_topdown.png"
    _save_png(img, path)
    return path


def _save_png(img: np.ndarray, path: Path) -> None:

    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.stem + ".part.png")
    Image.fromarray(img).save(part)
    part.replace(path)


def comparison_actors(tracks: dict) -> list[Actor]:
    """The actors of a comparison's video: the MuJoCo robot solid with solid trails; the analytic models
    as outlined ghosts whose trails are dashed out of step (rigid 12 mm on, 12 off; paper 8 on, 16 off,
    inside the rigid model's gaps), narrower than the robot's, so where all three paths coincide every
    colour still shows. A ``drake`` track (the same robot in Drake) is a dark grey outlined ghost drawn at
    its own pose, tilt included, dashed 16 on, 8 off (at most three tracks: the legend has three rows)."""
    actors = [Actor(tracks["mujoco"], MUJOCO_COLOUR, "MuJoCo robot (solid): trails of wheels L, P and caster K",
                    ghost=False, trail_px=8, caster_px=6)]
    style = {"rigid": dict(trail_px=5, caster_px=4, dash=(0.012, 0.012), phase=0.0, halo_px=5),
             "paper": dict(trail_px=4, caster_px=3, dash=(0.008, 0.016), phase=0.010, halo_px=2),
             "drake": dict(trail_px=4, caster_px=3, dash=(0.016, 0.008), phase=0.004, halo_px=5)}
    labels = {"drake": "Drake robot, same parts and contact law (dark outline, dashed)"}
    actors += [Actor(tracks[m], ROBOTS[m][1], labels.get(m, f"{ROBOTS[m][0]} (outline, dashed)"), **style[m])
               for m in ("drake", "rigid", "paper") if m in tracks]
    if len(actors) > 3:
        raise ValueError(f"comparison_actors: {len(actors)} tracks ({', '.join(tracks)}); a video's legend has "
                         "three rows")
    return actors


def _build(job: RenderJob):
    from .robot import build_model

    return build_model(job.params, dt=job.dt, integrator=job.integrator, physics=job.physics).model


def render_experiment(job: RenderJob) -> RenderResult:
    """Write the job's still (and video with its poster frame); return the images, files and wall time [s]."""
    t0 = time.perf_counter()
    model = _build(job)
    images, files = ([_still(model, job)] if job.still else []), []
    frames = 0
    if job.video:
        info = video(model, comparison_actors(job.tracks), job.out / f"{job.name}_chase.mp4", job.t_end,
                     job.params.r, settings=job.settings, title=job.title or job.name, seconds=job.video_seconds,
                     size=job.video_size)
        poster = job.out / f"{job.name}_chase.png"
        _save_png(info.poster, poster)
        images.append(poster)
        files.append(info.path)
        frames = len(info.frame_t)
    return RenderResult(images, files, time.perf_counter() - t0, frames, tuple(job.tracks) if job.video else ())


def compare_job(res, name: str, figure: str, out: Path, dt: float, integrator: str, physics: str = "paper",
                video_seconds: tuple[float, float] = VIDEO_SECONDS) -> RenderJob:
    """The :class:`RenderJob` of a :func:`diffbot_mj.compare` result ``res`` (its MuJoCo run and the
    analytic references it has, cut to the run's length): the top-down still and the chase video, titled
    from ``name`` and ``figure`` (``diffbot compare --video``)."""
    p = res.params
    tr = res.trajectory
    tracks = {"mujoco": Track.from_trajectory(tr, p)}
    for m, ref in (res.references or {}).items():
        if m in ("rigid", "paper"):
            tracks[m] = Track.from_trajectory(Trajectory(ref.data[:len(tr.t)], ref.columns, ref.meta), p)
    what = "MuJoCo (solid) vs the analytic models" if len(tracks) > 1 else "MuJoCo"
    if physics == "real":
        what += ", the robot of real parts (--physics real)"
    return RenderJob(name, Path(out), tracks, p, dt, integrator, float(tr.t[-1]), video_seconds=video_seconds,
                     title=video_title(name, figure, what), physics=physics)


#: the reference robot's colour in a closed-loop video (a ghost whose trails all run along B's reference path)
REFERENCE_COLOUR = (0.80, 0.10, 0.70, 1.0)


def reference_track(log: np.ndarray, columns: tuple[str, ...], p) -> Track:
    """A :class:`Track` of a closed-loop controller's reference pose (``log`` time-first, ``columns`` its names):
    every trail point (L, P, K, T) is B, so its trail is the path the controller was asked to follow; no wheel
    spin (a reference has no wheels), flat at the wheel radius."""
    c = {n: i for i, n in enumerate(columns)}
    t, x, y = log[:, c["t"]], log[:, c["x_ref"]], log[:, c["y_ref"]]
    a = np.unwrap(log[:, c["alpha_ref"]])
    z = np.zeros_like(t)
    return Track(np.column_stack([t, x, y, a, x, y, x, y, x, y, x, y, z, z, np.full_like(t, p.r), z, z]))


def closed_loop_job(name: str, out: Path, trajectory: Trajectory, log: np.ndarray, p, dt: float, integrator: str,
                    title: str | None = None, video_seconds: tuple[float, float] = (10.0, 10.0),
                    video_size: tuple[int, int] = VIDEO_SIZE, physics: str = "paper") -> RenderJob:
    """A :class:`RenderJob` of a closed-loop run: the MuJoCo robot and the reference as a ghost (its trail the
    reference path); rendered by :func:`render_closed_loop`."""
    from analytic.closedloop import LOG_COLUMNS

    return RenderJob(name, Path(out), {"mujoco": Track.from_trajectory(trajectory, p),
                                       "reference": reference_track(log, LOG_COLUMNS, p)},
                     p, dt, integrator, float(trajectory.t[-1]), video=True, video_seconds=video_seconds, title=title,
                     video_size=video_size, physics=physics)


def render_closed_loop(job: RenderJob) -> RenderResult:
    """The video of a closed-loop run (``NAME_chase.mp4`` and its last frame): the MuJoCo robot with its
    wheel and caster trails, and the reference ghost drawing the reference path of B (dashed) beneath it."""
    t0 = time.perf_counter()
    model = _build(job)
    actors = [Actor(job.tracks["mujoco"], MUJOCO_COLOUR, "MuJoCo robot (solid): trails of wheels L, P and caster K",
                    ghost=False, trail_px=7, caster_px=4),
              Actor(job.tracks["reference"], REFERENCE_COLOUR, "reference pose (outline; dashed: B's path asked for)",
                    trail_px=4, caster_px=4, dash=(0.012, 0.012), halo_px=4)]
    info = video(model, actors, job.out / f"{job.name}_chase.mp4", job.t_end, job.params.r, settings=job.settings,
                 title=job.title or job.name, seconds=job.video_seconds, size=job.video_size)
    poster = job.out / f"{job.name}_chase.png"
    _save_png(info.poster, poster)
    return RenderResult([poster], [info.path], time.perf_counter() - t0, len(info.frame_t))


def _worker_init(parent: int | None = None) -> None:
    import ctypes
    import os
    import signal

    # the parent owns the signals (it ends this worker); a terminal's Ctrl-C reaches the whole group
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a parent that is killed (SIGKILL: it cannot end its workers) takes this worker with it at once,
    # instead of leaving it to render on and fail on the closed pipe (PR_SET_PDEATHSIG, Linux)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if parent is not None and os.getppid() != parent:
        os._exit(1)                      # the parent died before the line above took effect


class RenderPool:
    """Renders in worker processes ('spawn': MuJoCo's and OSMesa's contexts do not survive a fork)
    while the caller goes on; ``with RenderPool() as pool: fut = pool.submit(job) ... fut.get()``.

    Leaving the block normally waits for every job; leaving it by an exception
    (an error, an interrupt) ends the workers at once.
    """

    def __init__(self, workers: int = 1):
        import multiprocessing

        if workers < 1:
            raise ValueError(f"RenderPool: workers is {workers}; must be >= 1")
        import os

        self._pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_init,
                                                               initargs=(os.getpid(),))

    def submit(self, job: RenderJob):
        """Queue a job; returns an AsyncResult whose ``get()`` is its :class:`RenderResult`."""
        return self._pool.apply_async(render_experiment, (job,))

    def call(self, fn, *args):
        """Queue ``fn(*args)`` (a module-level function returning a :class:`RenderResult`: the worker imports
        it by name); an AsyncResult like :meth:`submit`."""
        return self._pool.apply_async(fn, args)

    def submit_closed_loop(self, job: RenderJob):
        """Queue a closed-loop video (:func:`render_closed_loop`); an AsyncResult like :meth:`submit`."""
        return self._pool.apply_async(render_closed_loop, (job,))

    def __enter__(self) -> "RenderPool":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self._pool.close()
        else:
            self._pool.terminate()
        self._pool.join()
