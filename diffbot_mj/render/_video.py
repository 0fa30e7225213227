"""The chase video: an H.264 MP4 (the ffmpeg bundled by ``imageio-ffmpeg``) of several
:class:`~diffbot_mj.render._scene.Actor` s at once (:func:`video`).

A camera follows the MuJoCo robot (solid, blue); the analytic models are outlined ghosts that never cover
it, each with growing anti-aliased trails of both wheels and the caster (the models' dashed), an overview
inset of the whole path and a legend.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
from PIL import Image, ImageDraw

from ._chase import (BACKGROUND_LEVEL, CHASE_ELEVATION, COINCIDENT_PX, FLOOR_RGB, GHOST_SHRINK, SHADOW_RGB, TRAILS,
                     Offscreen, Trail, chase_camera, chase_distance, draw_grid, floor_box, geoms_box, ghost_masks,
                     robot_reach, set_segmentation, shadow_polygons, silhouette_points)
from ._overlay import SUPERSAMPLE, Overlay, OverviewInset, VideoLegend, text_patch, video_font_px, video_layout
from ._scene import (FAST, TRACK_COLUMNS, Actor, RenderSettings, ensure_framebuffer, outline_masks, paint_ghost,
                     projector, qpos_from_row, robot_part_colours, tint_solid_robot)


__all__ = ["VIDEO_SIZE", "VIDEO_FPS", "VIDEO_SECONDS", "VideoInfo", "video_frames", "video"]


#: video defaults: 960x544 at 30 frames per second. The chase camera keeps the robot about 210 pixels
#: tall at this size; 1280x720 cost 2.5 x the time a frame (measured: 132 against 52 ms at load 12 on
#: 2 cores), which the main job's four videos cannot pay
VIDEO_SIZE = (960, 544)
VIDEO_FPS = 30
#: a video lasts the simulated time, clamped to this range [s] of video time
VIDEO_SECONDS = (10.0, 20.0)


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`video` wrote.

    Attributes:
        path: the MP4 file.
        width: the video's width [pixels].
        height: the video's height [pixels].
        fps: its frames per second [1/s].
        frame_t: (n_frames,) simulated time [s] shown by each frame.
        projectors: each frame's world -> pixel map (the camera follows the robot).
        overlay: where the title/clock, legend and inset boxes are (:func:`~diffbot_mj.render._overlay.video_layout`).
        poster: (height, width, 3) uint8 last frame (the whole trails).
        seconds: wall time of rendering and encoding [s].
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
    """Simulated times [s] of a video's frames: the run's length clamped to ``seconds`` of video, evenly.

    Args:
        t_end: the run's length [s], > 0.
        fps: frames per second of the video [1/s].
        seconds: (min, max) video duration [s].

    Returns:
        (n_frames,) the frames' simulated times [s], from 0 to ``t_end``.

    Raises:
        ValueError: ``t_end`` is not > 0.
    """
    if not t_end > 0:
        raise ValueError(f"video_frames: t_end is {t_end}; must be > 0")
    dur = min(max(t_end, seconds[0]), seconds[1])
    n = int(round(dur * fps))
    return np.linspace(0.0, t_end, n)


def _fmt_off(d: float) -> str:
    return f"{d * 1000:.2f} mm" if d < 0.01 else f"{d * 100:.1f} cm" if d < 1 else f"{d:.2f} m"


def video(model: mujoco.MjModel, actors: list[Actor], path: str | Path, t_end: float, r: float, *,
          fps: int = VIDEO_FPS, size: tuple[int, int] = VIDEO_SIZE, seconds: tuple[float, float] = VIDEO_SECONDS,
          settings: RenderSettings = FAST, title: str | None = None, elevation: float = CHASE_ELEVATION,
          crf: int = 27, preset: str = "veryfast") -> VideoInfo:
    """Render the actors over [0, t_end] into an H.264 MP4 (yuv420p, +faststart: plays in browsers).

    The camera follows the first actor that is not a ghost (the solid robot, drawn in its legend colour) at a
    distance where the robot spans about a third of the frame height
    (:data:`~diffbot_mj.render._chase.CHASE_FILL`). Per frame: the floor, its 10 cm grid, the robots' shadows and
    every trail are drawn by Pillow at :data:`SUPERSAMPLE` x the frame size and box-filtered down
    (anti-aliased); ghost trails are dashed along the path, out of step, so coincident paths show every colour.
    MuJoCo renders only the robots' pixel boxes (:class:`Offscreen`) with the floor hidden: the solid robot lit,
    each ghost as a segmentation image whose silhouette becomes a translucent fill and an outline, both drawn
    only where the solid robot is not. An inset shows the whole path from above; the legend gives each ghost's
    distance from the robot's B. The file is written next to ``path`` and renamed when complete.

    Args:
        model: the compiled robot scene.
        actors: the robots to draw; the first that is not a ghost is followed.
        path: the .mp4 file to write.
        t_end: the end of the simulated time shown [s].
        r: wheel radius [m] (the height of B).
        fps: frames per second of the video [1/s].
        size: (width, height) of the video [pixels], each a multiple of 16 (H.264 macroblocks).
        seconds: (min, max) video duration [s]; simulated time is compressed or stretched to fit.
        settings: the OpenGL features of a frame.
        title: the title drawn above the clock; None: the clock alone.
        elevation: the camera's angle below the horizon [deg] (negative, -89..-5).
        crf: the H.264 constant rate factor; 27: a moving camera makes every frame new, and the flat colours
            stay clean at 0.52 x the bytes of crf 23.
        preset: the H.264 encoder preset.

    Returns:
        What was written (:class:`VideoInfo`: the path, each frame's time and projector, the last frame).

    Raises:
        ValueError: a size that is not a multiple of 16, or an elevation outside -89..-5 degrees.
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
    colours = robot_part_colours(model)
    trails = [[Trail.of(actors[i], k) for k in TRAILS] for i in order]
    layout = video_layout(width, height)
    fs = video_font_px(height)
    inset = OverviewInset(layout["inset"], [actors[i] for i in order], fs)
    legend = VideoLegend(layout["legend"], [actors[i] for i in order], fs)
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
                view = floor_box(proj, width, height, rows[solid][j, iB:iB + 2], 2.0)
                draw_grid(pen, proj, view)
                for poly in shadow_polygons(model, datas[solid], proj):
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
                    tint_solid_robot(rnd.scene, colours)
                    sub = rnd.render_box(u0, v0, u1, v1)
                    m = sub[..., 2] > BACKGROUND_LEVEL          # blue leads on every face of the robot
                    robot[v0:v1, u0:u1] = m
                    frame[v0:v1, u0:u1][m] = sub[m]
                    robot_px[j] = int(np.count_nonzero(m))
                # each ghost: its silhouette (a segmentation render) as a fill and an outline around it,
                # never over the solid robot
                solid_uv = silhouette_points(model, datas[solid], proj)
                for i in order[1:]:
                    a = actors[i]
                    if np.max(np.abs(silhouette_points(model, datas[i], proj) - solid_uv)) < COINCIDENT_PX:
                        # where the ghost is the robot to within COINCIDENT_PX, its silhouette is the robot's:
                        # its outline grows from the robot's pixels, without a render
                        h0 = a.halo_px + 2
                        gu0, gv0 = max(rb[0] - h0, 0), max(rb[1] - h0, 0)
                        gu1, gv1 = min(rb[2] + h0, width), min(rb[3] + h0, height)
                        ring, sil = outline_masks(robot[gv0:gv1, gu0:gu1].astype(np.int32), a.halo_px, 1)
                    else:
                        gu0, gv0, gu1, gv1 = geoms_box(model, datas[i], proj, width, height, pad=3 + a.halo_px)
                        # a whole number of GHOST_SHRINK-pixel cells
                        gu1 = gu0 + (gu1 - gu0) // GHOST_SHRINK * GHOST_SHRINK
                        gv1 = gv0 + (gv1 - gv0) // GHOST_SHRINK * GHOST_SHRINK
                        if not (gu1 > gu0 and gv1 > gv0):
                            continue
                        rnd.update(datas[i], opt, cam, settings)
                        set_segmentation(rnd.scene, True)
                        seg = rnd.render_box(gu0, gv0, gu1, gv1, shrink=GHOST_SHRINK)
                        set_segmentation(rnd.scene, False)
                        ring, sil = ghost_masks(seg, a.halo_px)
                    paint_ghost(frame[gv0:gv1, gu0:gu1], robot[gv0:gv1, gu0:gu1], ring, sil, a.rgba)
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
