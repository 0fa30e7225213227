"""Offscreen renders with MuJoCo's own renderer (OSMesa on a machine without a display).

* :func:`topdown` — an orthographic top view like the paper's trajectory figures:
  the MuJoCo robot at its final pose (solid) and start pose (translucent), the
  analytic models as tinted ghosts at their final poses, and every trace;
  :func:`annotate` adds a scale bar, a legend and a clock (Pillow).
* :func:`video` — an H.264 MP4 (the ffmpeg bundled by ``imageio-ffmpeg``) of
  several :class:`Actor` s at once: the MuJoCo robot solid, the analytic models
  as ghosts, each with growing trails of both wheels and the caster.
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

import mujoco
import numpy as np

from analytic import Trajectory


__all__ = ["MUJOCO_TRACE", "COG_TRACE", "ANALYTIC_TRACE", "MUJOCO_COLOUR", "RIGID_COLOUR", "PAPER_COLOUR",
           "GHOST_SCALE", "VIDEO_SIZE", "VIDEO_FPS", "VIDEO_SECONDS", "RenderSettings", "MUJOCO_DEFAULTS", "FAST",
           "Projector", "projector", "wheel_angles", "TRACK_COLUMNS", "Track", "qpos_from_row",
           "light_gain", "add_robot", "ensure_framebuffer", "topdown", "nice_length", "Box", "Overlay", "annotate",
           "text_patch", "Actor", "TRAILS", "video_camera", "VideoInfo", "video_frames", "FLOOR_NOISE", "Offscreen",
           "robot_reach", "robots_box", "video", "ROBOTS", "RenderJob", "RenderResult",
           "render_experiment", "RenderPool", "REFERENCE_COLOUR", "reference_track", "closed_loop_job",
           "render_closed_loop"]


MUJOCO_TRACE = (0.10, 0.10, 0.45, 1.0)
COG_TRACE = (0.85, 0.05, 0.05, 1.0)
ANALYTIC_TRACE = (1.0, 0.55, 0.0, 1.0)
#: colours of the robots in videos and stills (saturated: a channel leads the
#: others by > 100/255, so H.264's 4:2:0 chroma keeps them apart)
MUJOCO_COLOUR = (0.10, 0.30, 1.0, 1.0)
RIGID_COLOUR = ANALYTIC_TRACE
PAPER_COLOUR = (0.05, 0.80, 0.15, 1.0)

#: size of a ghost robot's geoms relative to the robot's
GHOST_SCALE = 1.04
#: video defaults: 1280x720 at 30 frames per second
VIDEO_SIZE = (1280, 720)
VIDEO_FPS = 30
#: a video lasts the simulated time, clamped to this range [s] of video time
VIDEO_SECONDS = (10.0, 20.0)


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


def _qpos(model: mujoco.MjModel, x: float, y: float, alpha: float, r: float, spins=None) -> np.ndarray:
    q = model.qpos0.copy()
    q[0:3] = [x, y, r]
    q[3:7] = [math.cos(alpha / 2), 0, 0, math.sin(alpha / 2)]
    if spins is not None:
        for side, col in (("left", 0), ("right", 1)):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_wheel_joint")
            if j >= 0:
                q[model.jnt_qposadr[j]] = spins[col]
    return q


#: columns of a :class:`Track`
TRACK_COLUMNS = ("t", "x_B", "y_B", "alpha", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K", "x_T", "y_T",
                 "spin_L", "spin_P")


@dataclass(frozen=True)
class Track:
    """A run's planar motion, all a render needs (small enough to send to a worker process).

    Attributes:
        data: (n_steps, len(TRACK_COLUMNS)) time [s], pose of B [m, m, rad], wheel
            contacts L, P, caster K and CoG T [m], wheel spin angles [rad].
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
        cols = [tr.t, tr["x_B"], tr["y_B"], a, tr["x_L"], tr["y_L"], tr["x_P"], tr["y_P"], tr["x_K"], tr["y_K"],
                tr["x_B"] + p.l_T * np.cos(a), tr["y_B"] + p.l_T * np.sin(a), spins[:, 0], spins[:, 1]]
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
    """qpos drawing a :class:`Track` row (B pose and wheel spins); ``r`` the wheel radius [m]."""
    i = TRACK_COLUMNS.index
    return _qpos(model, row[i("x_B")], row[i("y_B")], row[i("alpha")], r, (row[i("spin_L")], row[i("spin_P")]))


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


