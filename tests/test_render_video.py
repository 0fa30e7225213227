"""MP4 videos: read back with imageio-ffmpeg's own ffmpeg, at the size and rate asked; the frame test in
every sampled frame (the robot in its colour at least a quarter of the frame tall, at least half of it
uncovered by any ghost, every trail colour present); the trails where the trajectory says (and not yet
where it goes) in each frame's own projection (the camera follows the robot); the ghosts in their
colours; the clock runs; a somersaulting robot is drawn the way it turned."""

import math

import mujoco
import numpy as np
import pytest

import analytic
from diffbot_mj import render
from diffbot_mj.render import _jobs as render_jobs
from diffbot_mj.render import _overlay as render_overlay
from diffbot_mj.render import _scene as render_scene
from diffbot_mj.render import _video as render_video
from diffbot_mj.robot import build_model
from video import TRAIL_MIN_PX, colour_mask, frame_report, read_video

T_END = 12.0          # simulated [s]: fig10's first 12 s
SECONDS = 4.0         # of video: 120 frames (the length clamp has its own test below)
SHIFT = 0.05          # the offset ghost's copy of the path runs this far [m] beside the solid robot's
I = render_scene.TRACK_COLUMNS.index


def _shifted(track: render.Track, dx: float) -> render.Track:
    d = track.data.copy()
    for c in ("x_B", "x_L", "x_P", "x_K", "x_T"):
        d[:, I(c)] += dx
    return render.Track(d)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    tr = analytic.simulate_scenario("fig10", model="rigid", dt=0.01)
    n = int(round(T_END / 0.01)) + 1
    track = render.Track.from_trajectory(analytic.Trajectory(tr.data[:n], tr.columns, tr.meta), p)
    # the rigid ghost beside the robot, the paper ghost on it (where the models agree)
    actors = render_jobs.comparison_actors({"mujoco": track, "rigid": _shifted(track, SHIFT), "paper": track})
    path = tmp_path_factory.mktemp("video") / "v.mp4"
    info = render.video(m, actors, path, T_END, p.r, title="test", seconds=(SECONDS, SECONDS))
    meta, frames = read_video(path)
    return track, actors, info, meta, frames


def test_file_is_what_was_asked(made):
    _, _, info, meta, frames = made
    assert info.path.is_file() and not list(info.path.parent.glob("*.part*"))
    assert tuple(meta["size"]) == (960, 544) == render_video.VIDEO_SIZE
    assert meta["fps"] == 30 == render_video.VIDEO_FPS
    assert len(info.frame_t) == len(frames) == len(info.projectors) == 120
    assert meta["duration"] == pytest.approx(120 / 30, abs=1 / 30)
    assert "h264" in meta["codec"]
    assert info.frame_t[0] == 0 and info.frame_t[-1] == pytest.approx(T_END)


def test_frames_from_the_file_match_the_render(made):
    # the poster is the last frame as rendered; H.264 at crf 27 keeps it within a few levels on average
    _, _, info, _, frames = made
    err = np.abs(frames[-1].astype(int) - info.poster.astype(int))
    # measured: mean 1.2 levels (the grid lines and the text ring); 3 leaves room for another x264 build
    assert err.mean() < 3, err.mean()


