"""Predicted limits (analytic.limits) against the events that emerge in MuJoCo (diffbot_mj.events)."""

from __future__ import annotations

import numpy as np
import pytest

import analytic
import diffbot_mj
from analytic import PAPER, get_scenario
from analytic.limits import Event, base_params, events_of
from diffbot_mj.events._convergence import Verdict, convergence, judge_first_event
from diffbot_mj.events import (attach_verdict, compare_events, contact_trust, emergent, first_event_status,
                               onset_tolerance, predict_for, PredictionUnavailable, sweep_columns, verdicts)
from diffbot_mj.events._onsets import first_event_agrees
from analytic.integration_error import richardson

FIG9 = get_scenario("fig9")


@pytest.fixture(scope="module")
def fig9_paper():
    """Fig. 9 in the paper's world (mu = 20: no event), MuJoCo and prediction, 20 s."""
    tr = diffbot_mj.simulate_scenario(FIG9, PAPER)
    return tr, predict_for(FIG9, PAPER, "paper")


def test_predicted_loads_and_demand_match_mujoco_in_the_paper_world(fig9_paper):
    tr, pr = fig9_paper
    n = len(tr.t)
    assert n == len(pr.t)
    # Budget (measured, fig9, dt = 1 ms, 20 s): |N_pred - N_mujoco| <= 8.1e-5 N on the
    # wheels, 1.6e-4 N on the caster (of 3.1 N and 6.2 N: the soft-contact residual
    # that grows with the 7.7e-6 kinematic residual; without the caster's product of inertia
    # I_xz = 7e-6 kg m^2 in the prediction they were 2.2e-4 and 4.3e-4); friction demand within 4.3e-4
    # (of 5.59) with the lateral force split in proportion to the normal loads.
    # Tolerances: 2x the measured maxima.
    for c, k, tol in ((0, "L", 1.7e-4), (1, "P", 1.7e-4), (2, "K", 3.3e-4)):
        assert np.max(np.abs(pr.normal[:, c] - tr[f"N_{k}"])) <= tol, k
    for w, k in enumerate("LP"):
        assert np.max(np.abs(pr.demand[1:, w] - tr[f"fd_{k}"][1:])) <= 8.6e-4, k
    # the figure: fig9 needs mu = 5.59 at the wheels
    assert pr.demand.max() == pytest.approx(5.586, abs=1e-3)
    assert pr.events == () and emergent(tr, FIG9.params(PAPER)) == []
    assert compare_events(pr, []) == []


@pytest.mark.parametrize("mu,expect", [(5.5, "slip"), (5.7, "valid")])
def test_slip_boundary_of_fig9_over_mu(mu, expect):
    """The peak demand is 5.586: prediction and MuJoCo put the boundary in (5.5, 5.7)."""
    base = PAPER.replace(mu=mu)
    pr = predict_for(FIG9, base, "paper")
    tr = diffbot_mj.simulate_scenario(FIG9, base)
    em = emergent(tr, FIG9.params(base))
    assert pr.verdict() == expect
    assert (em[0].kind if em else "valid") == expect
    rows = compare_events(pr, em)
    assert first_event_agrees(rows), rows
    cols = sweep_columns(pr, em)
    assert cols["predicted"] == cols["emergent"] == expect
    assert (cols["first_event_t_predicted"] is None) == (cols["first_event_t_mujoco"] is None) == (expect == "valid")


