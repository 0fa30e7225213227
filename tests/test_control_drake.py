"""The designed controller in the loop with the Drake robot (diffbot_mj.drake._closedloop).

Measured (Drake 1.51.1, SAP, paper world, step_v, first 2 s; ``convergence(STEP_V, dt=1e-3, t_end=2)``,
the reference the rigid model's closed loop at dt): every signal's error halves with dt (observed
order 1.006 ... 1.007: i_L 5.88e-4 -> 2.93e-4, omega_L 1.73e-4 -> 8.62e-5, v_B 1.74e-4 -> 8.64e-5 of
its peak; B's path 14.9 -> 7.5 um), and the two-level extrapolation 2 y(dt/2) - y(dt) leaves
<= 2.87e-6 (i_L; v_B 8.3e-7) and 3.1e-8 m on B's path. The tolerances below are those measurements
with a margin of ~3 (order within 0.1 of 1; extrapolated <= 1e-5 of each peak, <= 1e-7 m), which the
issue's closed-loop targets (1e-4 of each peak, 0.5 mm) contain with room. omega_B is zero by symmetry
on this straight line (<= 3e-15 of the wheel-speed scale: rounding) and has no order.
Beyond ~6 s SAP stalls near the steady state (docs/limits.md section 10; 6.45 s at dt = 1 ms), which
this window avoids. Cost: ~4 s for the three runs, ~4 s for the CLI run at dt = 10 ms.
"""

from __future__ import annotations

import json

import pytest

from analytic import PAPER
from analytic.scenarios import CLOSED_LOOP_SCENARIOS
from diffbot_mj.cli import main

STEP_V = CLOSED_LOOP_SCENARIOS["step_v"]
T_END = 2.0


@pytest.fixture(scope="module")
def conv():
    pytest.importorskip("pydrake")
    from diffbot_mj.drake._closedloop import convergence

    return convergence(STEP_V, PAPER, dt=1e-3, t_end=T_END)


def test_drake_closed_loop_is_first_order_and_extrapolates_to_the_rigid_closed_loop(conv):
    for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "path"):
        assert abs(conv[s]["order"] - 1.0) < 0.1, (s, conv[s])
        assert conv[s]["extrapolated"] < conv[s]["fine"] < conv[s]["coarse"], (s, conv[s])
    for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B"):
        assert conv[s]["extrapolated"] <= 1e-5, (s, conv[s])
    assert conv["path"]["extrapolated"] <= 1e-7, conv["path"]
    assert conv["omega_B"]["coarse"] <= 1e-12, conv["omega_B"]       # straight: zero up to rounding


def test_compare_runs_drake_beside_mujoco(tmp_path):
    pytest.importorskip("pydrake")
    out = tmp_path / "c"
    assert main(["compare", "--scenario", "step_v", "--simulators", "mujoco,drake", "--dt", "0.01", "--no-log",
                 "--out", str(out)]) == 0
    cl = json.loads((out / "metrics.json").read_text())["closed_loop"]
    assert set(cl["models"]) == {"mujoco", "rigid", "paper", "drake"}
    r = cl["drake_vs"]["rigid"]
    # first order: at dt = 10 ms ~10 x the 1.74e-4 measured at 1 ms on v_B (measured 1.36e-3, at t = 0.42 s)
    assert 0 < r["signals"]["v_B"]["max_rel"] < 3e-3, r["signals"]["v_B"]
    assert (out / "controller_drake.csv").exists()
    assert json.loads((out / "manifest.json").read_text())["simulators"] == ["mujoco", "drake"]
