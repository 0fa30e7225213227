"""OSMesa stills: orthographic, not blank, the traces and ghosts where the trajectory says, in the colours
asked for, with a scale bar that measures what it says."""

import numpy as np
import pytest

import analytic
from diffbot_mj import render
from diffbot_mj.render import _overlay as render_overlay
from diffbot_mj.render import _scene as render_scene
from diffbot_mj.robot import build_model

SIZE = 480


@pytest.fixture(scope="module")
def scene():
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    tr = analytic.simulate_scenario("fig10", model="rigid", dt=0.01)
    return p, m, tr


@pytest.fixture(scope="module")
def frame(scene):
    p, m, tr = scene
    track = render.Track.from_trajectory(tr, p)
    q0, q1 = render_scene.qpos_from_row(m, track.data[0], p.r), render_scene.qpos_from_row(m, track.data[-1], p.r)
    traces = [(tr.select(("x_L", "y_L")), render_scene.MUJOCO_COLOUR), (tr.select(("x_P", "y_P")), render_scene.MUJOCO_COLOUR),
              (tr.select(("x_T", "y_T")), render_scene.COG_TRACE)]
    # a ghost 0.6 m beside the final pose, alone on the floor
    qg = q1.copy()
    qg[0] += 0.6
    img, proj = render.topdown(m, q0, q1, traces, width=SIZE, height=SIZE, ghosts=[(qg, render_scene.RIGID_COLOUR)])
    return tr, img, proj, qg


def near_pixels(img, uv, radius=2):
    u, v = int(round(uv[0])), int(round(uv[1]))
    return img[max(v - radius, 0):v + radius + 1, max(u - radius, 0):u + radius + 1].reshape(-1, 3).astype(int)


def away_from_robot(tr, k, dist=0.08):
    """Trace samples more than ``dist`` [m] from the start and final positions of B (the robot covers those)."""
    for j in (0, -1):
        if np.hypot(tr["x_B"][k] - tr["x_B"][j], tr["y_B"][k] - tr["y_B"][j]) < dist:
            return False
    return True


def test_not_blank(frame):
    _, img, _, _ = frame
    assert img.shape == (SIZE, SIZE, 3)
    assert img.std() > 20
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50


@pytest.mark.parametrize("which,channel", [("L", 2), ("P", 2), ("T", 0)])
def test_traces_where_the_trajectory_says(frame, which, channel):
    tr, img, proj, _ = frame
    ks = [k for k in range(0, len(tr.t), 97) if away_from_robot(tr, k)]
    assert len(ks) > 40
    pts = np.column_stack([tr[f"x_{which}"][ks], tr[f"y_{which}"][ks], np.full(len(ks), 0.002)])
    hits = 0
    for uv in proj(pts):
        px = near_pixels(img, uv)
        dom = px[:, channel] - np.delete(px, channel, axis=1).max(axis=1)
        hits += bool(np.any((px[:, channel] > 180) & (dom > 100)))
    # Traces cross each other (and the CoG trace runs between the wheel traces):
    # allow 10 % of the samples to be covered by another trace.
    assert hits >= 0.9 * len(ks), (hits, len(ks))


@pytest.mark.parametrize("which,rgba", [("L", render_scene.MUJOCO_COLOUR), ("T", render_scene.COG_TRACE)])
def test_trace_colour_is_the_colour_asked_for(frame, which, rgba):
    # The lights' gain is divided out (render._scene.light_gain): the trace pixel nearest the requested colour
    # near a sample. Budget: 8-bit rounding of the divided colour (1) and of the rendered pixel (1).
    # Measured: median 1 (L) and 0.75 (T), 90th percentile 2; without the division 71 and 38 (saturated).
    tr, img, proj, _ = frame
    want = np.array(rgba[:3]) * 255
    ks = [k for k in range(0, len(tr.t), 97) if away_from_robot(tr, k)]
    pts = np.column_stack([tr[f"x_{which}"][ks], tr[f"y_{which}"][ks], np.full(len(ks), 0.002)])
    errs = []
    for uv in proj(pts):
        px = near_pixels(img, uv, radius=1)
        errs.append(np.min(np.max(np.abs(px - want), axis=1)))
    assert np.median(errs) <= 2, np.percentile(errs, [50, 90])


def test_ghost_where_its_pose_says(frame):
    _, img, proj, qg = frame
    uv = proj(np.array([[qg[0], qg[1], 0.05]]))[0]
    px = near_pixels(img, uv, radius=4).mean(axis=0)
    # a 45 % orange shell over the floor's grey (R = G = B): red leads blue by 0.45 * 255 at least in part
    assert px[0] - px[2] > 40, px


