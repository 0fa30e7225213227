"""Cost of an OSMesa frame per render setting, and of the video pipeline per frame.

    MUJOCO_GL=osmesa .venv/bin/python benchmarks/bench_render.py [--frames 20] [--repeat 3] [--json out.json]

The scene is the main job's video of fig10: the robot (solid) and two ghosts (the analytic
models) on the floor, seen by the video's chase camera (render._chase.chase_camera) at its size
(render._video.VIDEO_SIZE, 960x544). Every row is ms per frame (median of ``--frames`` frames, best of ``--repeat``)
and its ratio to the baseline measured in the same run, MuJoCo's defaults (shadows,
reflections, skybox on; 4 x multisampling): the ratios mean the same on another machine.

Rows: each feature turned off alone, each of fog and haze turned on over all-off, all off
(render._scene.FAST, the main job's), all off rendering only the robots' box (what the video
renders per frame, render._chase.Offscreen.render_box, render._chase.geoms_box), and the whole video pipeline
per frame (floor, grid and anti-aliased trails drawn, the robot rendered, the ghosts' outlines,
overlays and inset, H.264 encoding by the bundled ffmpeg).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import analytic  # noqa: E402
from diffbot_mj import render  # noqa: E402
from diffbot_mj.render import _chase as render_chase
from diffbot_mj.render import _jobs as render_jobs
from diffbot_mj.render import _scene as render_scene
from diffbot_mj.render import _video as render_video
from diffbot_mj.robot import build_model  # noqa: E402

W, H = render_video.VIDEO_SIZE


def scene():
    p = analytic.get_scenario("fig10").params()
    model = build_model(p).model
    tracks = {m: render.Track.from_trajectory(analytic.simulate_scenario("fig10", model=m, dt=0.01), p)
              for m in ("rigid", "paper")}
    actors = render_jobs.comparison_actors({"mujoco": tracks["rigid"], **tracks})
    return p, model, actors


def frame_ms(model, actors, p, settings: render_scene.RenderSettings, frames: int, box: bool = False) -> float:
    """Median ms of ``frames`` renders (scene update, ghosts, render, read back) along the run."""
    render_scene.ensure_framebuffer(model, W, H)
    settings.apply_model(model)
    reach = render_chase.robot_reach(model, p.r)
    dist = render_chase.chase_distance(reach[0], model.vis.global_.fovy)
    opt = mujoco.MjvOption()
    datas = [mujoco.MjData(model) for _ in actors]
    t_end = float(actors[0].track.col("t")[-1])
    rows = [a.track.at(np.linspace(0, t_end, frames + 1)) for a in actors]
    ts = []
    iB = render_scene.TRACK_COLUMNS.index("x_B")
    with render_chase.Offscreen(model, W, H) as o:
        for j in range(frames + 1):
            t0 = time.perf_counter()
            for dd, rw in zip(datas, rows):
                dd.qpos[:] = render_scene.qpos_from_row(model, rw[j], p.r)
                mujoco.mj_forward(model, dd)
            cam = render_chase.chase_camera(np.r_[rows[0][j, iB:iB + 2], 0.05], dist)
            o.update(datas[0], opt, cam, settings)
            for a, dd in zip(actors[1:], datas[1:]):
                render_scene.add_robot(model, dd, o.scene, a.rgba, alpha=0.3)
            proj = render_scene.projector(o.scene, W, H)
            b = render_chase.robots_box(proj, [rw[j] for rw in rows], W, H, reach) if box else (0, 0, W, H)
            o.render_box(*b)
            if j:                               # the first frame warms the context up
                ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def video_ms(model, actors, p, frames: int) -> float:
    """ms per frame of render.video (everything: render, composite, overlay, encoding), ``frames`` frames."""
    with tempfile.TemporaryDirectory() as tmp:
        t_end = float(actors[0].track.col("t")[-1])
        sec = frames / render_video.VIDEO_FPS
        info = render.video(model, actors, Path(tmp) / "bench.mp4", t_end, p.r, seconds=(sec, sec), title="bench")
        return 1e3 * info.seconds / len(info.frame_t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20, help="frames per measurement (default 20)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many measurements (default 3)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    a = ap.parse_args(argv)
    if a.frames < 2 or a.repeat < 1:
        print(f"bench_render: --frames {a.frames} (>= 2) / --repeat {a.repeat} (>= 1) out of range", file=sys.stderr)
        return 2
    p, model, actors = scene()
    base = render_scene.MUJOCO_DEFAULTS
    off = replace(render_scene.FAST)
    rows = [("MuJoCo defaults (baseline)", base, False),
            ("shadows off", replace(base, shadows=False), False),
            ("reflections off", replace(base, reflections=False), False),
            ("skybox off", replace(base, skybox=False), False),
            ("multisampling off (offsamples 0)", replace(base, offsamples=0), False),
            ("all off (render._scene.FAST)", off, False),
            ("all off + fog on", replace(off, fog=True), False),
            ("all off + haze on", replace(off, haze=True), False),
            ("all off, robots' box only (video)", off, True)]
    results = {}
    for label, s, box in rows:
        results[label] = min(frame_ms(model, actors, p, s, a.frames, box) for _ in range(a.repeat))
    results["video pipeline per frame (render.video)"] = min(video_ms(model, actors, p, max(a.frames, 30))
                                                              for _ in range(a.repeat))
    ref = results[rows[0][0]]
    load = os.getloadavg()
    print(f"{W}x{H} OSMesa, fig10 scene (robot + 2 ghosts); load average {load[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'setting':45s} {'ms/frame':>9s} {'x baseline':>11s}")
    for k, v in results.items():
        print(f"{k:45s} {v:9.1f} {v / ref:11.3f}")
    if a.json:
        a.json.write_text(json.dumps({"ms_per_frame": results, "ratio": {k: v / ref for k, v in results.items()},
                                      "load_average": load[0], "cores": os.cpu_count()}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
