"""Offscreen renders with MuJoCo's own renderer (OSMesa on a machine without a display).

* :func:`topdown` — one frame like the paper's trajectory figures: the robot at
  its final pose (solid) and at its start pose (translucent), the MuJoCo wheel and
  caster traces (dark), its CoG trace (red) and the analytic traces (orange).
* :func:`chase_video` — frames from the scene's ``chase`` camera, written as an
  animated GIF (Pillow) or PNG frames.

``MUJOCO_GL`` defaults to ``osmesa`` here when no display is set; the caller
may set it (``egl``, ``glfw``) before importing mujoco.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "osmesa"
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from analytic import Trajectory  # noqa: E402

MUJOCO_TRACE = (0.10, 0.10, 0.45, 1.0)
COG_TRACE = (0.85, 0.05, 0.05, 1.0)
ANALYTIC_TRACE = (1.0, 0.55, 0.0, 1.0)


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

    def __call__(self, xyz: np.ndarray) -> np.ndarray:
        """(n, 3) world points -> (n, 2) pixel (column, row), row 0 at the top."""
        d = np.atleast_2d(xyz) - self.pos
        z = d @ self.forward
        x = d @ self.right
        y = d @ self.up
        half_h = 0.5 * (self.top - self.bottom)
        aspect = self.width / self.height
        half_w = half_h * aspect
        u = (x * self.near / z - self.center + half_w) / (2 * half_w) * self.width
        v = (1 - (y * self.near / z - self.bottom) / (self.top - self.bottom)) * self.height
        return np.stack([u, v], axis=1)


def _projector(scene: mujoco.MjvScene, width: int, height: int) -> Projector:
    cams = [scene.camera[0], scene.camera[1]]
    pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
    fwd = np.array(cams[0].forward, float)
    up = np.array(cams[0].up, float)
    right = np.cross(fwd, up)
    c = cams[0]
    return Projector(pos, fwd, up, right, float(c.frustum_near), float(c.frustum_bottom), float(c.frustum_top),
                     float(c.frustum_center), width, height)


def wheel_angles(tr: Trajectory, p) -> np.ndarray:
    """(n, 2) wheel spin angles [rad]: the trapezoid integral of omega / p_G."""
    w = tr.select(("omega_L", "omega_P")) / p.p_G
    dt = np.diff(tr.t)[:, None]
    return np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * dt * (w[1:] + w[:-1]), axis=0)])


def qpos_from_pose(model: mujoco.MjModel, tr: Trajectory, k: int, p, wheels: np.ndarray | None = None) -> np.ndarray:
    """A qpos that draws sample k of a run at its recorded planar pose.

    Used for MuJoCo runs too: their recorded tilt is < 1e-7 rad (see the model
    card), invisible in a frame, and the planar pose is MuJoCo's own.
    ``wheels`` (n, 2) spin angles turn the wheels (see :func:`wheel_angles`).
    """
    q = model.qpos0.copy()
    a = float(tr["alpha"][k])
    q[0:3] = [tr["x_B"][k], tr["y_B"][k], p.r]
    q[3:7] = [math.cos(a / 2), 0, 0, math.sin(a / 2)]
    if wheels is not None:
        for side, col in (("left", 0), ("right", 1)):
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_wheel_joint")
            if j >= 0:
                q[model.jnt_qposadr[j]] = wheels[k, col]
    return q


def _add_polyline(scene: mujoco.MjvScene, pts: np.ndarray, rgba, radius: float, z: float, budget: int) -> None:
    if len(pts) < 2:
        return
    step = max(1, int(math.ceil((len(pts) - 1) / budget)))
    pts = np.vstack([pts[::step], pts[-1:]])
    for a, b in zip(pts[:-1], pts[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.allclose(a, b):
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, np.array([a[0], a[1], z]),
                             np.array([b[0], b[1], z]))
        g.emission = 1.0
        g.specular = 0.0
        g.shininess = 0.0
        scene.ngeom += 1


def _ensure_framebuffer(model: mujoco.MjModel, width: int, height: int) -> None:
    # The offscreen buffer size is a model setting (visual/global offwidth);
    # raise it for large frames rather than asking every MJCF to carry it.
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)


def topdown(model: mujoco.MjModel, qpos_start: np.ndarray, qpos_final: np.ndarray,
            traces: list[tuple[np.ndarray, tuple]], width: int = 720, height: int = 720,
            margin: float = 0.15, max_segments: int = 400) -> tuple[np.ndarray, Projector]:
    """Render the top view.

    Args:
        model: the compiled robot scene.
        qpos_start, qpos_final: (nq,) states to draw the robot at.
        traces: list of ((n, 2) xy points [m], rgba); drawn just above the floor.
    Returns:
        (height, width, 3) uint8 image and its :class:`Projector`.
    """
    allpts = np.vstack([t for t, _ in traces] + [qpos_start[None, :2], qpos_final[None, :2]])
    # pad by the robot's own size (its bodies extend ~0.1 m around B)
    lo, hi = allpts.min(0) - 0.1, allpts.max(0) + 0.1
    ext = max(float(np.max(hi - lo)), 0.3) * (1 + 2 * margin)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]
    cam.elevation = -90.0
    cam.azimuth = 90.0
    fovy = math.radians(model.vis.global_.fovy)
    cam.distance = 0.5 * ext / math.tan(0.5 * fovy)
    d0, d1 = mujoco.MjData(model), mujoco.MjData(model)
    d0.qpos[:] = qpos_start
    d1.qpos[:] = qpos_final
    mujoco.mj_forward(model, d0)
    mujoco.mj_forward(model, d1)
    radius = ext / width * 1.6
    opt = mujoco.MjvOption()
    _ensure_framebuffer(model, width, height)
    with mujoco.Renderer(model, height, width, max_geom=20000) as r:
        r.update_scene(d1, camera=cam, scene_option=opt)
        n0 = r.scene.ngeom
        mujoco.mjv_addGeoms(model, d0, opt, mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC, r.scene)
        for i in range(n0, r.scene.ngeom):
            r.scene.geoms[i].rgba[3] = 0.35
        budget = max(200, (r.scene.maxgeom - r.scene.ngeom - 10) // max(len(traces), 1))
        for pts, rgba in traces:
            _add_polyline(r.scene, pts, rgba, radius, z=0.002, budget=min(budget, max_segments))
        img = r.render().copy()
        proj = _projector(r.scene, width, height)
    return img, proj


def chase_video(model: mujoco.MjModel, qpos_frames: np.ndarray, path: str | Path, fps: float = 10.0,
                width: int = 320, height: int = 240) -> Path:
    """Render qpos_frames (n, nq) from the ``chase`` camera into an animated GIF."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = mujoco.MjData(model)
    frames = []
    _ensure_framebuffer(model, width, height)
    with mujoco.Renderer(model, height, width) as r:
        for q in qpos_frames:
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            r.update_scene(d, camera="chase")
            frames.append(Image.fromarray(r.render()))
    tmp = path.with_suffix(".tmp.gif")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0,
                   optimize=False)
    tmp.replace(path)
    return path