def test_slip_onset_agrees_in_a_slow_approach():
    """mu = 5: the demand creeps up in the turn; both sides time saturation at 0.999 mu held
    5 ms: measured onsets 6.787 s (predicted) and 6.789 s (MuJoCo, +2 ms); the issue's
    tolerance max(5 ms, 2 %) = 136 ms. (With the prediction at demand = mu and MuJoCo at
    0.999 mu they were 6.814 s and 6.789 s.)"""
    base = PAPER.replace(mu=5.0)
    pr = predict_for(FIG9, base, "paper", t_end=8.0)
    tr = diffbot_mj.simulate_scenario(FIG9, base, t_end=8.0)
    em = emergent(tr, FIG9.params(base))
    assert pr.first.kind == em[0].kind == "slip" and pr.first.contact == em[0].contact == "left_wheel"
    assert abs(em[0].t - pr.first.t) <= onset_tolerance(pr.first.t)
    rows = compare_events(pr, em)
    assert rows[0]["first"] and rows[0]["agrees"]
    later = [r for r in rows if not r.get("first")]
    assert later and all("later than the first event" in r["note"] for r in later)


def test_prediction_and_mujoco_share_one_threshold_and_hysteresis():
    """One definition per event on both sides (docs/limits.md, "Thresholds")."""
    from analytic import limits
    from diffbot_mj.events import _onsets as event_onsets
    assert (event_onsets.SATURATION_FRACTION, event_onsets.LIFT_FRACTION, event_onsets.HOLD) == \
           (limits.SATURATION_FRACTION, limits.LIFT_FRACTION, limits.HOLD) == (0.999, 0.01, 0.005)
    t = np.arange(0, 0.1, 1e-3)
    normal = np.tile([3.0, 3.0, 6.0], (len(t), 1))
    demand = np.zeros((len(t), 2))
    demand[10:14, 0] = 1.0                      # 4 ms at mu: shorter than the hold, no event
    demand[30:, 0] = 0.9995                     # within 0.1 % of mu and lasting: saturated
    demand[20:, 1] = 0.998                      # below the threshold: never
    normal[60:70, 2] = 0.05                     # 0.4 % of m g = 12.26 N for 10 ms: unloaded
    ev = events_of(t, normal, demand, mu=1.0, weight=12.26)
    assert [(e.kind, e.contact, round(e.t, 6)) for e in ev] == [("slip", "left_wheel", 0.03),
                                                                 ("lift_off", "caster", 0.06)]


def test_a_tangent_slip_onset_is_timed_alike_on_both_sides():
    """mu = 5, U_0 = 9 V: the demand creeps up at 0.0041 per second to a peak of 5.0023, a
    tangent crossing. With the prediction at demand = mu and MuJoCo at 0.999 mu the onsets
    were 1.15 s apart (19.16 s against 18.01 s; 2 % is 0.38 s); on the one threshold
    0.999 mu they are 17.985 s and 18.009 s (+24 ms, tolerance 360 ms; 17.949 s and a peak of
    5.0025 before the predicted loads had the robot's product of inertia I_xz). The demands
    themselves differ by <= 2.9e-4 before the onset."""
    base = PAPER.replace(mu=5.0, U_0=9.0)
    pr = predict_for(FIG9, base, "paper")
    tr = diffbot_mj.simulate_scenario(FIG9, base)
    em = emergent(tr, FIG9.params(base))
    assert pr.demand.max() == pytest.approx(5.0023, abs=1e-4)
    assert (pr.first.kind, pr.first.contact) == (em[0].kind, em[0].contact) == ("slip", "left_wheel")
    assert abs(em[0].t - pr.first.t) <= onset_tolerance(pr.first.t), (pr.first, em[0])
    assert first_event_agrees(compare_events(pr, em))