def topdown(model: mujoco.MjModel, qpos_start: np.ndarray, qpos_final: np.ndarray,
            traces: list[tuple[np.ndarray, tuple]], width: int = 720, height: int = 720,
            margin: float = 0.15, max_segments: int = 400, ghosts: list[tuple[np.ndarray, tuple]] = (),
            settings: RenderSettings = FAST) -> tuple[np.ndarray, Projector]:
    """Render the orthographic top view (image x = world +x, image up = world +y, one scale everywhere).

    Args:
        model: the compiled robot scene (its fovy is set to the view's height for the render).
        qpos_start, qpos_final: (nq,) states to draw the robot at (start translucent, final solid).
        traces: list of ((n, 2) xy points [m], rgba); drawn just above the floor.
        ghosts: list of ((nq,) state, rgba): more robots, tinted and translucent.
        margin: empty border around everything drawn, as a fraction of the drawn extent.
    Returns:
        (height, width, 3) uint8 image and its :class:`Projector`.
    """
    allpts = np.vstack([t for t, _ in traces] + [qpos_start[None, :2], qpos_final[None, :2]]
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
    # MuJoCo's orthographic free camera reads global/fovy as the view's height in metres
    model.vis.global_.fovy = span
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
        with mujoco.Renderer(model, height, width, max_geom=20000) as r:
            r.update_scene(ds[0], camera=cam, scene_option=opt)
            settings.apply_scene(r.scene)
            add_robot(model, ds[1], r.scene, alpha=0.35)
            for dd, (_, rgba) in zip(ds[2:], ghosts):
                add_robot(model, dd, r.scene, rgba, alpha=0.45)
            budget = max(200, (r.scene.maxgeom - r.scene.ngeom - 10) // max(len(traces), 1))
            for pts, rgba in traces:
                _add_polyline(r.scene, pts, rgba, radius, z=0.002, budget=min(budget, max_segments), gain=gain)
            img = r.render().copy()
            proj = projector(r.scene, width, height)
    finally:
        model.vis.global_.fovy = fovy
    return img, proj


def _font(size: int):
    from PIL import ImageFont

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
    from PIL import Image, ImageDraw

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
    from PIL import Image, ImageDraw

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
    """One robot in a video: its motion, colour (its trails; its body too when a ghost) and label."""

    track: Track
    rgba: tuple
    label: str
    ghost: bool = True
    trail_px: int = 5          # wheel trail width [pixels]; the caster's is 0.6 x

    def __post_init__(self) -> None:
        if len(self.rgba) != 4 or not all(0 <= c <= 1 for c in self.rgba):
            raise ValueError(f"Actor.rgba is {self.rgba}; expected 4 values in [0, 1]")
        if not 1 <= self.trail_px <= 50:
            raise ValueError(f"Actor.trail_px is {self.trail_px}; allowed 1..50")


#: the trails every actor leaves: both wheel contacts (wide) and the caster (narrow)
TRAILS = (("L", 1.0), ("P", 1.0), ("K", 0.6))


def video_camera(actors: list[Actor], width: int, height: int, fovy_deg: float, elevation: float = -60.0,
                 margin: float = 0.04) -> mujoco.MjvCamera:
    """A fixed perspective camera, looking along +y and down at ``elevation`` [deg], framing every actor's
    whole path (padded by the robot's size) with ``margin`` of the frame to spare on each side."""
    pts = np.vstack([a.track.xy(k) for a in actors for k in "BLPK"])
    lo, hi = pts.min(0) - 0.12, pts.max(0) + 0.12
    box = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, 0.12)])
    centre = np.r_[0.5 * (lo + hi), 0.0]
    az, el = math.radians(90.0), math.radians(elevation)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(fwd, up)
    ty = math.tan(math.radians(fovy_deg) / 2) * (1 - 2 * margin)
    tx = ty * width / height

    def fits(dist: float) -> bool:
        d = box - (centre - dist * fwd)
        z = d @ fwd
        return bool(np.all(z > 0) and np.all(np.abs(d @ right) <= tx * z) and np.all(np.abs(d @ up) <= ty * z))

    lo_d, hi_d = 0.05, 1.0
    while not fits(hi_d):
        hi_d *= 2
    for _ in range(40):
        mid = 0.5 * (lo_d + hi_d)
        lo_d, hi_d = (lo_d, mid) if fits(mid) else (mid, hi_d)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    cam.azimuth, cam.elevation, cam.distance = 90.0, elevation, hi_d
    return cam


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`video` wrote.

    Attributes:
        frame_t: (n_frames,) simulated time [s] shown by each frame.
        projector: the (fixed) camera's world -> pixel map.
        overlay: where the clock/legend boxes are.
        poster: (height, width, 3) uint8 last frame (the whole trails).
    """

    path: Path
    width: int
    height: int
    fps: int
    frame_t: np.ndarray
    projector: Projector
    overlay: Overlay
    poster: np.ndarray = field(repr=False)
    seconds: float = 0.0                 # wall time of rendering and encoding


def video_frames(t_end: float, fps: int = VIDEO_FPS, seconds: tuple[float, float] = VIDEO_SECONDS) -> np.ndarray:
    """Simulated times [s] of a video's frames: the run's length clamped to ``seconds`` of video, evenly."""
    if not t_end > 0:
        raise ValueError(f"video_frames: t_end is {t_end}; must be > 0")
    dur = min(max(t_end, seconds[0]), seconds[1])
    n = int(round(dur * fps))
    return np.linspace(0.0, t_end, n)


#: a pixel of a box render counts as the robot's when a channel differs from the full-frame floor by more
#: than this (measured: the box's sub-frustum rasterises the floor to within 1 level of the full frame's,
#: on 0.006 % of its pixels)
FLOOR_NOISE = 3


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

    def render_box(self, u0: int, v0: int, u1: int, v1: int) -> np.ndarray:
        """(v1 - v0, u1 - u0, 3) uint8 pixels [v0, v1) x [u0, u1) of the full frame (row 0 at the top)."""
        bottom, top, centre = self._frustum
        half_w = 0.5 * (top - bottom) * self.width / self.height
        left = lambda u: centre - half_w + 2 * half_w * u / self.width   # noqa: E731
        down = lambda v: top - (top - bottom) * v / self.height           # noqa: E731
        for c in (self.scene.camera[0], self.scene.camera[1]):
            c.frustum_center = 0.5 * (left(u0) + left(u1))
            c.frustum_width = 0.5 * (left(u1) - left(u0))
            c.frustum_top, c.frustum_bottom = down(v0), down(v1)
        rect = mujoco.MjrRect(0, 0, u1 - u0, v1 - v0)
        mujoco.mjr_render(rect, self.scene, self.con)
        buf = np.empty((v1 - v0, u1 - u0, 3), np.uint8)
        mujoco.mjr_readPixels(buf, None, rect, self.con)
        for c in (self.scene.camera[0], self.scene.camera[1]):
            c.frustum_center, c.frustum_width, c.frustum_top, c.frustum_bottom = centre, 0.0, top, bottom
        return np.flipud(buf)


def _floor_only(model: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Move the robot of ``d`` far outside any view (the floor is infinite and lit the same everywhere)."""
    d.qpos[:] = model.qpos0
    d.qpos[0:2] = 1e4
    mujoco.mj_forward(model, d)


