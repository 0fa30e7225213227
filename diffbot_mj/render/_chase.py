"""The pieces of a chase-camera video frame (:func:`diffbot_mj.render._video.video` puts them together).

* The camera: :func:`chase_camera` looking along +y at the MuJoCo robot, from :func:`chase_distance`.
* :class:`Offscreen`: MuJoCo's offscreen buffer rendering only a pixel box of the frame, and the boxes
  that hold the robots (:func:`robots_box`, :func:`geoms_box`); a ghost is a segmentation render
  (:func:`set_segmentation`) at 1/:data:`GHOST_SHRINK` of the resolution (:func:`ghost_masks`), or none
  where it coincides with the robot (:func:`silhouette_points`, :data:`COINCIDENT_PX`).
* What is drawn on the floor rather than rendered: the trails (:class:`Trail`, dashed along the path), the
  robot's shadow (:func:`shadow_polygons`) and the grid (:func:`floor_box`, :func:`draw_grid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ._scene import TRACK_COLUMNS, Actor, Projector, RenderSettings, outline_masks


__all__ = ["TRAILS", "CHASE_ELEVATION", "CHASE_FILL", "FLOOR_RGB", "GRID_RGB", "SHADOW_RGB", "GRID_M",
           "TRAIL_STEP", "chase_distance", "chase_camera", "BACKGROUND_LEVEL", "Offscreen", "robot_reach",
           "robots_box", "COINCIDENT_PX", "silhouette_points", "geoms_box", "Trail", "set_segmentation",
           "GHOST_SHRINK", "ghost_masks", "shadow_polygons", "floor_box", "draw_grid"]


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
#: trail points closer than this along the path [m] are merged (the polylines stay smooth at the chase
#: camera's ~0.6 mm a pixel: one point per ~5 pixels)
TRAIL_STEP = 0.003


def chase_distance(reach: float, fovy_deg: float, fill: float = CHASE_FILL) -> float:
    """Camera distance [m] at which a sphere of radius ``reach`` at the look-at point spans ``fill`` of the frame.

    ``fill`` is of the frame height; perspective, vertical field of view ``fovy_deg``.

    Args:
        reach: the sphere's radius [m].
        fovy_deg: the camera's vertical field of view [deg].
        fill: the fraction of the frame height the sphere spans, in (0, 1).

    Returns:
        The distance [m].

    Raises:
        ValueError: ``fill`` outside (0, 1).
    """
    if not 0 < fill < 1:
        raise ValueError(f"chase_distance: fill is {fill}; allowed (0, 1)")
    return 2 * reach / (fill * 2 * math.tan(math.radians(fovy_deg) / 2))


def chase_camera(lookat: np.ndarray, distance: float, elevation: float = CHASE_ELEVATION) -> mujoco.MjvCamera:
    """A free perspective camera looking along +y, down at ``elevation`` [deg], at ``lookat`` (3,) [m].

    Args:
        lookat: the look-at point, shape (3,) [m].
        distance: the camera's distance from it [m].
        elevation: the angle below the horizontal it looks down at [deg] (negative: down).

    Returns:
        The camera.
    """
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.azimuth, cam.elevation, cam.distance = 90.0, elevation, distance
    return cam


#: a pixel of the solid robot's render counts as the robot's when a channel exceeds this (the floor is not
#: rendered: the background is black, and the robot's emission keeps its darkest face above 30 levels)
BACKGROUND_LEVEL = 8


class Offscreen:
    """MuJoCo's offscreen buffer in its own GL context (OSMesa here), rendering any pixel box of the full frame.

    It renders through a sub-frustum of the scene's camera: what lies outside the box costs nothing.

    Args:
        model: the model rendered.
        width: the full frame's width [px].
        height: the full frame's height [px].
        max_geom: the scene's capacity of geoms.
    """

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
    """(reach, height) [m]: the robot's geoms lie within ``reach`` of B in the plane and below ``height``.

    (Their bounding spheres at qpos0 with B at the wheel radius ``r``.)

    Args:
        model: the robot's model.
        r: the wheel radius [m], the height of B.

    Returns:
        (reach, height) [m].
    """
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    d.qpos[0:3] = [0.0, 0.0, r]
    mujoco.mj_kinematics(model, d)
    moving = model.geom_bodyid != 0
    c, rb = d.geom_xpos[moving], model.geom_rbound[moving]
    return float(np.max(np.hypot(c[:, 0], c[:, 1]) + rb)), float(np.max(c[:, 2] + rb))


def robots_box(proj: Projector, rows: list[np.ndarray], width: int, height: int,
                reach: tuple[float, float]) -> tuple[int, int, int, int]:
    """Pixel box (u0, v0, u1, v1) holding every robot drawn at these :class:`Track` rows.

    (``reach`` from :func:`robot_reach`; a tilted robot stays within it: the height doubles as a margin.)

    Args:
        proj: the frame's projection.
        rows: the robots' track rows (columns :data:`TRACK_COLUMNS`), one per robot drawn.
        width: the frame's width [px].
        height: the frame's height [px].
        reach: (reach, height) [m], from :func:`robot_reach`.

    Returns:
        (u0, v0, u1, v1) [px], clipped to the frame.
    """
    i = TRACK_COLUMNS.index
    rr, hh = reach
    c = np.array([[dx, dy, z] for dx in (-rr, rr) for dy in (-rr, rr) for z in (-0.5 * hh, 1.5 * hh)])
    pts = np.vstack([c + [row[i("x_B")], row[i("y_B")], 0.0] for row in rows])
    uv = proj(pts)
    u0, v0 = np.floor(uv.min(0)).astype(int) - 2
    u1, v1 = np.ceil(uv.max(0)).astype(int) + 2
    return max(u0, 0), max(v0, 0), min(max(u1, 0), width), min(max(v1, 0), height)


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


#: a ghost whose silhouette points (:func:`silhouette_points`) all lie within this many pixels of the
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


def silhouette_points(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector) -> np.ndarray:
    """Pixels that fix the robot's silhouette at ``data``'s pose.

    Each cylinder's (wheel's, rotor's) centre and the ends of its axis (a spinning cylinder looks the same), every
    other geom's box corners.

    Args:
        model: the robot's model.
        data: the pose.
        proj: the frame's projection.

    Returns:
        (n, 2) pixels.
    """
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
    """Pixel box (u0, v0, u1, v1) holding the robot's visible geoms at ``data``'s pose, padded by ``pad``.

    (The corners of :func:`_geom_corners`.)

    Args:
        model: the robot's model.
        data: the pose.
        proj: the frame's projection.
        width: the frame's width [px].
        height: the frame's height [px].
        pad: the margin added on every side [px].

    Returns:
        (u0, v0, u1, v1) [px], clipped to the frame.
    """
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
class Trail:
    """A trail ready to draw: thinned floor points, their times [s], and which dash each lies in (-1: a gap).

    Attributes:
        xyz: (n, 3) the thinned points on the floor (z = 0) [m].
        t: (n,) their times [s].
        dash: (n,) the dash each point lies in; negative: a gap (-1 between dashes, below -1 while the point
            is off the floor).
        width: the line's width [px].
        colour: its (r, g, b), 0-255.
    """

    xyz: np.ndarray
    t: np.ndarray
    dash: np.ndarray
    width: int
    colour: tuple

    @classmethod
    def of(cls, actor: Actor, point: str) -> "Trail":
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


def set_segmentation(scene: mujoco.MjvScene, on: bool) -> None:
    """Turn ``scene``'s segmentation rendering on or off.

    On: each geom drawn flat in its id colour (what :func:`ghost_masks` reads).

    Args:
        scene: the scene.
        on: segmentation on (True) or off.
    """
    scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = on
    scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = on


#: ghosts are rendered (segmentation) at 1/GHOST_SHRINK of the frame's resolution: their outline is a few
#: pixels wide anyway, and the render and read-back cost falls by GHOST_SHRINK^2
GHOST_SHRINK = 2


def ghost_masks(seg: np.ndarray, halo_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(outline, silhouette) masks at the frame's resolution from a ghost's segmentation render.

    The render holds MuJoCo's id colours at 1/GHOST_SHRINK of the frame's resolution (:func:`outline_masks`).

    Args:
        seg: (h, w, 3) uint8 the segmentation render.
        halo_px: the outline's width outwards from the silhouette [frame pixels].

    Returns:
        (outline, silhouette) boolean masks, GHOST_SHRINK x the render's size.
    """
    return outline_masks(seg.astype(np.int32) @ np.array([1, 256, 65536], np.int32), halo_px, GHOST_SHRINK)