@pytest.mark.parametrize("sense", [1.0, -1.0])
def test_gear_sense_sets_the_sign_of_the_pitch_reaction(sense):
    """+1: the rotors spin up with the wheels and pitch the nose up (caster unloads);
    -1: against them, nose down (caster loaded). Prediction and MuJoCo agree in sign.

    At the contact law (the real world's default) the loads follow the chassis' pitch, which the rotors'
    reflected inertia about the axle makes slow: measured caster load change at 20 ms -0.333 N (+1) and
    +0.331 N (-1), against -/+6.4 N predicted for a rigid contact (at MuJoCo's default contact -0.56 / +0.56 N).
    """
    base = base_params("real").replace(gear_sense=sense)
    pr = predict_for(FIG9, base, "real", t_end=0.03)
    tr = diffbot_mj.simulate_scenario(FIG9, base, t_end=0.03, model_kwargs={"physics": "real"})
    assert tr.meta["diverged_at"] is None
    k = 20                                     # 20 ms: current at 2.7 A
    d_pred = pr.normal[k, 2] - pr.normal[0, 2]
    d_mj = tr["N_K"][k] - tr["N_K"][0]
    assert np.sign(d_pred) == np.sign(d_mj) == -sense
    # the paper's world has no such reaction: caster load barely moves
    pp = predict_for(FIG9, PAPER, "paper", t_end=0.03)
    assert abs(pp.normal[k, 2] - pp.normal[0, 2]) < 0.05 * abs(d_pred)


def test_real_fig9_runs_are_trusted_and_events_are_named():
    """Real physics, fig9: the caster lifts at start-up and the robot pitches back; the
    runner's trust checks must not fire on a robot that tips."""
    base = base_params("real")
    tr = diffbot_mj.simulate_scenario(FIG9, base, t_end=1.0, model_kwargs={"physics": "real"})
    assert tr.meta["diverged_at"] is None and tr.meta["warnings"] == {}
    pr = predict_for(FIG9, base, "real", t_end=1.0)
    em = emergent(tr, FIG9.params(base))
    assert pr.first.kind == "lift_off" and pr.first.contact == "caster"
    assert em[0].kind == "lift_off" and em[0].contact == "caster"
    assert any(e.kind == "tip" and e.contact == "left_wheel+right_wheel" for e in em)


def test_events_of_thresholds_and_tip_hold():
    t = np.arange(0, 0.2, 1e-3)
    n = len(t)
    normal = np.tile([3.0, 3.0, 6.0], (n, 1))
    normal[50:55, 2] = -1.0                    # a 5 ms hop: lift-off, no tip
    normal[120:, 0] = -0.5                     # lasting: tip over right wheel + caster
    demand = np.zeros((n, 2))
    demand[100:, 1] = 1.2
    ev = events_of(t, normal, demand, mu=1.0, tip_hold=0.05)
    kinds = [(e.kind, e.contact, round(e.t, 6)) for e in ev]
    assert kinds == [("lift_off", "caster", 0.05), ("slip", "right_wheel", 0.1),
                     ("lift_off", "left_wheel", 0.12), ("tip", "right_wheel+caster", 0.12)]


def test_compare_events_flags_a_disagreeing_first_event():
    pred = [Event("lift_off", "caster", 0.019)]
    em = [Event("lift_off", "caster", 0.108), Event("tip", "left_wheel+right_wheel", 0.108)]
    rows = compare_events(pred, em)
    first = [r for r in rows if r.get("first")]
    assert len(first) == 1 and first[0]["agrees"] is False and "OUTSIDE" in first[0]["note"]
    assert not first_event_agrees(rows)
    tip = [r for r in rows if r["kind"] == "tip"][0]
    assert tip["predicted_t"] is None and "MuJoCo only" in tip["note"]
    assert set(rows[0]) >= {"kind", "contact", "predicted_t", "mujoco_t", "note"}


def _runner(sc, base, t_end, physics):
    def run(dt, contact_timeconst, cone):
        return diffbot_mj.simulate_scenario(sc, base, dt=dt, t_end=t_end, contact_timeconst=contact_timeconst,
                                            model_kwargs={"physics": physics, "cone": cone})
    return run


def test_convergence_verdict_converged_friction_demand():
    """Paper world, fig9 (mu = 20, no slip), 3 s: the wheels' friction demand is set by the
    dynamics, not by the contact model. Tolerance 1e-3 of the value: the resolution the
    saturation event needs (SATURATION_FRACTION = 0.999)."""
    def q(tr):
        return {"fd_L": float(tr["fd_L"][-1]), "fd_P": float(tr["fd_P"][-1])}
    tr0 = diffbot_mj.simulate_scenario(FIG9, PAPER, t_end=3.0)
    tol = {k: 1e-3 * abs(v) for k, v in q(tr0).items()}
    verdicts = convergence(_runner(FIG9, PAPER, 3.0, "paper"), q, tol)
    assert all(v.converged for v in verdicts), verdicts
    assert {v.label for v in verdicts} == {"converged"}


