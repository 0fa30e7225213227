"""The real-physics video's second simulator: Drake's run of the same experiment in the render worker, and
the video without it (and the report saying so) when Drake is not installed."""

import numpy as np
import pytest

import analytic
from analytic.conventions import DEFAULT_INTEGRATOR
from analytic.limits import REAL_DEFAULTS
from diffbot_mj import render
from diffbot_mj.mainjob import _holds as holds
from diffbot_mj import drake as drake_sim
from diffbot_mj.render import _scene as render_scene

REAL = analytic.PAPER.replace(**REAL_DEFAULTS)


def _missing():
    raise drake_sim.DrakeMissing(drake_sim.INSTALL_HINT)


def test_without_drake_there_is_no_track_and_a_note(monkeypatch):
    monkeypatch.setattr(drake_sim, "require_drake", _missing)
    track, notes = holds.drake_track("fig9", REAL, 1e-3, 0.05)
    assert track is None
    assert len(notes) == 1 and "second simulator is missing" in notes[0] and "pip install" in notes[0], notes


def test_drakes_track_records_the_tilt():
    pytest.importorskip("pydrake")
    track, notes = holds.drake_track("fig9", REAL, 1e-3, 0.1)
    assert notes == []
    t = track.col("t")
    assert t[0] == 0 and t[-1] == pytest.approx(0.1)
    # the pose is finite throughout (a contact point is NaN while off the floor: its trail stops there)
    pose = [render_scene.TRACK_COLUMNS.index(c) for c in ("x_B", "y_B", "alpha", "z_B", "pitch", "roll")]
    assert np.all(np.isfinite(track.data[:, pose]))
    # the rotors' reaction lifts the caster: Drake's robot pitches nose up (measured: from 1.2 mrad at rest on
    # its compliant contacts to 4.3 mrad at 0.1 s); a flat track would have pitch 0 throughout
    pitch = track.col("pitch")
    assert pitch[-1] - pitch[0] > 1e-3 and np.all(np.diff(pitch) >= 0), pitch


def test_the_worker_renders_the_video_without_drake_and_says_so(monkeypatch, tmp_path):
    monkeypatch.setattr(drake_sim, "require_drake", _missing)
    tr = analytic.simulate(REAL, 1.0, 1.0, 0.5, dt=1e-3, model="paper")
    job = render.RenderJob("x_real", tmp_path, {"mujoco": render.Track.from_trajectory(tr, REAL)}, REAL, 1e-3,
                           DEFAULT_INTEGRATOR, 0.5, video_seconds=(1.0, 1.0), physics="real", still=False)
    r = holds.render_real_video(job, "fig9", REAL)
    assert r.drawn == ("mujoco",) and r.frames == 30 and (tmp_path / "x_real_chase.mp4").is_file()
    assert any("second simulator is missing" in n for n in r.notes), r.notes
    md = holds.holds_markdown(holds.HoldsResult([holds.RealRun("fig9", 0.5, [], "", [], [], r.images, [r])],
                                                {}, []), tmp_path)
    assert "second simulator is missing" in md and "Drake's robot" not in md


def test_a_diverged_or_stalled_drake_run_is_named(monkeypatch):
    # Drake's own run, its record marked as a divergence and a SAP stall would mark it (drake_sim.simulate_drake)
    pytest.importorskip("pydrake")
    real = drake_sim.simulate_drake

    def marked(*a, **kw):
        tr = real(*a, **kw)
        tr.meta.update(diverged_at=0.015, diverged_why="non-finite state", stalled_at=0.01)
        return tr

    monkeypatch.setattr(drake_sim, "simulate_drake", marked)
    track, notes = holds.drake_track("fig9", REAL, 1e-3, 0.02)
    assert track is not None and len(notes) == 2, notes
    assert "diverged at t = 0.015 s (non-finite state)" in notes[0] and "stalled from t = 0.01 s" in notes[1]


def test_a_drake_run_that_fails_leaves_the_video_without_it_and_says_why(monkeypatch):
    # pydrake's own error (its solver or a model it refuses) must not reach run-all as "rendering failed ...
    # it needs OSMesa": the video is made without Drake and the note names Drake's error
    monkeypatch.setattr(drake_sim, "require_drake", lambda: None)

    def fails(*a, **kw):
        raise RuntimeError("SAP: the solver did not converge")

    monkeypatch.setattr(drake_sim, "simulate_drake", fails)
    track, notes = holds.drake_track("fig9", REAL, 1e-3, 0.02)
    assert track is None and len(notes) == 1, notes
    assert "Drake's run failed (RuntimeError: SAP: the solver did not converge)" in notes[0]
