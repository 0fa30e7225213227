"""OSMesa renders: not blank, and the traces are where the trajectory says."""

import numpy as np
import pytest

import analytic
from diffbot_mj import render
from diffbot_mj._model import build_model


@pytest.fixture(scope="module")
def frame():
    p = analytic.get_scenario("fig10").params()
    m = build_model(p).model
    tr = analytic.simulate_scenario("fig10", model="rigid", dt=0.01)
    q0, q1 = render.qpos_from_pose(m, tr, 0, p), render.qpos_from_pose(m, tr, -1, p)
    traces = [(tr.select(("x_L", "y_L")), render.MUJOCO_TRACE), (tr.select(("x_P", "y_P")), render.MUJOCO_TRACE),
              (tr.select(("x_T", "y_T")), render.COG_TRACE)]
    img, proj = render.topdown(m, q0, q1, traces, width=480, height=480)
    return tr, img, proj


def near_pixels(img, uv, radius=2):
    u, v = int(round(uv[0])), int(round(uv[1]))
    return img[max(v - radius, 0):v + radius + 1, max(u - radius, 0):u + radius + 1].reshape(-1, 3).astype(int)


def away_from_robot(tr, k):
    """Trace samples more than 0.08 m from the start and final positions of B (the robot covers those)."""
    for j in (0, -1):
        if np.hypot(tr["x_B"][k] - tr["x_B"][j], tr["y_B"][k] - tr["y_B"][j]) < 0.08:
            return False
    return True


def test_not_blank(frame):
    _, img, _ = frame
    assert img.shape == (480, 480, 3)
    assert img.std() > 20
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50


@pytest.mark.parametrize("which,channel", [("L", 2), ("P", 2), ("T", 0)])
def test_traces_where_the_trajectory_says(frame, which, channel):
    tr, img, proj = frame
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


def test_background_away_from_traces(frame):
    tr, img, proj = frame
    # The frame's corners lie in the 15 % margin around everything drawn: floor, no trace colour.
    for v, u in ((5, 5), (5, 474), (474, 5), (474, 474)):
        px = near_pixels(img, (u, v))
        assert np.all(np.abs(px[:, 2] - px[:, 0]) < 40) and np.all(np.abs(px[:, 0] - px[:, 1]) < 40)
    # and the projection of a corner-region world point lands there
    uv = proj(np.array([[tr["x_L"].min() - 0.5, tr["y_L"].min() - 0.5, 0.0]]))[0]
    assert uv[0] < 0 and uv[1] > 480


def test_projection_matches_the_camera_geometry(frame):
    tr, img, proj = frame
    # The image's x axis is world +x and its row axis world -y (top view, +y up).
    a, b = proj(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))
    c = proj(np.array([[0.0, 0.1, 0.0]]))[0]
    assert b[0] > a[0] and abs(b[1] - a[1]) < 1e-6
    assert c[1] < a[1] and abs(c[0] - a[0]) < 1e-6
