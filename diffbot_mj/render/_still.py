"""The top-down still: an orthographic view like the paper's trajectory figures (:func:`topdown`).

The MuJoCo robot at its final pose (solid, in its legend blue) and start pose (translucent), the analytic
models as outlines around it at their final poses, and every trace (the models' narrower, on top);
:func:`diffbot_mj.render._overlay.annotate` adds the scale bar and the legend.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ._scene import (FAST, Projector, RenderSettings, add_robot, ensure_framebuffer, light_gain, outline_masks,
                     paint_ghost, projector, robot_part_colours, tint_solid_robot)


__all__ = ["STILL_SLICES", "topdown"]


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
        qpos_start: (nq,) state to draw the robot at first (translucent).
        qpos_final: (nq,) state to draw the robot at last (solid).
        traces: list of ((n, 2) xy points [m], rgba[, width factor]); drawn just above the floor, 3.2 pixels
            wide times the factor.
        width: image width [pixels].
        height: image height [pixels].
        margin: empty border around everything drawn, as a fraction of the drawn extent.
        max_segments: at most this many capsules drawn for one trace (fewer when the scene's geom budget is
            smaller).
        ghosts: list of ((nq,) state, rgba): more robots, drawn as outlines and a faint fill around the
            robot (in the legend's blue), never over it.
        settings: the OpenGL features of the render.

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
            tint_solid_robot(r.scene, robot_part_colours(model))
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
                    ring, sil = outline_masks(ids, max(1, 4 - 2 * k), 1)     # each later ghost's outline inside
                    paint_ghost(img, robot, ring, sil, rgba)
                r.disable_segmentation_rendering()
    finally:
        model.vis.global_.fovy = fovy
        model.vis.quality.numslices, model.vis.quality.numstacks = quality
    return img, proj
