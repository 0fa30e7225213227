"""Event verdicts from two simulators and the prediction (diffbot_mj.experiment).

Measured (fig9, physics real, contact law, from rest, first 0.1 s; the full study is
``benchmarks/bench_drake_events.py``): the prediction's first event is the caster's lift-off at
18.0 ms; at the law MuJoCo and Drake lift it at 65.0 and 64.5 ms (converged: dt 1 ms and 0.5 ms agree);
over the stiffness sweep x1, 3, 10, 30, 100 MuJoCo gives 64.75, 42.75, 28.0, 19.62, 13.88 ms and
Drake 64.5, 42.75, 28.0, 19.5, 14.0 ms: label contact-dependent.
Cost: the label logic is pure (< 0.1 s); the integration test ~4 s (two stiffnesses, 0.08 s).
"""

from __future__ import annotations

import pytest

from analytic import get_scenario
from analytic.limits import Event, base_params
from diffbot_mj.experiment._converge import same_event
from diffbot_mj.experiment._verdict import approaches, label_of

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
    from diffbot_mj.experiment import event_verdict

    v = event_verdict(get_scenario("fig9"), base_params("real"), t_end=0.08, dt=1e-3, scales=(1.0, 10.0),
                      curve_dt=5e-4)
    assert (v["prediction"]["kind"], v["prediction"]["contact"]) == ("lift_off", "caster")
    assert v["prediction"]["t"] == pytest.approx(0.018)
    for s in ("mujoco", "drake"):
        assert v["law"][s]["converged"]
        assert v["law"][s]["event"]["t"] == pytest.approx(0.065, abs=1e-3)
        assert v["stiffness_curve"][s][1]["event"]["t"] == pytest.approx(0.028, abs=1.5e-3)
    assert v["label"] == "contact-dependent"
    # every event in the window labelled from the same runs: the caster's lift-off as the first one; the
    # predicted tip (18 ms) needs its 50 ms hold, which neither simulator's 65 ms lift-off completes in 0.08 s
    ev = {(e["kind"], e["contact"]): e for e in v["events"]}
    assert ev[("lift_off", "caster")]["label"] == "contact-dependent"
    assert (ev[("lift_off", "caster")]["mujoco_t"], ev[("lift_off", "caster")]["drake_t"]) == (0.065, 0.0645)
    assert ev[("tip", "left_wheel+right_wheel")]["label"] is None


def test_without_drake_the_verdict_is_mujoco_s_and_says_so(monkeypatch):
    import sys

    from diffbot_mj.experiment import event_verdict

    monkeypatch.setitem(sys.modules, "pydrake", None)
    v = event_verdict(get_scenario("fig9"), base_params("real"), t_end=0.08, dt=1e-3, scales=(1.0,))
    assert v["label"] == "converged" and v["second_opinion"].startswith("missing: Drake is not installed")
    assert set(v["law"]) == {"mujoco"}


def _runs(*events_per_run, dt=1e-3):
    """A study's runs at dt, dt/2, ...: each a list of (kind, contact, t)."""
    return [{"dt": dt / 2**k, "trusted": True, "event": None,
             "events": [{"kind": a, "contact": b, "t": t} for a, b, t in evs]} for k, evs in enumerate(events_per_run)]


def test_every_event_gets_its_own_label_from_the_same_runs():
    """event_labels judges each event as the first one, on its own crossings in the study's runs (no new runs)."""
    from diffbot_mj.experiment._verdict import event_labels

    pred = [Event("lift_off", "caster", 0.018), Event("slip", "left_wheel", 0.030), Event("tip", "left_wheel+right_wheel", 0.018)]
    late = [("lift_off", "caster", 0.065), ("slip", "left_wheel", 0.031)]
    law = {"mujoco": {"runs": _runs(late, late)},
           "drake": {"runs": _runs(late + [("slip", "right_wheel", 0.04)], late + [("slip", "right_wheel", 0.06)])}}
    stiff = [("lift_off", "caster", 0.019), ("slip", "left_wheel", 0.030)]
    curves = {s: [{"scale": 1.0, "runs": law[s]["runs"]}, {"scale": 100.0, "runs": _runs(stiff, stiff)}] for s in law}
    got = {(e["kind"], e["contact"]): e for e in event_labels(pred, law, curves)}
    assert got[("lift_off", "caster")]["label"] == "contact-dependent"
    assert got[("lift_off", "caster")]["stiffness_curve"]["mujoco"] == [(1.0, 0.065, True), (100.0, 0.019, True)]
    assert got[("slip", "left_wheel")]["label"] == "physics"
    # Drake's right-wheel slip moves 20 ms between dt and dt/2; MuJoCo shows none in the window: not judged
    assert got[("slip", "right_wheel")]["label"] is None and "mujoco shows no slip right_wheel" in \
        got[("slip", "right_wheel")]["note"]
    assert got[("slip", "right_wheel")]["converged"] == {"mujoco": True, "drake": False}
    # the predicted tip, seen by neither simulator within the window
    assert got[("tip", "left_wheel+right_wheel")]["label"] is None
    # ordered by onset
    assert [e["kind"] for e in event_labels(pred, law, curves)][:2] == ["lift_off", "tip"]
    # both simulators show it, one not converged in dt: unresolved
    law2 = {"mujoco": law["mujoco"], "drake": {"runs": _runs(late, [("lift_off", "caster", 0.085), late[1]])}}
    got2 = {(e["kind"], e["contact"]): e for e in event_labels(pred, law2, curves)}
    assert got2[("lift_off", "caster")]["label"] == "unresolved"


def test_the_stiffness_curve_reuses_the_law_study_as_its_scale_1(monkeypatch):
    """With the law's study given, the curve's scale 1 is a copy of it (the same runs), every other scale its own
    study; without it every scale is run."""
    from diffbot_mj.experiment import _converge as v

    ran = []

    def fake(sim, sc, base, dt, t_end, max_halvings=v.MAX_HALVINGS, physics="real"):
        ran.append(base.k_wheel)
        return {"converged": True, "event": {"kind": "slip", "contact": "left_wheel", "t": base.k_wheel}, "dt": dt,
                "runs": []}

    monkeypatch.setattr(v, "converged_first_event", fake)
    base = base_params("real")
    law = {"converged": True, "event": {"kind": "lift_off", "contact": "caster", "t": 0.065}, "dt": 1e-3, "runs": []}
    curve = v.stiffness_curve("mujoco", get_scenario("fig9"), base, 1e-3, 0.08, (1.0, 10.0), at_law=law)
    assert ran == [base.k_wheel * 10.0]
    assert curve[0]["event"] == law["event"] and curve[0]["event"] is not law["event"] and curve[0]["scale"] == 1.0
    ran.clear()
    v.stiffness_curve("mujoco", get_scenario("fig9"), base, 1e-3, 0.08, (1.0, 10.0))
    assert ran == [base.k_wheel, base.k_wheel * 10.0]
