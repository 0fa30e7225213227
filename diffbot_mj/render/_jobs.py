"""The main job's and the commands' renders of one run, as plain-data jobs for a worker process.

A :class:`RenderJob` (from :func:`compare_job` or :func:`closed_loop_job`) is rendered by
:func:`render_experiment` (the top-down still, the chase video and its last frame) or
:func:`render_closed_loop`, in a worker of :class:`RenderPool` while the main process simulates; each
returns a :class:`RenderResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from analytic import Trajectory
from analytic.closedloop import LOG_COLUMNS

from ._overlay import annotate
from ._scene import (COG_TRACE, DRAKE_COLOUR, FAST, MUJOCO_COLOUR, PAPER_COLOUR, RIGID_COLOUR, Actor, RenderSettings,
                     Track, qpos_from_row)
from ._still import topdown
from ._video import VIDEO_SECONDS, VIDEO_SIZE, video
from ..robot import build_model


__all__ = ["EXTRA_VIDEO_SECONDS", "ROBOTS", "video_title", "RenderJob", "RenderResult", "comparison_actors",
           "render_experiment", "compare_job", "REFERENCE_COLOUR", "reference_track", "closed_loop_job",
           "render_closed_loop", "RenderPool"]


#: the length of the main job's videos beyond the comparisons' (the robot of real parts, the closed loop's
#: square) [s]: 8 s (240 frames) each, which the render worker pays for while those sections simulate
EXTRA_VIDEO_SECONDS = (8.0, 8.0)


#: labels and colours of the three robots of a comparison
ROBOTS = {"mujoco": ("MuJoCo", MUJOCO_COLOUR), "rigid": ("rigid-body model", RIGID_COLOUR),
          "paper": ("paper's model", PAPER_COLOUR), "drake": ("Drake", DRAKE_COLOUR)}


def video_title(name: str, figure: str = "", what: str | None = None) -> str:
    """A video's title from the experiment's own name and what it redraws.

    For example ``fig9: Fig. 9, Table IV inputs`` (the figure's parentheses become a comma: no nesting in a
    title), then ``what`` after a dash.

    Args:
        name: the experiment's name.
        figure: the paper's figure it redraws; empty: none.
        what: what the video shows; None: nothing after the dash.

    Returns:
        The title.
    """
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
        params: the physical parameters the MuJoCo model is built from.
        dt: the time step the MuJoCo model is built with [s].
        integrator: the integrator the MuJoCo model is built with.
        t_end: the end of the simulated time shown in the video [s].
        video: render the chase video (and its last frame).
        video_seconds: (min, max) video duration [s].
        still_size: the top-down still's width and height [pixels].
        settings: the OpenGL features of a frame.
        title: the video's title; None: ``name``.
        physics: the physics the MuJoCo model is built with (``"paper"`` or ``"real"``).
        video_size: (width, height) of the video [pixels].
        still: render the top-down still.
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
    """What a render job made.

    Attributes:
        images: the images made, shown in the report (the still, the video's last frame; the plots of a job
            run in the worker for run-all).
        files: the further files (the video).
        seconds: the worker's busy time [s] (simulations it ran for the job included).
        frames: video frames rendered.
        drawn: the tracks drawn in its video.
        notes: notes for the report.
        phase: the run-all phase its seconds count in (plots drawn in the worker: plotting).
    """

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
    """The actors of a comparison's video.

    The MuJoCo robot solid with solid trails; the analytic models as outlined ghosts whose trails are dashed out of
    step (rigid 12 mm on, 12 off; paper 8 on, 16 off, inside the rigid model's gaps), narrower than the robot's, so
    where all three paths coincide every colour still shows. A ``drake`` track (the same robot in Drake) is a dark
    grey outlined ghost drawn at its own pose, tilt included, dashed 16 on, 8 off (at most three tracks: the legend
    has three rows).

    Args:
        tracks: model name -> its :class:`Track`: ``mujoco``, and any of ``drake``, ``rigid``, ``paper``.

    Returns:
        The actors, the MuJoCo robot first.

    Raises:
        ValueError: more than three tracks.
    """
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
    return build_model(job.params, dt=job.dt, integrator=job.integrator, physics=job.physics).model


def render_experiment(job: RenderJob) -> RenderResult:
    """Write the job's still (and video with its poster frame); return the images, files and wall time [s].

    Args:
        job: what to render and where.

    Returns:
        The images, files, busy time [s], frames and drawn tracks (:class:`RenderResult`).
    """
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
    """The :class:`RenderJob` of a :func:`diffbot_mj.compare` result (``diffbot compare --video``).

    Its MuJoCo run and the analytic references it has, cut to the run's length: the top-down still and the
    chase video, titled from ``name`` and ``figure``.

    Args:
        res: the comparison's result (its trajectory, references and parameters).
        name: the experiment's name (the files' prefix).
        figure: the paper's figure it redraws, for the title.
        out: the output folder.
        dt: the time step the MuJoCo model is built with [s].
        integrator: the integrator the MuJoCo model is built with.
        physics: the physics the MuJoCo model is built with (``"real"`` says so in the title).
        video_seconds: (min, max) video duration [s].

    Returns:
        The job, for :func:`render_experiment` (or :meth:`RenderPool.submit`).
    """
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
    """A :class:`Track` of a closed-loop controller's reference pose (``log`` time-first, ``columns`` its names).

    Every trail point (L, P, K, T) is B, so its trail is the path the controller was asked to follow; no wheel
    spin (a reference has no wheels), flat at the wheel radius.

    Args:
        log: (n_samples, len(columns)) the controller's log, time first.
        columns: its column names (``t``, ``x_ref``, ``y_ref``, ``alpha_ref`` among them).
        p: the parameters (the wheel radius ``r`` [m]).

    Returns:
        The track.
    """
    c = {n: i for i, n in enumerate(columns)}
    t, x, y = log[:, c["t"]], log[:, c["x_ref"]], log[:, c["y_ref"]]
    a = np.unwrap(log[:, c["alpha_ref"]])
    z = np.zeros_like(t)
    return Track(np.column_stack([t, x, y, a, x, y, x, y, x, y, x, y, z, z, np.full_like(t, p.r), z, z]))


def closed_loop_job(name: str, out: Path, trajectory: Trajectory, log: np.ndarray, p, dt: float, integrator: str,
                    title: str | None = None, video_seconds: tuple[float, float] = (10.0, 10.0),
                    video_size: tuple[int, int] = VIDEO_SIZE, physics: str = "paper") -> RenderJob:
    """A :class:`RenderJob` of a closed-loop run, rendered by :func:`render_closed_loop`.

    The MuJoCo robot and the reference as a ghost (its trail the reference path).

    Args:
        name: the run's name (the files' prefix).
        out: the output folder.
        trajectory: the MuJoCo robot's run.
        log: (n_samples, len(LOG_COLUMNS)) the controller's log (``analytic.closedloop.LOG_COLUMNS``), time
            first; its reference pose is drawn.
        p: the physical parameters.
        dt: the time step the MuJoCo model is built with [s].
        integrator: the integrator the MuJoCo model is built with.
        title: the video's title; None: ``name``.
        video_seconds: (min, max) video duration [s].
        video_size: (width, height) of the video [pixels].
        physics: the physics the MuJoCo model is built with.

    Returns:
        The job.
    """
    return RenderJob(name, Path(out), {"mujoco": Track.from_trajectory(trajectory, p),
                                       "reference": reference_track(log, LOG_COLUMNS, p)},
                     p, dt, integrator, float(trajectory.t[-1]), video=True, video_seconds=video_seconds, title=title,
                     video_size=video_size, physics=physics)


def render_closed_loop(job: RenderJob) -> RenderResult:
    """The video of a closed-loop run (``NAME_chase.mp4`` and its last frame).

    The MuJoCo robot with its wheel and caster trails, and the reference ghost drawing the reference path of B
    (dashed) beneath it.

    Args:
        job: a job of :func:`closed_loop_job`.

    Returns:
        The poster image, the video file, busy time [s] and frames (:class:`RenderResult`).
    """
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
    """Renders in worker processes while the caller goes on.

    The workers are started by 'spawn': MuJoCo's and OSMesa's contexts do not survive a fork. Use
    ``with RenderPool() as pool: fut = pool.submit(job) ... fut.get()``. Leaving the block normally waits for
    every job; leaving it by an exception (an error, an interrupt) ends the workers at once.

    Args:
        workers: worker processes, at least 1.

    Raises:
        ValueError: ``workers`` below 1.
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