def test_slip_onset_converges_in_dt_and_timeconst_but_depends_on_the_cone():
    """Paper world, fig9, mu = 5: the left wheel's slip onset (6.789 s) moves by 1 ms at
    dt/2 and with the time constant halved (within the onset tolerance, 136 ms), but by
    -3.0 s with the pyramidal cone: that cone is another friction law (|F_x| + |F_y| <=
    mu N, the square inscribed in Coulomb's circle), so the onset is simulator-dependent
    and reported as such; the prediction (Coulomb's circle) matches the elliptic cone."""
    base = PAPER.replace(mu=5.0)
    p = FIG9.params(base)

    def q(tr):
        ev = [e for e in emergent(tr, p) if e.kind == "slip" and e.contact == "left_wheel"]
        return {"t_slip_left": ev[0].t if ev else np.inf}

    tol = onset_tolerance(6.789)
    v = convergence(_runner(FIG9, base, 8.0, "paper"), q, {"t_slip_left": tol})[0]
    assert v.changes["dt/2"] <= tol and v.changes["timeconst/2"] <= tol, v
    assert v.changes["pyramidal"] > tol and not v.converged and v.label == "simulator-dependent", v


def test_convergence_verdict_unconverged_lift_off_under_default_contacts():
    """Real world, fig9: the caster's lift-off time under MuJoCo's default soft contact
    (solref 0.02 s, 108 ms) lags the rigid prediction (18 ms) by 90 ms and moves by 43 ms when
    the time constant is halved: simulator-dependent, not a prediction. Tolerance 5 ms (the
    issue's onset tolerance)."""
    base = base_params("real")
    p = FIG9.params(base)

    def q(tr):
        ev = [e for e in emergent(tr, p) if e.kind == "lift_off" and e.contact == "caster"]
        return {"t_lift_off_caster": ev[0].t if ev else np.inf}

    verdicts = convergence(_runner(FIG9, base, 0.3, "real"), q, {"t_lift_off_caster": 5e-3},
                           contact_timeconst=0.02)
    v = verdicts[0]
    assert not v.converged and v.label == "simulator-dependent"
    assert v.changes["timeconst/2"] > 5e-3


def test_real_fig9_first_event_is_named_simulator_dependent_at_default_contacts():
    """Real world, fig9 (gear +1, MuJoCo's default contact, solref 0.02 s): the caster's
    lift-off is predicted at 18 ms, MuJoCo's at 108 ms: outside max(5 ms, 2 %), but MuJoCo's
    onset moves by 0.5 ms at dt/2, 0 ms with the pyramidal cone and 43 ms with half the time
    constant: the disagreement is the soft contact's, the status "simulator-dependent", not
    "does not agree". MuJoCo's default contact is asked for explicitly (``contact="solver"``,
    time constant 0.02 s): the real world's default is the stated contact law
    (tests/test_verdicts.py judges the first event there)."""
    base = base_params("real")
    p = FIG9.params(base)
    pr = predict_for(FIG9, base, "real", t_end=0.3)
    tr = diffbot_mj.simulate_scenario(FIG9, base, t_end=0.3, model_kwargs={"physics": "real", "contact": "solver"})
    rows = compare_events(pr, emergent(tr, p))
    first = [r for r in rows if r.get("first")][0]
    assert (first["kind"], first["contact"]) == ("lift_off", "caster") and not first["agrees"]
    assert first["predicted_t"] == pytest.approx(0.018) and first["mujoco_t"] == pytest.approx(0.108)
    assert first_event_status(rows) == "does not agree"           # before the verdict is known
    judge_first_event(FIG9, base, "real", rows, t_end=0.3, contact_timeconst=0.02)        # 4 runs of 0.2 s
    assert first["verdict"] == "simulator-dependent" and first_event_status(rows) == "simulator-dependent"
    assert "timeconst/2 43.0 ms" in first["note"], first["note"]