def test_the_frame_test(made):
    """In every 10th frame past the first quarter (before it the trails are still under the robots)."""
    _, _, info, meta, frames = made
    w, h = meta["size"]
    boxes = list(render_overlay.video_layout(w, h).values())
    assert list(info.overlay.boxes) == boxes
    for j in range(len(frames) // 4, len(frames), 10):
        r = frame_report(frames[j], boxes, ("rigid", "paper"))
        # measured: the robot spans 0.28-0.41 of the height (its heading turns it), 0.99 of it blue
        assert r.robot_span >= 0.25, (j, r)
        assert r.uncovered >= 0.5 and r.covered <= 0.5, (j, r)
        for c, px in r.trail_px.items():
            assert px >= TRAIL_MIN_PX, (j, c, r)
    # the render's own count: the robot's pixels in every frame (the ghosts are drawn off them)
    assert np.all(info.robot_px > 0.02 * w * h), info.robot_px.min()


def test_the_frame_test_fails_on_a_covered_robot(made):
    # a ghost's colour over the robot, as the translucent shells of old: the test says so
    _, _, info, meta, frames = made
    img = frames[-1].copy()
    blue = colour_mask(img, "robot")
    img[blue] = (0.55 * img[blue] + 0.45 * np.array([13, 204, 38])).astype(np.uint8)
    r = frame_report(img, list(info.overlay.boxes), ("rigid", "paper"))
    assert r.robot_span < 0.25 or r.uncovered < 0.5, r


def _tilted(track: render.Track, dx: float, pitch: float) -> render.Track:
    """The track beside the robot by ``dx`` [m], nose up by ``pitch`` [rad] (B stays at the wheel radius:
    the render draws any pose)."""
    d = _shifted(track, dx).data.copy()
    d[:, I("pitch")] = pitch
    return render.Track(d)


@pytest.fixture(scope="module")
def made_drake(made, tmp_path_factory):
    """A second simulator's robot 5 cm beside the solid one, tilted (nose up 0.5 rad), with the paper ghost
    on the robot: 2 s of video (60 frames) of fig10's first 12 s."""
    track = made[0]
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    actors = render_jobs.comparison_actors({"mujoco": track, "drake": _tilted(track, -SHIFT, 0.5), "paper": track})
    path = tmp_path_factory.mktemp("video") / "d.mp4"
    info = render.video(m, actors, path, T_END, p.r, title="test", seconds=(2.0, 2.0))
    meta, frames = read_video(path)
    return actors, info, meta, frames


def test_the_frame_test_with_a_second_simulator(made_drake):
    """The Drake robot (a dark outlined ghost at its own, tilted pose) never covers the MuJoCo robot; its
    trail colour is present in every sampled frame past the first quarter, its outline around its own B
    and its swatch in the legend."""
    actors, info, meta, frames = made_drake
    assert [a.rgba for a in actors] == [render_scene.MUJOCO_COLOUR, render_scene.DRAKE_COLOUR, render_scene.PAPER_COLOUR]
    w, h = meta["size"]
    layout = render_overlay.video_layout(w, h)
    boxes = list(layout.values())
    for j in range(len(frames) // 4, len(frames), 5):
        r = frame_report(frames[j], boxes, ("drake", "paper"))
        # measured: span 0.28-0.41 as without it, 0.99 of the robot blue, the Drake trail hundreds of pixels
        assert r.robot_span >= 0.25, (j, r)
        assert r.uncovered >= 0.5 and r.covered <= 0.5, (j, r)
        assert r.trail_px["drake"] >= TRAIL_MIN_PX and r.trail_px["robot"] >= TRAIL_MIN_PX, (j, r)
        img, proj = frames[j], info.projectors[j]
        row = actors[1].track.at(info.frame_t[j:j + 1])[0]
        uv = proj(np.array([[row[I("x_B")], row[I("y_B")], 0.05]]))[0]
        # its outline and trail within 120 px of its B (the pitched body rises away from B; measured 2500-4000)
        assert np.count_nonzero(colour_mask(_near(img, uv, 120), "drake")) > 1000, j
    lb = layout["legend"]
    assert np.count_nonzero(colour_mask(frames[-1][lb.v0:lb.v1, lb.u0:lb.u1], "drake")) > 50


def test_the_drake_colour_is_absent_without_drake(made):
    # the class counts nothing in a video with every other colour (the robot, the rigid and paper ghosts)
    _, _, info, meta, frames = made
    boxes = list(info.overlay.boxes)
    for j in range(len(frames) // 4, len(frames), 10):
        assert frame_report(frames[j], boxes, ("rigid", "paper", "drake")).trail_px["drake"] < TRAIL_MIN_PX // 4, j


def test_a_legend_holds_three_tracks(made):
    track = made[0]
    with pytest.raises(ValueError, match="three rows"):
        render_jobs.comparison_actors({"mujoco": track, "drake": track, "rigid": track, "paper": track})


def _on_dash(actor: render.Actor, xy: np.ndarray) -> np.ndarray:
    """(n,) whether each point of a path lies in the middle half of one of its trail's dashes."""
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    if actor.dash is None:
        return np.ones(len(xy), bool)
    on, off = actor.dash
    f = np.mod(s + actor.phase, on + off)
    return (f > 0.25 * on) & (f < 0.75 * on)


def _near(img, uv, r):
    u, v = int(round(uv[0])), int(round(uv[1]))
    return img[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1]


@pytest.mark.parametrize("j", [60, 90, 119])
@pytest.mark.parametrize("who,cls", [(0, "robot"), (1, "rigid")])
def test_trails_where_the_trajectory_says(made, j, who, cls):
    _, actors, info, _, frames = made
    a = actors[who]
    rows = a.track.at(info.frame_t)
    img, proj = frames[j], info.projectors[j]
    w, h = img.shape[1], img.shape[0]
    hits, tried = 0, 0
    for wheel in ("L", "P"):
        xy = a.track.xy(wheel)
        t = a.track.col("t")
        keep = (t < info.frame_t[j] - 0.3) & _on_dash(a, xy)
        for k in np.flatnonzero(keep)[::3]:
            uv = proj(np.array([[xy[k, 0], xy[k, 1], 0.0]]))[0]
            if not (5 < uv[0] < w - 5 and 5 < uv[1] < h - 5):
                continue
            if any(b.contains(uv[None]).any() for b in info.overlay.boxes):
                continue
            # the robots cover their trails near where they are now
            if min(np.hypot(*(xy[k] - rw[j, [I("x_B"), I("y_B")]])) for rw in
                   (rr.track.at(info.frame_t) for rr in actors)) < 0.1:
                continue
            tried += 1
            hits += bool(np.any(colour_mask(_near(img, uv, 2), cls)))
    assert tried > 15, tried
    # the wheels' trails cross each other and the other robot's: 10 % may be covered
    assert hits >= 0.9 * tried, (hits, tried)


def test_trails_not_yet_where_the_robot_goes(made):
    track, _, info, _, frames = made
    rows = track.at(info.frame_t)
    j = 40
    img, proj = frames[j], info.projectors[j]
    drawn = np.vstack([rows[:j + 1, [I(f"x_{w}"), I(f"y_{w}")]] for w in "LPK"])
    later, blue = 0, 0
    for k in range(j + 10, len(rows)):
        xy = rows[k, [I("x_L"), I("y_L")]]
        # far from everything drawn so far and from the robot now
        if np.min(np.hypot(*(drawn - xy).T)) < 0.02 or np.hypot(*(xy - rows[j, [1, 2]])) < 0.12:
            continue
        uv = proj(np.array([[xy[0], xy[1], 0.0]]))[0]
        if not (0 < uv[0] < img.shape[1] and 0 < uv[1] < img.shape[0]):
            continue
        if any(b.contains(uv[None]).any() for b in info.overlay.boxes):
            continue
        later += 1
        blue += bool(np.any(colour_mask(_near(img, uv, 2), "robot")))
    assert later > 10 and blue == 0, (later, blue)


def test_ghosts_in_their_colours(made):
    # the offset ghost's outline runs around its own B; the coincident one's rims the robot
    _, actors, info, _, frames = made
    for j in (30, 90, 119):
        img, proj = frames[j], info.projectors[j]
        rows = actors[1].track.at(info.frame_t[j:j + 1])[0]
        uv = proj(np.array([[rows[I("x_B")], rows[I("y_B")], 0.05]]))[0]
        assert np.count_nonzero(colour_mask(_near(img, uv, 60), "rigid")) > 100, j
        blue = colour_mask(img, "robot")
        from scipy import ndimage

        rim = ndimage.binary_dilation(ndimage.binary_opening(blue, np.ones((9, 9), bool)), iterations=4)
        assert np.count_nonzero(colour_mask(img, "paper") & rim) > 100, j


def test_clock_runs(made):
    _, _, info, meta, frames = made
    b = render_overlay.video_layout(*meta["size"])["title"]
    a, z = frames[0][b.v0:b.v1, b.u0:b.u1].astype(int), frames[-1][b.v0:b.v1, b.u0:b.u1].astype(int)
    diff = np.abs(a - z)
    hh = b.v1 - b.v0
    title, clock_row = diff[: hh // 2].mean(), diff[hh // 2:].mean()
    assert diff.max() > 100                          # the digits changed
    # the title row did not (but for the encoder's ringing around text, measured 3.3 levels)
    assert title < 0.25 * clock_row, (title, clock_row)


def test_duration_is_clamped():
    assert len(render_video.video_frames(80.0)) == 600        # 80 s -> 20 s of video, x4
    assert len(render_video.video_frames(2.0)) == 300         # 2 s -> 10 s, slowed x0.2
    with pytest.raises(ValueError, match="t_end"):
        render_video.video_frames(0.0)


def test_size_and_elevation_are_checked(made, tmp_path):
    track, _, _, _, _ = made
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    solid = [render.Actor(track, render_scene.MUJOCO_COLOUR, "x", ghost=False)]
    with pytest.raises(ValueError, match="multiples of 16"):
        render.video(m, solid, tmp_path / "v.mp4", 1.0, p.r, size=(1000, 720))
    with pytest.raises(ValueError, match="elevation is 10"):
        render.video(m, solid, tmp_path / "v.mp4", 1.0, p.r, elevation=10.0)
    with pytest.raises(ValueError, match="dash"):
        render.Actor(track, render_scene.MUJOCO_COLOUR, "x", dash=(0.01, -1.0))
    assert not list(tmp_path.iterdir())


def _recorded(R: np.ndarray) -> tuple[float, float, float]:
    """(alpha, pitch, roll) as diffbot_mj.simulation records them from a chassis rotation matrix."""
    hx, hy = R[0, 0], R[1, 0]
    return math.atan2(hy, hx), math.atan2(R[2, 0], R[2, 2]), math.atan2(R[2, 1], R[2, 2])


@pytest.mark.parametrize("pitch", [0.0, 0.4, 1.4, 1.8, 2.9, -2.5])
def test_a_somersault_is_drawn_the_way_it_turned(pitch):
    # the robot of real parts pitches past the vertical in fig9: heading and roll are recorded against
    # a nose that points backwards; the render undoes that
    p = analytic.PAPER
    m = build_model(p).model
    psi, roll = 0.7, 0.05
    q = np.empty(4)
    R = np.empty(9)
    qz = np.array([math.cos(psi / 2), 0, 0, math.sin(psi / 2)])
    qy = np.array([math.cos(-pitch / 2), 0, math.sin(-pitch / 2), 0])     # nose up: about -y
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    t = np.empty(4)
    mujoco.mju_mulQuat(t, qz, qy)
    mujoco.mju_mulQuat(q, t, qx)
    mujoco.mju_quat2Mat(R, q)
    a, pr, rr = _recorded(R.reshape(3, 3))
    row = np.zeros(len(render_scene.TRACK_COLUMNS))
    row[[I("alpha"), I("pitch"), I("roll"), I("z_B")]] = a, pr, rr, p.r
    got = render_scene.qpos_from_row(m, row, p.r)[3:7]
    G = np.empty(9)
    mujoco.mju_quat2Mat(G, got)
    assert np.allclose(G, R, atol=1e-9), (pitch, G.reshape(3, 3), R.reshape(3, 3))


def test_any_experiment_is_one_command_away(tmp_path):
    """``diffbot compare --scenario NAME --video [SECONDS]``: the chase video, its poster and the still
    (open loop: fig8, which the main job renders no video of; a closed loop: step_v, its reference the ghost)."""
    from diffbot_run import run_in_process

    r = run_in_process(["compare", "--scenario", "fig8", "--video", "2", "--no-log", "--out", "o"], tmp_path)
    assert r.returncode == 0, r
    out = tmp_path / "o"
    for f in ("fig8_chase.mp4", "fig8_chase.png", "fig8_topdown.png"):
        assert (out / f).stat().st_size > 0 and f"o/{f}" in r.stdout, (f, r.stdout)
    meta, frames = read_video(out / "fig8_chase.mp4")
    assert tuple(meta["size"]) == render_video.VIDEO_SIZE and len(frames) == 60, meta
    boxes = list(render_overlay.video_layout(*meta["size"]).values())
    for j in range(30, 60, 10):
        rep = frame_report(frames[j], boxes, ("rigid", "paper"))
        assert rep.robot_span >= 0.25 and rep.uncovered >= 0.5, (j, rep)
        assert all(px >= TRAIL_MIN_PX for px in rep.trail_px.values()), (j, rep)
    r = run_in_process(["compare", "--scenario", "step_v", "--video", "1", "--no-log", "--out", "c"], tmp_path)
    assert r.returncode == 0, r
    meta, frames = read_video(tmp_path / "c" / "step_v_chase.mp4")
    assert len(frames) == 30 and frame_report(frames[-1], boxes, ("reference",)).robot_span >= 0.25
