"""Event definitions: first crossing and first persistent episode, ties, the slip boundary in mu,
the products of inertia in the predicted loads, a robot that tips at rest.

Measured (MuJoCo 4.0.1, RK4): fig9 on the paper world, 20 s: predicted loads against MuJoCo's within
8.1e-5 N (wheels) and 1.6e-4 N (caster) with the robot's I_xz = 7e-6 kg m^2, 2.2e-4 / 4.3e-4 N without.
fig9 real, gear -1, tc = dt = 0.25 ms: MuJoCo's wheels first saturate at 12.25 ms (crossing; the episode
lasts 3.25 ms, shorter than the 5 ms hold), the prediction's at 12 ms.
Cost: ~4 s (a 20 s paper-world run, a 50 ms run at dt = 0.25 ms, prediction-only cases).
"""

from __future__ import annotations

import numpy as np
import pytest

import diffbot_mj
from analytic import PAPER, get_case, get_scenario
from analytic.limits import Event, base_params
from diffbot_mj.comparison import case_scenario
from diffbot_mj.events import first_tie, first_event_status, predict_for
from diffbot_mj.events._onsets import compiled_products
from diffbot_mj.events import events_side_by_side

FIG9 = get_scenario("fig9")


def test_the_products_of_inertia_close_the_paper_world_load_gap():
    p = FIG9.params(PAPER)
    assert compiled_products(p) == pytest.approx((7e-6, 0.0), abs=1e-12)
    tr = diffbot_mj.simulate_scenario(FIG9, PAPER)
    with_ = predict_for(FIG9, PAPER, "paper")
    err = {k: float(np.max(np.abs(with_.normal[:, c] - tr[f"N_{k}"]))) for c, k in enumerate("LPK")}
    # measured 8.1e-5, 8.1e-5, 1.6e-4 N (2.2e-4, 2.2e-4, 4.3e-4 without I_xz): 1.25x the measured maxima
    assert err["L"] < 1.0e-4 and err["P"] < 1.0e-4 and err["K"] < 2.0e-4, err


def test_the_gear_minus_one_saturation_counts_by_its_first_crossing():
    base = base_params("real").replace(gear_sense=-1.0)
    dt = 2.5e-4
    tr = diffbot_mj.simulate_scenario(FIG9, base, dt=dt, t_end=0.05,
                                      model_kwargs={"physics": "real"}, contact_timeconst=dt)
    pred, rows, _ = events_side_by_side(FIG9, base, "real", tr, dt=dt)
    first = [r for r in rows if r.get("first")]
    kinds = {(r["kind"], r["contact"]) for r in first}
    assert ("slip", "left_wheel") in kinds or ("slip", "right_wheel") in kinds, first
    slip = next(r for r in first if r["kind"] == "slip")
    assert slip["predicted_t_first"] == pytest.approx(0.012, abs=1e-3)
    assert slip["mujoco_t_first"] == pytest.approx(0.01225, abs=2.5e-4)
    # the held episode is not the first one in MuJoCo: the saturation ends before the 5 ms hold
    assert slip["mujoco_t"] is None or slip["mujoco_t"] > slip["mujoco_t_first"] + 1e-3
    assert all(r["agrees"] for r in first)
    assert first_event_status(rows) == "agrees"
    assert "peak_demand_predicted" in slip and slip["mu_boundary_predicted"] == pytest.approx(
        slip["peak_demand_predicted"] / 0.999)


def test_near_simultaneous_first_events_are_one_tie():
    ev = [Event("slip", "right_wheel", 0.225), Event("slip", "left_wheel", 0.227), Event("lift_off", "caster", 0.4)]
    assert [(e.contact) for e in first_tie(ev)] == ["right_wheel", "left_wheel"]
    assert first_tie([Event("slip", "right_wheel", 1.0), Event("slip", "left_wheel", 1.03)])[1:] == []


def test_case_c_tips_at_rest_on_real_physics():
    base = base_params("real")
    sc = case_scenario(get_case("C"), base)
    tr = diffbot_mj.simulate_scenario(sc, base, t_end=0.2, model_kwargs={"physics": "real"})
    _, rows, _ = events_side_by_side(sc, base, "real", tr)
    first = [r for r in rows if r.get("first")]
    assert first and all(r.get("tips_at_rest") for r in first)
    assert "tips at rest: the CoG is 15.6 mm outside the support triangle" in first[0]["note"]
    assert first_event_status(rows) == "tips at rest"
    # mid-fall at t = 0 at the contact law (11.93 N on the left wheel alone, not m g = 12.26 N): trusted, the
    # load balance is no test of a robot that tips at rest
    from diffbot_mj.events import contact_trust

    ok, why = contact_trust(tr, sc.params(base))
    assert ok and why.startswith("tips at rest (CoG 15.6 mm outside"), why
