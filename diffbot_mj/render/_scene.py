"""What stills and videos share: the colours, the OpenGL settings, the world -> pixel map, the robot drawn.

* :class:`RenderSettings` (MuJoCo's render flags, :data:`FAST` the main job's) and :class:`Projector`
  (a rendered frame's camera as a world -> pixel map).
* :class:`Track` (a run's planar motion, small enough for a worker process), :func:`qpos_from_row` (the
  MuJoCo pose that draws one of its rows) and :class:`Actor` (a track with its colour, label and trail style).
* The robot in a scene: :func:`add_robot`, :func:`tint_solid_robot` (the solid robot in the legend's blue),
  and the ghosts of the other models: :func:`outline_masks` (outline and silhouette from a segmentation
  image) and :func:`paint_ghost` (both painted off the solid robot's pixels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from analytic import Trajectory


__all__ = ["MUJOCO_TRACE", "COG_TRACE", "ANALYTIC_TRACE", "MUJOCO_COLOUR", "RIGID_COLOUR", "PAPER_COLOUR",
           "DRAKE_COLOUR", "GHOST_SCALE", "RenderSettings", "MUJOCO_DEFAULTS", "FAST", "Projector", "projector",
           "wheel_angles", "TRACK_COLUMNS", "Track", "qpos_from_row", "light_gain", "add_robot",
           "ensure_framebuffer", "Actor", "GHOST_FILL", "ROBOT_PARTS", "ROBOT_EMISSION", "robot_part_colours",
           "tint_solid_robot", "outline_masks", "paint_ghost"]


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


@dataclass(frozen=True)
class RenderSettings:
    """OpenGL features of a frame (MuJoCo's mjtRndFlag and offscreen multisampling).

    Defaults are what ``benchmarks/bench_render.py`` measured fastest at 1280x720
    under OSMesa, with nothing lost that these flat-floor scenes need: shadows,
    reflections, skybox and 4 x multisampling off, fog and haze off. Measured
    (load 6 on 2 cores): MuJoCo's defaults 344 ms a frame; shadows off 0.45 x,
    multisampling off 0.61 x, skybox off 0.78 x, reflections off 0.81 x, all
    off 0.068 x (23.5 ms); fog or haze on over all-off costs 1.7-1.9 x that.

    Attributes:
        shadows: mjRND_SHADOW.
        reflections: mjRND_REFLECTION.
        skybox: mjRND_SKYBOX.
        fog: mjRND_FOG.
        haze: mjRND_HAZE.
        offsamples: multisample anti-aliasing samples of the offscreen buffer, 0..16 (0: none).

    Raises:
        ValueError: ``offsamples`` outside 0..16.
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
    """World -> pixel mapping of a rendered frame (from the frame's own OpenGL camera).

    Attributes:
        pos: (3,) the camera's position [m].
        forward: (3,) its unit view direction.
        up: (3,) its unit up direction.
        right: (3,) forward x up.
        near: the distance of the near plane [m].
        bottom: the frustum's bottom at the near plane (orthographic: in world units at any depth) [m].
        top: the frustum's top, as ``bottom`` [m].
        center: the frustum's horizontal centre, as ``bottom`` [m].
        width: the frame's width [px].
        height: the frame's height [px].
        orthographic: an orthographic camera (False: perspective).
    """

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
    """The world -> pixel map of the frame ``scene`` was last updated for (its OpenGL cameras).

    Args:
        scene: the scene, after ``mjv_updateScene``; the camera's position is the mean of its two eyes'.
        width: the frame's width [px].
        height: the frame's height [px].

    Returns:
        The projector.
    """
    cams = [scene.camera[0], scene.camera[1]]
    pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
    fwd = np.array(cams[0].forward, float)
    up = np.array(cams[0].up, float)
    right = np.cross(fwd, up)
    c = cams[0]
    return Projector(pos, fwd, up, right, float(c.frustum_near), float(c.frustum_bottom), float(c.frustum_top),
                     float(c.frustum_center), width, height, bool(c.orthographic))


def wheel_angles(tr: Trajectory, p) -> np.ndarray:
    """(n, 2) wheel spin angles [rad]: the trapezoid integral of omega / p_G.

    Args:
        tr: the run (its ``omega_L``, ``omega_P`` [rad/s] at times ``t`` [s]).
        p: the parameters (its gear ratio ``p_G``).

    Returns:
        (n_steps, 2) the left and right wheel's spin angle [rad], 0 at the first sample.
    """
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
    """qpos drawing a :class:`Track` row (B pose, tilt and wheel spins); ``r`` the wheel radius [m].

    Args:
        model: the robot's model.
        row: (len(TRACK_COLUMNS),) one row of a :class:`Track`.
        r: the wheel radius [m].

    Returns:
        (model.nq,) the pose, B's height from the row's ``z_B``.
    """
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
    """(3,) factor OpenGL's fixed lighting multiplies a geom's colour by on a face seen and lit head-on by every light.

    Emission 1 + the headlight's and each light's ambient and diffuse.

    Args:
        model: the model whose headlight and active lights count.

    Returns:
        (3,) the gain of each colour channel.
    """
    g = 1.0 + np.asarray(model.vis.headlight.ambient) + np.asarray(model.vis.headlight.diffuse)
    for i in range(model.nlight):
        if model.light_active[i]:
            g = g + model.light_ambient[i] + model.light_diffuse[i]
    return g


def add_robot(model: mujoco.MjModel, data: mujoco.MjData, scene: mujoco.MjvScene, rgba=None,
               alpha: float = 1.0) -> None:
    """Add the robot's geoms at ``data``'s pose; ``rgba`` tints them (a ghost), ``alpha`` its opacity.

    Args:
        model: the robot's model.
        data: the pose.
        scene: the scene the geoms are added to.
        rgba: the ghost's colour (the first 3 values used, in [0, 1]), its geoms :data:`GHOST_SCALE` larger;
            None: the robot's own colours and size.
        alpha: the geoms' opacity, in [0, 1].
    """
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
    """Make the model's offscreen buffer at least ``width`` x ``height``.

    Args:
        model: the model; its ``vis.global_.offwidth`` and ``offheight`` are raised, never lowered.
        width: the frame's width [px].
        height: the frame's height [px].
    """
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)