def test_real_fig9_lift_off_converges_to_the_prediction_with_a_stiff_contact():
    """The prediction (rotor reaction J dw/dt, the inertial moment at h_T, gear_sense, the
    caster's load from the pitch balance) is what MuJoCo converges to as its contact stiffens.
    Caster lift-off, measured (MuJoCo's onset [ms] at contact time constant tc, refsafe off
    below 2 dt): 108 (20 ms, default), 65 (10), 40 (5), 23 (2), 16 (1), 18.7 (0.5, dt 0.25 ms),
    18.0 (0.25, dt 0.25 ms); predicted 18.0. Caster load at 10 ms: predicted 2.153 N; MuJoCo
    5.906 N (20 ms), 4.784 (2), 3.283 (1), 1.648 (0.5), 2.262 (0.25). Tolerances: the onset
    within max(5 ms, 2 %); the load at 10 ms within 0.2 N (measured 0.109 N), against 3.75 N
    at the default softness."""
    base = base_params("real")
    p = FIG9.params(base)
    pr = predict_for(FIG9, base, "real", t_end=0.05)
    tr = diffbot_mj.simulate_scenario(FIG9, base, dt=2.5e-4, t_end=0.05, contact_timeconst=2.5e-4,
                                      model_kwargs={"physics": "real"})
    assert tr.meta["diverged_at"] is None and contact_trust(tr, p)[0]
    em = [e for e in emergent(tr, p) if e.kind == "lift_off" and e.contact == "caster"]
    assert pr.first.kind == "lift_off" and pr.first.contact == "caster" and pr.first.t == pytest.approx(0.018)
    assert em and abs(em[0].t - pr.first.t) <= onset_tolerance(pr.first.t), em
    assert abs(tr["N_K"][40] - pr.normal[10, 2]) <= 0.2


def test_attach_verdict_names_a_disagreement_by_its_convergence():
    pred = [Event("lift_off", "caster", 0.018)]
    em = [Event("lift_off", "caster", 0.108)]
    moved = Verdict("t_lift_off_caster", 0.108, {"dt/2": 5e-4, "timeconst/2": 0.043, "pyramidal": 0.0}, 5e-3, False)
    still = Verdict("t_lift_off_caster", 0.108, {"dt/2": 5e-4, "timeconst/2": 1e-3, "pyramidal": 0.0}, 5e-3, True)
    rows = attach_verdict(compare_events(pred, em), [moved])
    assert first_event_status(rows) == "simulator-dependent" and "timeconst/2 43.0 ms" in rows[0]["note"]
    rows = attach_verdict(compare_events(pred, em), [still])
    assert first_event_status(rows) == "does not agree" and rows[0]["verdict"] == "converged"
    rows = compare_events([Event("slip", "left_wheel", 1.0)], [Event("slip", "left_wheel", 1.001)])
    assert first_event_status(attach_verdict(rows, [moved])) == "agrees"
    assert first_event_status(compare_events([], [])) is None


