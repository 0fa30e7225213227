"""MP4 videos: read back with imageio-ffmpeg's own ffmpeg, 1280x720 at 30 frames per second for the
duration asked; in sampled frames the trails are where the trajectory says (and not yet where it goes),
the ghost is there in its colour, and the clock runs."""

import numpy as np
import pytest

import analytic
from diffbot_mj import render
from diffbot_mj.robot import build_model
from video import read_video

T_END = 12.0          # simulated [s]: fig10's first 12 s
SHIFT = 0.7           # the ghost's copy of the path runs this far [m] beside the solid robot's


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    tr = analytic.simulate_scenario("fig10", model="rigid", dt=0.01)
    n = int(round(T_END / 0.01)) + 1
    track = render.Track.from_trajectory(analytic.Trajectory(tr.data[:n], tr.columns, tr.meta), p)
    d = track.data.copy()
    for c in ("x_B", "x_L", "x_P", "x_K", "x_T"):
        d[:, render.TRACK_COLUMNS.index(c)] += SHIFT
    ghost = render.Track(d)
    actors = [render.Actor(track, render.MUJOCO_COLOUR, "solid", ghost=False, trail_px=9),
              render.Actor(ghost, render.RIGID_COLOUR, "ghost", trail_px=5)]
    path = tmp_path_factory.mktemp("video") / "v.mp4"
    info = render.video(m, actors, path, T_END, p.r, title="test")
    meta, frames = read_video(path)
    return track, ghost, info, meta, frames


def test_file_is_what_was_asked(made):
    _, _, info, meta, frames = made
    assert info.path.is_file() and not list(info.path.parent.glob("*.part*"))
    assert tuple(meta["size"]) == (1280, 720) == render.VIDEO_SIZE
    assert meta["fps"] == 30 == render.VIDEO_FPS
    # 12 s of simulated time is shorter than the 10 s minimum? no: it lies in [10, 20] s and plays at x1
    assert len(info.frame_t) == len(frames) == 360
    assert meta["duration"] == pytest.approx(360 / 30, abs=1 / 30)
    assert "h264" in meta["codec"]
    assert info.frame_t[0] == 0 and info.frame_t[-1] == pytest.approx(T_END)


def test_frames_from_the_file_match_the_render(made):
    # the poster is the last frame as rendered; H.264 at crf 20 keeps it within a few levels on average
    _, _, info, _, frames = made
    err = np.abs(frames[-1].astype(int) - info.poster.astype(int))
    # measured: mean 0.96 levels, 99th percentile 7 (edges of the checker and the text); 3 leaves room
    # for another x264 build's rate control
    assert err.mean() < 3, err.mean()


def _dominant(px, channel):
    return px[:, channel] - np.delete(px, channel, axis=1).max(axis=1)


def _near(img, uv, r):
    u, v = int(round(uv[0])), int(round(uv[1]))
    return img[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1].reshape(-1, 3).astype(int)


@pytest.mark.parametrize("j", [200, 280, 359])
@pytest.mark.parametrize("who,channel", [("solid", 2), ("ghost", 0)])
def test_trails_where_the_trajectory_says(made, j, who, channel):
    track, ghost, info, _, frames = made
    tr = track if who == "solid" else ghost
    rows = tr.at(info.frame_t)
    img = frames[j]
    robots = rows[j, [1, 2]]                        # B now: the robots cover their trails there
    hits, tried = 0, 0
    for k in range(0, j - 5, 3):
        for wheel in ("L", "P"):
            xy = rows[k, [render.TRACK_COLUMNS.index(f"x_{wheel}"), render.TRACK_COLUMNS.index(f"y_{wheel}")]]
            other = robots + [SHIFT if who == "solid" else -SHIFT, 0]
            if min(np.hypot(*(xy - robots)), np.hypot(*(xy - other))) < 0.15:
                continue
            uv = info.projector(np.array([[xy[0], xy[1], 0.002]]))[0]
            if any(b.contains(uv[None]).any() for b in info.overlay.boxes):
                continue
            tried += 1
            hits += bool(np.any(_dominant(_near(img, uv, 2), channel) > 80))
    assert tried > 20
    # the two wheels' trails cross the caster's and each other's: 10 % may be covered
    assert hits >= 0.9 * tried, (hits, tried)


def test_trails_not_yet_where_the_robot_goes(made):
    track, _, info, _, frames = made
    rows = track.at(info.frame_t)
    j = 120
    img = frames[j]
    drawn = np.vstack([rows[:j + 1, [render.TRACK_COLUMNS.index(f"x_{w}"), render.TRACK_COLUMNS.index(f"y_{w}")]]
                       for w in "LPK"])
    later, blue = 0, 0
    for k in range(j + 30, len(rows), 2):
        xy = rows[k, [render.TRACK_COLUMNS.index("x_L"), render.TRACK_COLUMNS.index("y_L")]]
        # far from everything drawn so far and from the robot now
        if np.min(np.hypot(*(drawn - xy).T)) < 0.03 or np.hypot(*(xy - rows[j, [1, 2]])) < 0.25:
            continue
        uv = info.projector(np.array([[xy[0], xy[1], 0.002]]))[0]
        later += 1
        blue += bool(np.any(_dominant(_near(img, uv, 2), 2) > 80))
    assert later > 10 and blue == 0, (later, blue)


def test_ghost_in_its_colour(made):
    _, ghost, info, _, frames = made
    rows = ghost.at(info.frame_t)
    for j in (0, 200, 359):
        uv = info.projector(np.array([[rows[j, 1], rows[j, 2], 0.05]]))[0]
        px = _near(frames[j], uv, 5).mean(axis=0)
        # a 30 % orange shell over the grey floor and the robot's own colours: red leads blue
        assert px[0] - px[2] > 25, (j, px)


def test_clock_runs(made):
    _, _, info, _, frames = made
    clock = [b for b in info.overlay.boxes if b.u0 < 40 and b.v0 < 40]
    assert len(clock) == 1
    b = clock[0]
    a, z = frames[0][b.v0:b.v1, b.u0:b.u1].astype(int), frames[-1][b.v0:b.v1, b.u0:b.u1].astype(int)
    diff = np.abs(a - z)
    h = b.v1 - b.v0
    title, clock_row = diff[: h // 2].mean(), diff[h // 2:].mean()
    assert diff.max() > 100                          # the digits changed
    # the title row did not (but for the encoder's ringing around text, measured 3.3 levels)
    assert title < 0.25 * clock_row, (title, clock_row)


def test_duration_is_clamped():
    assert len(render.video_frames(80.0)) == 600        # 80 s -> 20 s of video, x4
    assert len(render.video_frames(2.0)) == 300         # 2 s -> 10 s, slowed x0.2
    with pytest.raises(ValueError, match="t_end"):
        render.video_frames(0.0)


def test_size_must_fit_macroblocks(made, tmp_path):
    track, _, _, _, _ = made
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    with pytest.raises(ValueError, match="multiples of 16"):
        render.video(m, [render.Actor(track, render.MUJOCO_COLOUR, "x", ghost=False)], tmp_path / "v.mp4",
                     1.0, p.r, size=(1000, 720))
    assert not list(tmp_path.iterdir())