@dataclass(frozen=True)
class Actor:
    """One robot in a video: its motion, colour (its trails; its outline too when a ghost) and label.

    Attributes:
        track: its motion.
        rgba: its colour, 4 values in [0, 1].
        label: its legend entry.
        ghost: drawn as an outline and translucent fill (True) or as the solid, lit robot the camera follows.
        trail_px: wheel trail width [pixels of the video], 1..50.
        caster_px: the caster's trail width [pixels of the video], 1..50.
        dash: (on, off) lengths [m] of a dashed trail, measured along the path on the floor (so the dashes
            stay put as the camera moves); None draws it solid.
        phase: where along the dash pattern the trail starts [m] (ghosts on one path dash out of step).
        halo_px: width of a ghost's outline [pixels], 1..50, drawn around its silhouette but never over the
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


#: the solid robot's colours by part (all of the legend's hue: blue leads the other channels by > 60 levels
#: on every lit face), and their emission
ROBOT_PARTS = {"wheel": (0.05, 0.14, 0.62), "caster": (0.35, 0.55, 1.0), "rotor": (0.05, 0.14, 0.62)}
ROBOT_EMISSION = 0.3
#: opacity of a ghost's fill (outside the solid robot)
GHOST_FILL = 0.22


def robot_part_colours(model: mujoco.MjModel) -> dict[int, tuple]:
    """The solid robot's colour of every robot geom (by id): the legend's blue, wheels and caster shaded.

    Args:
        model: the robot's model.

    Returns:
        Geom id -> (r, g, b) in [0, 1], for every geom not on the world body.
    """
    out = {}
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        part = next((k for k in ROBOT_PARTS if k in name), None)
        out[g] = ROBOT_PARTS[part] if part else MUJOCO_COLOUR[:3]
    return out


def tint_solid_robot(scene: mujoco.MjvScene, colours: dict[int, tuple]) -> None:
    """Colour the robot's geoms in ``scene`` by ``colours`` (:func:`robot_part_colours`), opaque.

    With :data:`ROBOT_EMISSION` (every lit face keeps the legend's hue).

    Args:
        scene: the scene.
        colours: geom id -> (r, g, b) in [0, 1], from :func:`robot_part_colours`.
    """
    for i in range(scene.ngeom):
        g = scene.geoms[i]
        if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in colours:
            g.rgba[:] = (*colours[g.objid], 1.0)
            g.emission = ROBOT_EMISSION


def outline_masks(ids: np.ndarray, halo_px: int, shrink: int) -> tuple[np.ndarray, np.ndarray]:
    """(outline, silhouette) masks ``shrink`` x the size of ``ids``.

    ``ids`` is a segmentation image: 0 the background, else a geom's id. The outline grows ``halo_px`` [output
    pixels] outwards from the silhouette, plus the edges between the ghost's parts.

    Args:
        ids: (h, w) the segmentation image.
        halo_px: the outline's width [output pixels].
        shrink: the output's size over ``ids``'s (1: the same size).

    Returns:
        (outline, silhouette): boolean masks (shrink h, shrink w).
    """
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


def paint_ghost(img: np.ndarray, robot: np.ndarray, ring: np.ndarray, sil: np.ndarray, rgba) -> None:
    """Paint a ghost in place on ``img`` (a frame's box), only off the solid robot's pixels ``robot``.

    Its silhouette ``sil`` as a :data:`GHOST_FILL` fill and its outline ``ring`` in its colour.

    Args:
        img: (h, w, 3) uint8 the frame's box, changed in place.
        robot: (h, w) boolean, the solid robot's pixels.
        ring: (h, w) boolean, the ghost's outline.
        sil: (h, w) boolean, the ghost's silhouette.
        rgba: the ghost's colour (the first 3 values used, in [0, 1]).
    """
    free = ~robot
    c = np.array([int(round(255 * x)) for x in rgba[:3]], np.float32)
    fill = sil & free & ~ring
    img[fill] = (img[fill] * (1 - GHOST_FILL) + c * GHOST_FILL).astype(np.uint8)
    img[ring & free] = c.astype(np.uint8)