def test_richardson_extrapolates_to_the_rigid_model():
    """Fig9 (5 s), dt = 1, 0.5, 0.25 ms, tc = 2 dt (docs/limits.md section 7).

    Measured, max over the run, relative to each signal's peak (points absolute):
    * at a fixed tc = 2 ms, halving dt moves every signal by <= 3.7e-8 (i_L: RK4's motor error)
      and v_B by 1.5e-8, against a residual of 1.13e-6 on v_B and 3.0e-6 on omega_L: the residual
      is the contact time constant's, not the integrator's, the plugin's or the input sampling's;
    * the linear extrapolation 2 y(dt/2) - y(dt) meets the rigid model to i_L 3.4e-8, i_P 1.1e-8,
      omega_L 1.4e-8, omega_P 4.7e-10, omega_B 4.1e-9, points <= 2.4e-8 m, but v_B to only
      4.97e-7: v_B also carries the creep (tc/2)^2 omega_B^2 v_B, quadratic in tc, which the linear
      extrapolation leaves as (dt omega_B)^2 v_B / 2 -- that term accounts for v_B's linear
      residual to 1.25e-8 (it falls by 4.0 per halving: 4.97e-7, 1.24e-7, 3.11e-8 measured at 1,
      0.5 and 0.25 ms);
    * the three-level extrapolation (y(dt) - 6 y(dt/2) + 8 y(dt/4)) / 3, which removes a dt + b dt^2,
      meets the rigid model to <= 8.6e-9 on every signal (v_B 1.4e-9), points <= 6e-12 m.
    Tolerances: the issue's 1e-7 relative for the three-level extrapolation (also 1e-7 m on the
    points) and for the linear one on every signal but v_B, 1 um on the linear one's points; 5e-8 (4x the measured 1.25e-8) for v_B's linear residual
    against (dt omega_B)^2 v_B / 2; 5e-8 (3x the measured 1.5e-8) for v_B's dt dependence at fixed tc.
    """
    runs = [diffbot_mj.simulate_scenario(FIG9, PAPER, dt=h, t_end=5.0) for h in (1e-3, 5e-4, 2.5e-4)]
    p = FIG9.params(PAPER)
    ref = analytic.simulate(p, FIG9.u_L, FIG9.u_P, 5.0, dt=1e-3, model="rigid", alpha0=FIG9.alpha0)
    r = richardson(runs[0], runs[1], ref, finest=runs[2])
    for s, v in r.items():
        assert v["extrapolated2"] <= 1e-7, (s, v)               # points: 1e-7 m, 10x inside the 1 um
    for s in ("i_L", "i_P", "omega_L", "omega_P", "omega_B"):
        assert r[s]["extrapolated"] <= 1e-7, (s, r[s])
        assert r[s]["extrapolated"] < r[s]["coarse"], s
    for s in ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        assert r[s]["extrapolated"] <= 1e-6, (s, r[s])
    # v_B: the linear extrapolation leaves half the quadratic creep, (dt omega_B)^2 v_B / 2
    peak = float(np.max(np.abs(ref["v_B"])))
    lin = 2.0 * runs[1]["v_B"][::2] - runs[0]["v_B"] - ref["v_B"]
    creep = 0.5 * (1e-3 * ref["omega_B"]) ** 2 * ref["v_B"]
    assert r["v_B"]["extrapolated"] > 1e-7
    assert np.max(np.abs(lin - creep)) / peak <= 5e-8
    # the residual belongs to the contact's time constant: dt halved at a fixed tc = 2 ms barely moves v_B
    fixed = diffbot_mj.simulate_scenario(FIG9, PAPER, dt=5e-4, t_end=5.0, contact_timeconst=2e-3)
    assert np.max(np.abs(fixed["v_B"][::2] - runs[0]["v_B"])) / peak <= 5e-8
    assert r["v_B"]["coarse"] > 20 * 5e-8