def test_background_away_from_traces(frame):
    tr, img, proj, _ = frame
    # The frame's corners lie in the 15 % margin around everything drawn: floor, no trace colour.
    for v, u in ((5, 5), (5, SIZE - 6), (SIZE - 6, 5), (SIZE - 6, SIZE - 6)):
        px = near_pixels(img, (u, v))
        assert np.all(np.abs(px[:, 2] - px[:, 0]) < 40) and np.all(np.abs(px[:, 0] - px[:, 1]) < 40)
    # and the projection of a corner-region world point lands there
    uv = proj(np.array([[tr["x_L"].min() - 0.5, tr["y_L"].min() - 0.5, 0.0]]))[0]
    assert uv[0] < 0 and uv[1] > SIZE


def test_projection_is_orthographic_top_down(frame):
    _, _, proj, _ = frame
    assert proj.orthographic
    # The image's x axis is world +x and its row axis world -y (top view, +y up), one scale for both,
    # and height does not move a point (orthographic).
    a, b = proj(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))
    c = proj(np.array([[0.0, 0.1, 0.0]]))[0]
    h = proj(np.array([[0.0, 0.0, 0.3]]))[0]
    assert b[0] > a[0] and abs(b[1] - a[1]) < 1e-6
    assert c[1] < a[1] and abs(c[0] - a[0]) < 1e-6
    assert abs((b[0] - a[0]) - (a[1] - c[1])) < 1e-6
    assert np.allclose(h, a, atol=1e-6)
    assert abs(proj.metres_per_pixel() - 0.1 / (b[0] - a[0])) < 1e-12


def test_scale_bar_measures_what_it_says(frame):
    tr, img, proj, _ = frame
    legend = [("MuJoCo", render_scene.MUJOCO_COLOUR), ("CoG", render_scene.COG_TRACE)]
    pts = np.column_stack([tr["x_L"], tr["y_L"], np.zeros(len(tr.t))])
    out, ov = render_overlay.annotate(img, proj, legend, scale_bar=True, avoid=proj(pts))
    assert out.shape == img.shape and len(ov.boxes) == 1
    box = ov.boxes[0]
    # the legend sits where no trace point is
    assert not box.contains(proj(pts)).any()
    # outside its box the frame is untouched
    mask = np.ones(img.shape[:2], bool)
    mask[box.v0:box.v1, box.u0:box.u1] = False
    assert np.array_equal(out[mask], img[mask])
    # the bar: the longest run of black pixels in a row of the box, its length in metres by the projector
    sub = out[box.v0:box.v1, box.u0:box.u1].astype(int)
    black = np.all(sub < 30, axis=2)
    run = max(_longest_run(row) for row in black)
    assert ov.scale_m in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
    # +-1 pixel: the bar's ends are rounded to the pixel grid
    assert abs(run * proj.metres_per_pixel() - ov.scale_m) <= proj.metres_per_pixel() * 1.01, (run, ov)
    # a quarter of the width at most, more than a tenth
    assert 0.1 * SIZE < run <= 0.25 * SIZE + 1


def _longest_run(row):
    best = cur = 0
    for x in row:
        cur = cur + 1 if x else 0
        best = max(best, cur)
    return best


@pytest.mark.parametrize("target,want", [(0.37, 0.2), (1.0, 1.0), (0.099, 0.05), (7.3, 5.0), (0.0123, 0.01)])
def test_nice_length(target, want):
    assert render_overlay.nice_length(target) == pytest.approx(want)


def test_scale_bar_needs_an_orthographic_frame():
    proj = render_scene.Projector(np.zeros(3), np.array([0, 0, -1.0]), np.array([0, 1.0, 0]), np.array([1.0, 0, 0]),
                            0.01, -0.004, 0.004, 0.0, 64, 64, orthographic=False)
    with pytest.raises(ValueError, match="orthographic"):
        render_overlay.annotate(np.zeros((64, 64, 3), np.uint8), proj, [], scale_bar=True)


def test_track_rejects_bad_data():
    with pytest.raises(ValueError, match="shape"):
        render.Track(np.zeros((3, 4)))
    d = np.zeros((3, len(render_scene.TRACK_COLUMNS)))
    with pytest.raises(ValueError, match="time must increase"):
        render.Track(d)
