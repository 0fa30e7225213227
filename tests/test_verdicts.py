"""Event verdicts from two simulators and the prediction (diffbot_mj.verdicts).

Measured (fig9, physics real, contact law, first 0.1 s; the full study is
``benchmarks/bench_drake_events.py``): the prediction's first event is the caster's lift-off at
18.0 ms; at the law MuJoCo and Drake both lift it at 65.0 ms (converged: dt 1 ms and 0.5 ms agree);
over the stiffness sweep x1, 3, 10, 30, 100 MuJoCo gives 65.0, 43.75, 25.0, 24.75, 10.6 ms and
Drake 64.75, 43.5, 25.5, 21.25, 14.0 ms: label contact-dependent.
Cost: the label logic is pure (< 0.1 s); the integration test ~4 s (two stiffnesses, 0.08 s).
"""

from __future__ import annotations

import pytest

from analytic import get_scenario
from analytic.limits import Event, base_params
from diffbot_mj.verdicts import approaches, label_of, same_event

PRED = Event("lift_off", "caster", 0.018)


def _law(t, kind="lift_off", contact="caster", converged=True, dt=5e-4):
    return {"converged": converged, "dt": dt, "event": None if t is None else {"kind": kind, "contact": contact, "t": t}}


def _curve(*ts):
    return [{"scale": s, **_law(t)} for s, t in zip((1, 3, 10, 30, 100), ts)]


def test_same_event_uses_max_5ms_2pc():
    assert same_event(Event("slip", "left_wheel", 1.0), Event("slip", "left_wheel", 1.019))
    assert not same_event(Event("slip", "left_wheel", 1.0), Event("slip", "left_wheel", 1.03))
    assert same_event(Event("slip", "left_wheel", 0.01), Event("slip", "left_wheel", 0.0149))
    assert not same_event(Event("slip", "left_wheel", 0.01), Event("slip", "right_wheel", 0.01))


def test_labels():
    agree = {"mujoco": _law(0.019), "drake": _law(0.0185)}
    assert label_of(PRED, agree, {})[0] == "physics"
    both_late = {"mujoco": _law(0.065), "drake": _law(0.06475)}
    curves = {"mujoco": _curve(0.065, 0.044, 0.025, 0.0247, 0.0106), "drake": _curve(0.065, 0.0435, 0.0255, 0.021, 0.014)}
    assert label_of(PRED, both_late, curves)[0] == "contact-dependent"
    flat = {s: _curve(0.065, 0.064, 0.066, 0.065, 0.065) for s in curves}
    assert label_of(PRED, both_late, flat)[0] == "model-disagrees"
    split = {"mujoco": _law(0.065), "drake": _law(0.030)}
    lab, note = label_of(PRED, split, {"mujoco": flat["mujoco"], "drake": curves["drake"]})
    assert lab == "simulators-disagree" and "drake approaches the prediction" in note
    lab, note = label_of(PRED, {"mujoco": _law(0.065), "drake": _law(0.06, converged=False)}, curves)
    assert lab == "unresolved" and "drake not converged" in note
    lab, note = label_of(PRED, {"mujoco": _law(0.065)}, {})
    assert lab == "converged" and "second opinion (Drake) is missing" in note
    assert not approaches(flat["mujoco"], PRED) and approaches(curves["drake"], PRED)


def test_fig9_real_first_event_is_contact_dependent():
    pytest.importorskip("pydrake")
    from diffbot_mj.verdicts import event_verdict

    v = event_verdict(get_scenario("fig9"), base_params("real"), t_end=0.08, dt=1e-3, scales=(1.0, 10.0),
                      curve_dt=5e-4)
    assert (v["prediction"]["kind"], v["prediction"]["contact"]) == ("lift_off", "caster")
    assert v["prediction"]["t"] == pytest.approx(0.018)
    for s in ("mujoco", "drake"):
        assert v["law"][s]["converged"]
        assert v["law"][s]["event"]["t"] == pytest.approx(0.065, abs=1e-3)
        assert v["stiffness_curve"][s][1]["event"]["t"] == pytest.approx(0.025, abs=1.5e-3)
    assert v["label"] == "contact-dependent"


def test_without_drake_the_verdict_is_mujoco_s_and_says_so(monkeypatch):
    import sys

    from diffbot_mj.verdicts import event_verdict

    monkeypatch.setitem(sys.modules, "pydrake", None)
    v = event_verdict(get_scenario("fig9"), base_params("real"), t_end=0.08, dt=1e-3, scales=(1.0,))
    assert v["label"] == "converged" and v["second_opinion"].startswith("missing: Drake is not installed")
    assert set(v["law"]) == {"mujoco"}