def robot_reach(model: mujoco.MjModel, r: float) -> tuple[float, float]:
    """(reach, height) [m]: the robot's geoms lie within ``reach`` of B in the plane and below ``height``
    (their bounding spheres at qpos0 with B at the wheel radius ``r``, ghosts' 4 % included)."""
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    d.qpos[0:3] = [0.0, 0.0, r]
    mujoco.mj_kinematics(model, d)
    moving = model.geom_bodyid != 0
    c, rb = d.geom_xpos[moving], model.geom_rbound[moving] * GHOST_SCALE
    return float(np.max(np.hypot(c[:, 0], c[:, 1]) + rb)), float(np.max(c[:, 2] + rb))


def robots_box(proj: Projector, rows: list[np.ndarray], width: int, height: int,
                reach: tuple[float, float]) -> tuple[int, int, int, int]:
    """Pixel box (u0, v0, u1, v1) holding every robot drawn at these :class:`Track` rows (``reach`` from
    :func:`robot_reach`)."""
    i = TRACK_COLUMNS.index
    rr, hh = reach
    c = np.array([[dx, dy, z] for dx in (-rr, rr) for dy in (-rr, rr) for z in (0.0, hh)])
    pts = np.vstack([c + [row[i("x_B")], row[i("y_B")], 0.0] for row in rows])
    uv = proj(pts)
    u0, v0 = np.floor(uv.min(0)).astype(int) - 2
    u1, v1 = np.ceil(uv.max(0)).astype(int) + 2
    return max(u0, 0), max(v0, 0), min(max(u1, 0), width), min(max(v1, 0), height)


