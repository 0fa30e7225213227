"""One speed bound: the runner's runaway stop (and the closed loop's) and the sweep's jump check both scale
:func:`diffbot_mj.simulation.speed_bound`, the fastest speed of B the robot's physics explains."""

from __future__ import annotations

import math

import numpy as np
import pytest

import analytic
from analytic import PAPER
from diffbot_mj.simulation import RUNAWAY_MARGIN, first_anomaly, speed_bound


def test_the_bound_is_the_no_load_rim_speed_plus_a_fall_from_the_wheel_radius():
    p = PAPER
    rim = p.U_0 / p.K * p.r_G
    assert speed_bound(p) == rim + math.sqrt(2 * p.g * p.r)
    # the motors at full duty on both wheels: the steady speed of B stays below the no-load rim speed
    v = analytic.steady_state(p, 1.0, 1.0, model="rigid")["v_B"]
    assert 0.5 * rim < v < rim < speed_bound(p)
    # a stronger supply raises the bound with the rim speed
    assert speed_bound(p.replace(U_0=2 * p.U_0)) - speed_bound(p) == pytest.approx(rim, rel=1e-12)


def test_the_runaway_stop_fires_just_above_its_margin_times_the_bound_and_not_below():
    """first_anomaly (the runner's check on every recorded chunk) at the limit the runner gives it."""
    vmax = RUNAWAY_MARGIN * speed_bound(PAPER)
    nq, nv, na, o_qvel = 7, 6, 2, 1 + 7
    t = np.arange(1, 11) * 1e-3
    states = np.zeros((10, 1 + nq + nv + na))
    states[:, 0] = t
    states[:, o_qvel] = 0.999 * vmax
    assert first_anomaly(states, t, o_qvel, vmax, nq, nv, na) == (None, None, None)
    states[6, o_qvel + 1] = -1.001 * vmax
    j, cause, why = first_anomaly(states, t, o_qvel, vmax, nq, nv, na)
    assert j == 6 and cause == "diverged" and f"exceeds {vmax:.3g} m/s" in why and f"{RUNAWAY_MARGIN:g}x the fastest speed" in why