_RING = np.linspace(0, 2 * math.pi, 12, endpoint=False)


def shadow_polygons(model: mujoco.MjModel, data: mujoco.MjData, proj: Projector) -> list[list[float]]:
    """Polygons (frame pixels) of the robot's visible geoms' footprints on the floor, straight below them.

    A lifted wheel or caster rises off its shadow. A box or cylinder casts the rectangle of its two most horizontal
    axes, a sphere a circle.

    Args:
        model: the robot's model.
        data: the pose.
        proj: the frame's projection.

    Returns:
        One flat [u0, v0, u1, v1, ...] pixel list per geom.
    """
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


def floor_box(proj: Projector, width: int, height: int, around: np.ndarray, limit: float) -> np.ndarray:
    """(2, 2) [[x0, y0], [x1, y1]] world bounds of the floor a frame shows (its corners' rays meet z = 0).

    Clamped to ``limit`` [m] around ``around``.

    Args:
        proj: the frame's projection.
        width: the frame's width [px].
        height: the frame's height [px].
        around: (2,) the point the bounds are clamped around [m].
        limit: the largest distance of a bound from ``around`` [m].

    Returns:
        (2, 2) [[x0, y0], [x1, y1]] [m].
    """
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


def draw_grid(pen, proj: Projector, box: np.ndarray) -> None:
    """The floor's grid lines every :data:`GRID_M` within ``box`` (world bounds), in one projection.

    Args:
        pen: the drawing the lines go on (its ``line(xy, fill=, width=)``, as PIL's ImageDraw).
        proj: the frame's projection.
        box: (2, 2) [[x0, y0], [x1, y1]] world bounds [m], from :func:`floor_box`.
    """
    x0, y0 = np.floor(box[0] / GRID_M) * GRID_M
    x1, y1 = np.ceil(box[1] / GRID_M) * GRID_M
    xs = np.arange(x0, x1 + GRID_M / 2, GRID_M)
    ys = np.arange(y0, y1 + GRID_M / 2, GRID_M)
    ends = np.vstack([np.column_stack([np.repeat(xs, 2), np.tile([y0, y1], len(xs))]),
                      np.column_stack([np.tile([x0, x1], len(ys)), np.repeat(ys, 2)])])
    uv = proj(np.column_stack([ends, np.zeros(len(ends))])).reshape(-1, 4)
    for line in uv.tolist():
        pen.line(line, fill=GRID_RGB, width=1)