def video(model: mujoco.MjModel, actors: list[Actor], path: str | Path, t_end: float, r: float, *,
          fps: int = VIDEO_FPS, size: tuple[int, int] = VIDEO_SIZE, seconds: tuple[float, float] = VIDEO_SECONDS,
          settings: RenderSettings = FAST, title: str | None = None,
          crf: int = 20, preset: str = "veryfast") -> VideoInfo:
    """Render the actors over [0, t_end] into an H.264 MP4 (yuv420p, +faststart: plays in browsers).

    The first actor that is not a ghost is drawn with its own materials; ghosts
    are tinted with their colour and translucent. Each actor leaves growing
    trails of its wheel contacts and caster. The camera is fixed, so the floor
    is rendered once; trails are painted onto that floor image (Pillow, in the
    camera's own projection) and every frame takes MuJoCo's pixels where they
    differ from the bare floor (the robots) and the painted floor elsewhere:
    trails pass under the robots at a cost independent of their length (as
    MuJoCo capsules, 1,350 trail segments made a 1280x720 frame 281 ms against
    ~25 ms without). Only the robots' pixel box is rendered per frame
    (:class:`Offscreen`): 0.027 x MuJoCo's default frame in the benchmark,
    against 0.068 x for the whole frame. The file is written next to ``path``
    and renamed when complete.

    Args:
        r: wheel radius [m] (the height of B).
        seconds: (min, max) video duration [s]; simulated time is compressed or stretched to fit.
    """
    import imageio_ffmpeg
    from PIL import Image, ImageDraw

    t0 = time.perf_counter()
    path = Path(path)
    width, height = size
    if width % 16 or height % 16:
        raise ValueError(f"video: size is {size}; width and height must be multiples of 16 (H.264 macroblocks)")
    ft = video_frames(t_end, fps, seconds)
    n = len(ft)
    rows = [a.track.at(ft) for a in actors]
    cam = video_camera(actors, width, height, model.vis.global_.fovy)
    d, opt = _static_scene(model, settings)
    ensure_framebuffer(model, width, height)
    datas = [mujoco.MjData(model) for _ in actors]
    solid = next((i for i, a in enumerate(actors) if not a.ghost), None)
    legend = [(a.label, a.rgba) for a in actors]
    speed = t_end / (n / fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.stem + ".part" + path.suffix)
    writer = imageio_ffmpeg.write_frames(
        str(part), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        macro_block_size=16, ffmpeg_log_level="error", quality=None,
        output_params=["-preset", preset, "-crf", str(crf), "-movflags", "+faststart"])
    writer.send(None)
    ok = False
    try:
        with Offscreen(model, width, height, max_geom=2000) as rnd:
            _floor_only(model, d)
            rnd.update(d, opt, cam, settings)
            floor = rnd.render_box(0, 0, width, height)
            proj = projector(rnd.scene, width, height)
            painted = Image.fromarray(floor)
            pen = ImageDraw.Draw(painted)
            uv = [{k: proj(np.column_stack([rw[:, TRACK_COLUMNS.index(f"x_{k}")],
                                            rw[:, TRACK_COLUMNS.index(f"y_{k}")], np.full(n, 0.002)]))
                   for k, _ in TRAILS} for rw in rows]
            colours = [tuple(int(round(255 * c)) for c in a.rgba[:3]) for a in actors]
            clock = lambda j: f"t = {ft[j]:6.2f} s   (x{speed:.2g} real time)"   # noqa: E731
            fs = max(12, height // 40)
            reach = robot_reach(model, r)
            # the overlay's boxes (legend, clock) are fixed: drawn once, pasted onto each frame
            base, overlay = annotate(floor, None, legend, title=title, clock=clock(n - 1), font_px=fs)
            lb, cb = overlay.boxes
            legend_patch = base[lb.v0:lb.v1, lb.u0:lb.u1].copy()
            for j in range(n):
                for dd, rw in zip(datas, rows):
                    dd.qpos[:] = qpos_from_row(model, rw[j], r)
                    mujoco.mj_forward(model, dd)
                rnd.update(datas[solid] if solid is not None else d, opt, cam, settings)
                for i, (a, dd) in enumerate(zip(actors, datas)):
                    if i != solid:
                        add_robot(model, dd, rnd.scene, a.rgba, alpha=0.3)
                if j > 0:
                    for a, a_uv, c in zip(actors, uv, colours):
                        for k, wscale in TRAILS:
                            seg = a_uv[k][j - 1:j + 1]
                            lw = max(1, int(round(a.trail_px * wscale)))
                            pen.line([tuple(seg[0]), tuple(seg[1])], fill=c, width=lw)
                            # the painted floor's pixels change only around the new segment
                            bu0, bv0 = np.maximum(np.floor(seg.min(0)).astype(int) - lw, 0)
                            bu1, bv1 = np.ceil(seg.max(0)).astype(int) + lw + 1
                            bu1, bv1 = min(bu1, width), min(bv1, height)
                            if bu1 > bu0 and bv1 > bv0:
                                base[bv0:bv1, bu0:bu1] = np.asarray(painted.crop((bu0, bv0, bu1, bv1)))
                # only the robots' box is rendered (the camera is fixed: everything else is the floor),
                # and MuJoCo's pixels are taken where they differ from the bare floor
                frame = base.copy()
                u0, v0, u1, v1 = robots_box(proj, [rw[j] for rw in rows], width, height, reach)
                if u1 > u0 and v1 > v0:
                    sub = rnd.render_box(u0, v0, u1, v1)
                    diff = np.abs(sub.astype(np.int16) - floor[v0:v1, u0:u1])
                    robot = np.max(diff, axis=2, keepdims=True) > FLOOR_NOISE
                    frame[v0:v1, u0:u1] = np.where(robot, sub, frame[v0:v1, u0:u1])
                # the legend and clock stay on top of trails and robots
                frame[lb.v0:lb.v1, lb.u0:lb.u1] = legend_patch
                frame[cb.v0:cb.v1, cb.u0:cb.u1] = text_patch([title, clock(j)] if title else [clock(j)], fs,
                                                             width=cb.u1 - cb.u0)
                writer.send(frame.tobytes())
        ok = True
    finally:
        writer.close()
        if ok:
            part.replace(path)
        else:
            part.unlink(missing_ok=True)
    return VideoInfo(path, width, height, fps, ft, proj, overlay, frame, time.perf_counter() - t0)


# --- the main job's renders ------------------------------------------------------------------------------

#: labels and colours of the three robots of a comparison
ROBOTS = {"mujoco": ("MuJoCo", MUJOCO_COLOUR), "rigid": ("rigid-body model", RIGID_COLOUR),
          "paper": ("paper's model", PAPER_COLOUR)}


@dataclass(frozen=True)
class RenderJob:
    """One experiment's renders (sent to a worker process: plain data only).

    Attributes:
        name: experiment name (a scenario fig8..fig10 or a case A..D).
        out: its output folder; files are ``NAME_topdown.png`` and with ``video``
            ``NAME_chase.mp4`` and its last frame ``NAME_chase.png``.
        tracks: model name ("mujoco", "rigid", "paper") -> :class:`Track`.
        params, dt, integrator: what the MuJoCo model is built from.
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


@dataclass(frozen=True)
class RenderResult:
    images: list
    files: list
    seconds: float
    frames: int = 0


def _still(model, job: RenderJob) -> Path:
    p = job.params
    mj = job.tracks["mujoco"]
    q0, q1 = qpos_from_row(model, mj.data[0], p.r), qpos_from_row(model, mj.data[-1], p.r)
    traces = [(mj.xy(k), MUJOCO_COLOUR) for k in "LPK"] + [(mj.xy("T"), COG_TRACE)]
    ghosts, legend = [], [(f"{ROBOTS['mujoco'][0]}: wheels L, P and caster K (end solid, start faint)",
                           MUJOCO_COLOUR), ("MuJoCo: centre of gravity T", COG_TRACE)]
    for m in ("paper", "rigid"):
        if m in job.tracks:
            tr = job.tracks[m]
            label, rgba = ROBOTS[m]
            traces += [(tr.xy(k), rgba) for k in "LPK"]
            ghosts.append((qpos_from_row(model, tr.data[-1], p.r), rgba))
            legend.append((f"{label}: L, P, K (ghost at the end)", rgba))
    img, proj = topdown(model, q0, q1, traces, width=job.still_size, height=job.still_size, ghosts=ghosts,
                        settings=job.settings)
    avoid = proj(np.column_stack([np.vstack([t for t, _ in traces]), np.zeros(sum(len(t) for t, _ in traces))]))
    img, _ = annotate(img, proj, legend, scale_bar=True, avoid=avoid, font_px=max(11, job.still_size // 55))
    path = job.out / f"{job.name}_topdown.png"
    _save_png(img, path)
    return path


def _save_png(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.stem + ".part.png")
    Image.fromarray(img).save(part)
    part.replace(path)


def render_experiment(job: RenderJob) -> RenderResult:
    """Write the job's still (and video with its poster frame); return the images, files and wall time [s]."""
    from .robot import build_model

    t0 = time.perf_counter()
    model = build_model(job.params, dt=job.dt, integrator=job.integrator).model
    images, files = [_still(model, job)], []
    frames = 0
    if job.video:
        # where the models agree their trails coincide: each is drawn narrower than the one below
        actors = [Actor(job.tracks["mujoco"], MUJOCO_COLOUR, "MuJoCo robot (wheels L, P, caster K)", ghost=False,
                        trail_px=9)]
        actors += [Actor(job.tracks[m], ROBOTS[m][1], f"{ROBOTS[m][0]} (ghost)", trail_px=w)
                   for m, w in (("rigid", 5), ("paper", 2)) if m in job.tracks]
        info = video(model, actors, job.out / f"{job.name}_chase.mp4", job.t_end, job.params.r,
                     settings=job.settings, title=job.title or job.name, seconds=job.video_seconds)
        poster = job.out / f"{job.name}_chase.png"
        _save_png(info.poster, poster)
        images.append(poster)
        files.append(info.path)
        frames = len(info.frame_t)
    return RenderResult(images, files, time.perf_counter() - t0, frames)


#: the reference robot's colour in a closed-loop video (a ghost whose trails all run along B's reference path)
REFERENCE_COLOUR = (0.45, 0.45, 0.45, 1.0)


def reference_track(log: np.ndarray, columns: tuple[str, ...], p) -> Track:
    """A :class:`Track` of a closed-loop controller's reference pose (``log`` time-first, ``columns`` its names):
    every trail point (L, P, K, T) is B, so its trail is the path the controller was asked to follow; no wheel
    spin (a reference has no wheels)."""
    c = {n: i for i, n in enumerate(columns)}
    t, x, y = log[:, c["t"]], log[:, c["x_ref"]], log[:, c["y_ref"]]
    a = np.unwrap(log[:, c["alpha_ref"]])
    z = np.zeros_like(t)
    return Track(np.column_stack([t, x, y, a, x, y, x, y, x, y, x, y, z, z]))


def closed_loop_job(name: str, out: Path, trajectory: Trajectory, log: np.ndarray, p, dt: float, integrator: str,
                    title: str | None = None, video_seconds: tuple[float, float] = (10.0, 10.0)) -> RenderJob:
    """A :class:`RenderJob` of a closed-loop run: the MuJoCo robot and the reference as a ghost (its trail the
    reference path); rendered by :func:`render_closed_loop`."""
    from analytic.closedloop import LOG_COLUMNS

    return RenderJob(name, Path(out), {"mujoco": Track.from_trajectory(trajectory, p),
                                       "reference": reference_track(log, LOG_COLUMNS, p)},
                     p, dt, integrator, float(trajectory.t[-1]), video=True, video_seconds=video_seconds, title=title)


def render_closed_loop(job: RenderJob) -> RenderResult:
    """The video of a closed-loop run (``NAME_chase.mp4`` and its last frame): the MuJoCo robot with its
    wheel and caster trails, and the reference ghost drawing the reference path of B beneath it."""
    from .robot import build_model

    t0 = time.perf_counter()
    model = build_model(job.params, dt=job.dt, integrator=job.integrator).model
    actors = [Actor(job.tracks["mujoco"], MUJOCO_COLOUR, "MuJoCo robot (wheels L, P, caster K)", ghost=False,
                    trail_px=7),
              Actor(job.tracks["reference"], REFERENCE_COLOUR, "reference (ghost; its trail: the path of B asked for)",
                    trail_px=3)]
    info = video(model, actors, job.out / f"{job.name}_chase.mp4", job.t_end, job.params.r, settings=job.settings,
                 title=job.title or job.name, seconds=job.video_seconds)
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