def test_fig9_mu1_paper_world_verdicts():
    """The issue's mu = 1 fig9 run (paper world), first second. Prediction: the right wheel
    saturates first at 0.225 s, the left at 0.227 s (0.999 mu held 5 ms, as MuJoCo's events).
    MuJoCo (measured): right 0.225 s (agrees), left 0.243 s. Under dt/2, timeconst/2 and the pyramidal cone the onsets
    move by 6-19 ms (> the 5 ms tolerance), peak slip speeds by up to 40 %: all
    simulator-dependent. The fraction of samples with some contact unloaded (0.75, the
    issue's 76 %) moves by <= 0.01: converged -- it does not shrink with a stiffer contact."""
    base = PAPER.replace(mu=1.0)
    p = FIG9.params(base)
    pr = predict_for(FIG9, base, "paper", t_end=1.0)
    tr = diffbot_mj.simulate_scenario(FIG9, base, t_end=1.0)
    rows = compare_events(pr, emergent(tr, p))
    assert first_event_agrees(rows), rows
    assert pr.first.kind == "slip" and pr.first.contact == "right_wheel"
    vs = {v.quantity: v for v in verdicts(FIG9, base, t_end=1.0)}
    for q in ("t_slip_left_wheel", "t_slip_right_wheel", "t_lift_off_left_wheel", "max_slip_L"):
        assert vs[q].label == "simulator-dependent", vs[q]
    assert vs["t_tip"].converged and vs["t_tip"].value == np.inf        # no tip at any setting
    assert vs["unloaded_fraction"].converged and vs["unloaded_fraction"].value > 0.7, vs["unloaded_fraction"]


def test_contact_trust_catches_the_silent_chatter_below_the_stable_time_constant():
    """refsafe off: tc = dt (1 ms) is stable and halves the residual against the rigid model
    (measured over 3 s of fig9: 1.08e-6 -> 5.38e-7 relative, worst signal); tc = 0.5 ms
    chatters with no MuJoCo warning, no NaN and no runaway speed (the runner's checks pass),
    and contact_trust names it."""
    p = FIG9.params(PAPER)
    ref = analytic.simulate(p, FIG9.u_L, FIG9.u_P, 3.0, dt=1e-3, model="rigid", alpha0=FIG9.alpha0)

    def worst(tr):
        return max(np.max(np.abs(tr[s] - ref[s])) / np.max(np.abs(ref[s]))
                   for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"))

    runs = {tc: diffbot_mj.simulate_scenario(FIG9, PAPER, t_end=3.0, contact_timeconst=tc)
            for tc in (2e-3, 1e-3, 5e-4)}
    assert all(tr.meta["diverged_at"] is None and tr.meta["warnings"] == {} for tr in runs.values())
    assert contact_trust(runs[2e-3], p)[0] and contact_trust(runs[1e-3], p)[0]
    # halving: the residual is linear in tc; 0.5 +- 0.05 (measured 0.496)
    assert worst(runs[1e-3]) / worst(runs[2e-3]) == pytest.approx(0.5, abs=0.05)
    ok, why = contact_trust(runs[5e-4], p)
    assert not ok and "chatter" in why


def test_no_load_prediction_where_the_paper_world_adds_its_outrigger():
    from analytic import Constant, Scenario, get_case
    c = get_case("C")
    sc = Scenario("C", Constant(c.u_L), Constant(c.u_P), 0.1, l_L=c.l_L, l_P=c.l_P)
    with pytest.raises(PredictionUnavailable, match="outrigger"):
        predict_for(sc, PAPER, "paper")
    pr = predict_for(sc, base_params("real"), "real")      # the real world has three contacts
    assert pr.first.kind == "lift_off" and pr.first.contact == "right_wheel" and pr.first.t == 0.0


def test_events_of_one_instant_are_ordered_by_kind_and_contact_in_every_process():
    """metrics.json's event rows do not depend on the hash seed: two events at one instant, in a subprocess
    per seed, come out in one order."""
    import subprocess
    import sys

    code = ("from analytic.limits import Event; from diffbot_mj.events import compare_events; "
            "rows = compare_events([Event('tip', 'left_wheel+right_wheel', 0.018), Event('lift_off', 'caster', 0.018)],"
            " [Event('lift_off', 'caster', 0.108), Event('tip', 'left_wheel+right_wheel', 0.108)]); "
            "print([(r['kind'], r['contact']) for r in rows])")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**__import__("os").environ, "PYTHONHASHSEED": str(seed)}).stdout for seed in range(6)}
    assert outs == {"[('lift_off', 'caster'), ('tip', 'left_wheel+right_wheel')]\n"}, outs
