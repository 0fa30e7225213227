"""The closed-loop log: /reference, /odometry and the controller's groups in the MCAP (official reader), and
foxglove/diffbot-closed-loop-layout.json (generated; every plotted path exists in such a log). About 3 s."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import analytic
from analytic.closedloop import simulate_closed_loop
from analytic.scenarios import CLOSED_LOOP_SCENARIOS

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "diffbot-closed-loop-layout.json"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from diffbot_mj import mcaplog
    from diffbot_mj.closedloop import simulate_closed_loop as simulate_mujoco
    from diffbot_mj.cli._closedloop import CONTROLLER_GROUPS, CONTROLLER_UNITS, log_trajectories

    sc = CLOSED_LOOP_SCENARIOS["square"]
    mj = simulate_mujoco(sc, analytic.PAPER, t_end=2.0)
    lt = log_trajectories(mj.trajectory, mj.log, 1e-3)
    trajs = {"mujoco": mj.trajectory, **{m: simulate_closed_loop(sc, analytic.PAPER, model=m, t_end=2.0).trajectory
                                         for m in ("rigid", "paper")}, **lt}
    path = tmp_path_factory.mktemp("cl") / "run.mcap"
    mcaplog.write_run(path, trajs, sc.params(analytic.PAPER), {"scenario": sc.name, "dt": 1e-3}, reference="mujoco",
                      solid=("mujoco",), units=CONTROLLER_UNITS, groups={"controller": CONTROLLER_GROUPS},
                      numbers_only=("controller",))
    return mcaplog.read_run(path), mj


def test_the_checked_in_closed_loop_layout_is_the_generated_one():
    from diffbot_mj.mcaplog._layout import closed_loop_layout

    assert json.loads(LAYOUT.read_text()) == closed_loop_layout(), (
        "regenerate: python -m diffbot_mj.mcaplog layout --closed-loop foxglove/diffbot-closed-loop-layout.json")


def test_every_plotted_path_of_the_closed_loop_layout_is_logged(run):
    data, _ = run
    n = 0
    for pid, cfg in json.loads(LAYOUT.read_text())["configById"].items():
        if not pid.startswith("Plot!"):
            continue
        for s in cfg["paths"]:
            group, _, fld = s["value"].rpartition(".")
            assert group in data.numeric, s["value"]
            assert fld in data.numeric[group], s["value"]
            n += 1
    assert n >= 40


def test_reference_and_odometry_are_robots_of_the_log(run):
    data, mj = run
    assert "reference/base_link" in data.transforms and "odometry/base_link" in data.transforms
    assert data.channels["/reference/state"] and data.channels["/odometry/state"]
    err = data.numeric["/error/mujoco_minus_reference.position_m"]
    ref = data.numeric["/reference/state.position_m"]
    assert err["t"][-1] == pytest.approx(2.0)
    # the logged tracking error is truth minus the reference (float32 for the ghost robots: 1e-7 relative)
    assert err["x_B"][-1] == pytest.approx(mj.trajectory["x_B"][-1] - ref["x_B"][-1], abs=1e-7)
    duty = data.numeric["/controller/state.duty_1"]
    k = int(round(duty["t"][50] / 0.01))                       # the sample held at that row
    assert duty["u_L_free"][50] == pytest.approx(mj.col("u_L_free")[k], rel=1e-7)   # float32
    # the controller is numbers only: no frame, nothing in the scene
    assert not any(f.startswith("controller/") for f in data.transforms)


def test_the_run_all_section_in_fast_mode(tmp_path):
    """The main job's "Closed loop" section, fast (3 s steps, 6 s squares; no video): files, report, verdict."""
    from diffbot_mj.closedloop import closed_loop_markdown, run_closed_loop
    from diffbot_mj.mainjob import Progress, Timer

    with Progress(5) as progress:
        sec = run_closed_loop(tmp_path, analytic.PAPER, True, Timer(), progress, renders=None)
    assert not sec.failures, sec.failures
    d = tmp_path / "closed_loop"
    for f in ("steps.png", "square_paths.png", "square_metrics.json", "square_real_metrics.json",
              "step_v_controller.csv"):
        assert (d / f).stat().st_size > 0, f
    md = closed_loop_markdown(sec, tmp_path)
    assert "## Closed loop" in md and "closed_loop/steps.png" in md and "robot of real parts" in md
    # the real robot rears up within the first second (docs/control.md)
    assert sec.metrics["square_real"]["t_tilt_01"] is not None and sec.metrics["square_real"]["t_tilt_01"] < 2.0
    rows = (d / "square_controller.csv").read_text().splitlines()
    assert rows[0].startswith("t,x_ref,y_ref") and len(rows) == 1 + 301     # 6 s: 601 samples, every 2nd
