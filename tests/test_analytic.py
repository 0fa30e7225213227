"""The analytic models against each other, against closed forms and against physics.

Error budgets (measured on this machine, see the numbers next to each test):
* The zero-order-hold path is exact up to roundoff: expm of 5x5/7x7 matrices
  (~1e-15 relative) compounded by ~15 squarings and a 20000-step cumulative sum
  of the position quadrature: measured <= 6e-12 m and <= 4e-11 rad/s.
* The ODE path (DOP853, rtol = atol = 1e-12, steps <= 50 ms): measured 1.3e-9 A,
  3e-10 rad/s, 3e-12 m on fig10 against the exact solution.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from scipy.linalg import expm

import analytic
from analytic import PAPER, PulseTrain, Samples, simulate
from conftest import energy_balance, slowest_time_constant, valid_params

SIGNALS = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")
POSE = ("alpha", "x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K")


# Floors for the relative error of signals that vanish by symmetry (omega_B in
# fig8 is 1e-13 of roundoff): a thousandth of the paper's smallest steady values.
FLOOR = {"i_L": 1e-4, "i_P": 1e-4, "omega_L": 1e-3, "omega_P": 1e-3, "v_B": 1e-4, "omega_B": 1e-2,
         "M_L": 1e-6, "M_P": 1e-6}


def rel_err(a, b, names):
    """max |a - b| / peak |b| per signal."""
    return {n: float(np.max(np.abs(a[n] - b[n])) / max(np.max(np.abs(b[n])), FLOOR[n])) for n in names}


def abs_err(a, b, names):
    return {n: float(np.max(np.abs(a[n] - b[n]))) for n in names}


@pytest.fixture(scope="module", params=["fig8", "fig9", "fig10"])
def scenario_runs(request):
    name = request.param
    return name, {
        "zoh": analytic.simulate_scenario(name),
        "dae": analytic.simulate_scenario(name, model="paper-dae"),
        "ode": analytic.simulate_scenario(name, method="ode"),
        "rigid": analytic.simulate_scenario(name, model="rigid"),
    }


# --- the printed forms against each other ----------------------------------

def test_matrix_form_18_equals_equations_17():
    rng = np.random.default_rng(1)
    for case in analytic.CASES.values():
        p = case.params()
        ss = analytic.reduced_state_space(p)
        for _ in range(20):
            x, u = rng.normal(size=4) * [1, 1, 50, 50], rng.uniform(-1, 1, 2)
            np.testing.assert_allclose(ss.A @ x + ss.B @ u, analytic.reduced_rhs_17(p, x, u), rtol=1e-12, atol=1e-12)


def test_dae_and_reduced_models_give_the_same_trajectories(scenario_runs):
    # Both exact (ZOH); measured <= 5e-13 relative of the peak.
    name, r = scenario_runs
    err = rel_err(r["dae"], r["zoh"], SIGNALS)
    assert max(err.values()) < 1e-10, err
    assert max(abs_err(r["dae"], r["zoh"], POSE).values()) < 1e-10


def test_dae_torques_match_reduced_torques(scenario_runs):
    _, r = scenario_runs
    err = rel_err(r["dae"], r["zoh"], ("M_L", "M_P"))
    assert max(err.values()) < 1e-9, err


def test_dae_keeps_its_algebraic_constraints():
    p = analytic.get_scenario("fig9").params()
    dae = analytic.index_reduced(p)
    tr = analytic.simulate_scenario("fig9", model="paper-dae")
    y = tr.select(SIGNALS)
    res = dae.constraint(y)
    # The residual of (14a,b) stays at roundoff: 20000 steps x 2.2e-16 x 65 rad/s
    # x r_G/l (0.02 rad/s per rad/s of motor speed for w_B, 0.001 m for v_B) ~ 6e-12 rad/s,
    # 3e-13 m/s. Measured 2.0e-12 rad/s and 9e-14 m/s.
    assert np.max(np.abs(res[:, 0])) < 1e-12 and np.max(np.abs(res[:, 1])) < 1e-11


def test_zoh_is_exact_closed_form():
    # x(t) = integral_0^t expm(A s) ds B u from rest, by one Van Loan exponential.
    p = analytic.get_scenario("fig9").params()
    ss = analytic.reduced_state_space(p)
    u = np.array([0.0, 1.0])
    t = 1.234
    M = np.zeros((5, 5))
    M[:4, :4] = ss.A * t
    M[:4, 4] = ss.B @ u * t
    x = expm(M)[:4, 4]
    tr = simulate(p, 0.0, 1.0, 2.0, dt=1e-3)
    k = int(round(t / 1e-3))
    np.testing.assert_allclose(tr.select(("i_L", "i_P", "omega_L", "omega_P"))[k], x, rtol=1e-12, atol=1e-13)


def test_zoh_does_not_depend_on_the_output_step():
    sc = analytic.get_scenario("fig10")
    a = analytic.simulate_scenario(sc, dt=1e-3)
    b = analytic.simulate_scenario(sc, dt=2.5e-4)
    sub = analytic.Trajectory(b.data[::4], b.columns)
    # Exact solution sampled twice: measured 3e-13 relative, 6e-12 m.
    assert max(rel_err(a, sub, SIGNALS).values()) < 1e-10
    assert max(abs_err(a, sub, POSE).values()) < 1e-10


def test_ode_path_agrees_with_exact_path(scenario_runs):
    name, r = scenario_runs
    # Budget: DOP853 at rtol 1e-12; measured 2e-9 relative (fig10 currents).
    assert max(rel_err(r["ode"], r["zoh"], SIGNALS).values()) < 2e-8
    assert max(abs_err(r["ode"], r["zoh"], POSE).values()) < 1e-9


def test_callable_inputs_take_the_ode_path_and_agree():
    sc = analytic.get_scenario("fig10")
    p = sc.params()
    fn_L = lambda t: 0.3 if (t % 20.0) < 10.0 else 0.0  # noqa: E731
    fn_P = lambda t: 0.4 if (t % 40.0) < 20.0 else 0.0  # noqa: E731
    a = simulate(p, analytic.Function(fn_L, breaks=(10, 20, 30, 40, 50, 60, 70)),
                 analytic.Function(fn_P, breaks=(20, 40, 60)), 80.0)
    assert a.meta["method"] == "ode"
    b = analytic.simulate_scenario(sc)
    assert max(rel_err(a, b, SIGNALS).values()) < 2e-8


def test_samples_input_equals_pulse_train():
    p = analytic.get_scenario("fig10").params()
    t = np.arange(0, 80, 10.0)
    uL = Samples(t, np.where((t % 20) < 10, 0.3, 0.0))
    uP = Samples(t, np.where((t % 40) < 20, 0.4, 0.0))
    a = simulate(p, uL, uP, 80.0)
    b = simulate(p, PulseTrain(0.3, 20.0), PulseTrain(0.4, 40.0), 80.0)
    assert max(abs_err(a, b, SIGNALS + POSE).values()) < 1e-12


def test_input_switching_off_grid():
    # A breakpoint between samples is honoured: compare with the closed form.
    p = PAPER.replace(l_L=0.05, l_P=0.05)
    ss = analytic.reduced_state_space(p)
    tr = simulate(p, Samples(np.array([0.0, 0.1234567]), np.array([1.0, 0.0])), 0.5, 0.3, dt=1e-3)

    def flow(x, u, h):
        M = np.zeros((5, 5))
        M[:4, :4] = ss.A * h
        M[:4, 4] = ss.B @ u * h
        E = expm(M)
        return E[:4, :4] @ x + E[:4, 4]

    x = flow(np.zeros(4), np.array([1.0, 0.5]), 0.1234567)
    x = flow(x, np.array([0.0, 0.5]), 0.3 - 0.1234567)
    np.testing.assert_allclose(tr.select(("i_L", "i_P", "omega_L", "omega_P"))[-1], x, rtol=1e-11, atol=1e-13)


# --- steady state (15) --------------------------------------------------------

@pytest.mark.parametrize("case", list(analytic.CASES))
def test_steady_state_15_equals_the_dynamics_at_rest(case):
    c = analytic.get_case(case)
    p = c.params()
    ss15 = analytic.steady_state(p, c.u_L, c.u_P)
    red = analytic.reduced_state_space(p)
    x = red.steady_state([c.u_L, c.u_P])
    np.testing.assert_allclose(x, [ss15[k] for k in ("i_L", "i_P", "omega_L", "omega_P")], rtol=1e-12)
    np.testing.assert_allclose(red.C @ x, [ss15["v_B"], ss15["omega_B"]], rtol=1e-12, atol=1e-15)
    # The DAE's own rest point: F x = -G u.
    E, F, G = analytic.descriptor(p)
    x8 = np.linalg.solve(F, -G @ np.array([c.u_L, c.u_P]))
    np.testing.assert_allclose(x8, [ss15[k] for k in analytic.DAE_STATES], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("case", list(analytic.CASES))
@pytest.mark.parametrize("model", ["paper", "rigid"])
def test_dynamic_run_settles_to_steady_state(case, model):
    c = analytic.get_case(case)
    p = c.params()
    tau = slowest_time_constant(p)          # 4.0 s for the paper's numbers
    t_end = math.ceil(25 * tau)             # exp(-25) = 1.4e-11 of the initial error remains
    tr = simulate(p, c.u_L, c.u_P, t_end, dt=1e-2, model=model)
    ss = analytic.steady_state(p, c.u_L, c.u_P, model=model)
    for k in SIGNALS + ("M_L", "M_P"):
        scale = max(abs(ss[k2]) for k2 in (("i_L", "i_P") if k.startswith("i") else
                                            ("omega_L", "omega_P") if k.startswith("omega_") and k != "omega_B" else
                                            ("M_L", "M_P") if k.startswith("M") else (k,)))
        assert abs(tr[k][-1] - ss[k]) <= 1e-8 * max(scale, 1e-12) + 1e-12, (k, tr[k][-1], ss[k])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=valid_params())
def test_random_parameters_dae_equals_reduced_and_settles(p):
    tau = slowest_time_constant(p)
    t_end = 20 * tau
    dt = t_end / 2000
    t_end = dt * 2000
    u = (0.7, -0.3)
    a = simulate(p, *u, t_end, dt=dt)
    b = simulate(p, *u, t_end, dt=dt, model="paper-dae")
    assert max(rel_err(b, a, SIGNALS).values()) < 1e-8
    ss = analytic.steady_state(p, *u)
    # exp(-20) = 2e-9 of the start-up transient is left.
    for k in SIGNALS:
        peak = max(np.max(np.abs(a[k])), 1e-300)
        assert abs(a[k][-1] - ss[k]) <= 1e-7 * peak, k


# --- physics: symmetry, straight line, energy, geometry ----------------------

def mirrored(p):
    return p.replace(l_L=p.l_P, l_P=p.l_L)


@pytest.mark.parametrize("model", ["paper", "rigid"])
def test_mirror_symmetry(model):
    p = PAPER  # l_L = 0.04, l_P = 0.06: not symmetric by itself
    uL, uP = PulseTrain(0.3, 2.0), PulseTrain(0.8, 3.0, duty=0.3)
    a = simulate(p, uL, uP, 6.0, model=model)
    b = simulate(mirrored(p), uP, uL, 6.0, model=model)
    # heading +y: the mirror is x -> -x; alpha - pi/2 -> -(alpha - pi/2); left <-> right.
    pairs = [("i_L", "i_P", 1), ("omega_L", "omega_P", 1), ("v_B", "v_B", 1), ("omega_B", "omega_B", -1),
             ("x_B", "x_B", -1), ("y_B", "y_B", 1), ("x_L", "x_P", -1), ("y_L", "y_P", 1), ("x_K", "x_K", -1),
             ("y_K", "y_K", 1)]
    for s1, s2, sign in pairs:
        np.testing.assert_allclose(a[s1], sign * b[s2], rtol=0, atol=1e-9 * max(1, np.max(np.abs(a[s1]))))
    np.testing.assert_allclose(a["alpha"] - math.pi / 2, -(b["alpha"] - math.pi / 2), atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(p=valid_params())
def test_random_parameters_mirror_symmetry(p):
    a = simulate(p, 0.9, 0.2, 3.0, dt=1e-2)
    b = simulate(mirrored(p), 0.2, 0.9, 3.0, dt=1e-2)
    scale = np.max(np.abs(a["omega_B"])) + 1e-300
    np.testing.assert_allclose(a["omega_B"], -b["omega_B"], atol=1e-9 * scale)
    np.testing.assert_allclose(a["x_B"], -b["x_B"], atol=1e-12 + 1e-9 * np.max(np.abs(a["x_B"])))
    np.testing.assert_allclose(a["i_L"], b["i_P"], atol=1e-9 * np.max(np.abs(a["i_L"])))


@pytest.mark.parametrize("model", ["paper", "rigid"])
def test_symmetric_robot_and_inputs_go_straight(model):
    p = PAPER.replace(l_L=0.05, l_P=0.05)
    tr = simulate(p, PulseTrain(0.7, 3.0), PulseTrain(0.7, 3.0), 6.0, model=model)
    assert np.max(np.abs(tr["omega_B"])) < 1e-12
    assert np.max(np.abs(tr["alpha"] - math.pi / 2)) < 1e-12
    assert np.max(np.abs(tr["x_B"])) < 1e-12
    assert tr["y_B"][-1] > 0.1


@pytest.mark.parametrize("model", ["paper", "paper-dae", "rigid"])
def test_power_balance(scenario_runs, model):
    """Supply energy = losses in R, R_z, k_r, k_v, k_w + change of stored energy."""
    name, r = scenario_runs
    tr = r[{"paper": "zoh", "paper-dae": "dae", "rigid": "rigid"}[model]]
    p = analytic.get_scenario(name).params()
    E, W, budget = energy_balance(tr, p)
    # The only error is the trapezoid rule's own, estimated from f'' along the run
    # (fig8: 3.9e-4 J of 113 J; measured 3.7e-4 J).
    assert np.max(np.abs(E - W)) <= 1.05 * budget[-1] + 1e-9 * np.max(np.abs(W))


@settings(max_examples=15, deadline=None)
@given(p=valid_params())
def test_random_parameters_power_balance(p):
    tau = slowest_time_constant(p)
    dt = min(p.L / (p.R + 2 * p.R_z), tau) / 50
    n = 2000
    for model in ("paper", "rigid"):
        # switching on grid points: energy_balance holds the input constant per step
        tr = simulate(p, PulseTrain(0.9, 600 * dt), 0.4, n * dt, dt=dt, model=model)
        E, W, budget = energy_balance(tr, p)
        assert np.max(np.abs(E - W)) <= 1.05 * budget[-1] + 1e-8 * np.max(np.abs(W)) + 1e-15


def test_printed_sign_of_A21_breaks_the_energy_balance():
    """Errata E3: eq. (18) prints A[1,0] = +R_z/L; (17b) and physics need -R_z/L."""
    p = analytic.get_scenario("fig9").params()
    good = analytic.reduced_state_space(p)
    bad = analytic.reduced_state_space(p, as_printed=True)
    x = np.array([0.5, 0.1, 10.0, 20.0])
    u = np.array([0.0, 1.0])
    np.testing.assert_allclose(good.A @ x + good.B @ u, analytic.reduced_rhs_17(p, x, u), rtol=1e-13)
    assert abs((bad.A @ x)[1] - (good.A @ x)[1]) == pytest.approx(2 * p.R_z / p.L * 0.5)
    # The printed matrix against the 8-state model: different eigenvalues.
    ev_dae = np.sort(np.linalg.eigvals(analytic.index_reduced(p).A).real)[:4]
    assert np.allclose(np.sort(np.linalg.eigvals(good.A).real), ev_dae, rtol=1e-9)
    assert not np.allclose(np.sort(np.linalg.eigvals(bad.A).real), ev_dae, rtol=1e-3)


def test_contact_points_fit_the_pose(scenario_runs):
    name, r = scenario_runs
    tr = r["zoh"]
    p = analytic.get_scenario(name).params()
    t, dt = tr.t, tr.t[1] - tr.t[0]
    h = np.stack([np.cos(tr["alpha"]), np.sin(tr["alpha"])], 1)
    n = np.stack([-h[:, 1], h[:, 0]], 1)
    B = tr.select(("x_B", "y_B"))
    Lp, Pp, Kp = tr.select(("x_L", "y_L")), tr.select(("x_P", "y_P")), tr.select(("x_K", "y_K"))
    # Constant distances, to roundoff.
    assert np.max(np.abs(np.linalg.norm(Lp - Pp, axis=1) - p.track)) < 1e-13
    c = math.hypot(0.5 * (p.l_P - p.l_L), p.l_K)
    assert np.max(np.abs(np.linalg.norm(Kp - B, axis=1) - c)) < 1e-13
    # Left is left: L on the left of the heading, P on the right.
    assert np.all(np.einsum("ij,ij->i", Lp - B, n) > 0) and np.all(np.einsum("ij,ij->i", Pp - B, n) < 0)
    # A wheel contact moves along the heading, never sideways, at its own rolling speed r_G*w.
    # Central differences: error dt^2/6 |d3x/dt3| <~ 1e-6 * 0.1 m/s^3 here.
    for pts, w in ((Lp, tr["omega_L"]), (Pp, tr["omega_P"])):
        vel = (pts[2:] - pts[:-2]) / (2 * dt)
        lateral = np.einsum("ij,ij->i", vel, n[1:-1])
        along = np.einsum("ij,ij->i", vel, h[1:-1])
        keep = np.abs(np.diff(tr["u_L"], 2)) + np.abs(np.diff(tr["u_P"], 2)) == 0
        assert np.max(np.abs(lateral[keep])) < 1e-7
        assert np.max(np.abs(along - p.r_G * w[1:-1])[keep]) < 1e-6


def test_printed_contact_points_fail_the_pose_checks():
    """Errata E8/E9: eq. (10) as printed moves the wheels sideways and puts K on the axle line."""
    p = PAPER.replace(l_L=0.05, l_P=0.05)
    alpha = np.linspace(0, 2 * np.pi, 73)
    pr = analytic.geometry.contact_points_as_printed(p, 0 * alpha, 0 * alpha, alpha)
    ok = analytic.geometry.contact_points(p, 0 * alpha, 0 * alpha, alpha)
    n = np.stack([-np.sin(alpha), np.cos(alpha)], 1)
    # At the paper's start heading alpha = pi/2 the printed wheels are right...
    k = 18
    assert alpha[k] == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(pr["L"][k], ok["L"][k], atol=1e-15)
    # ...elsewhere the printed L is not on the left normal (it is reflected about the heading).
    side = np.einsum("ij,ij->i", pr["L"], n) / p.l_L
    assert np.min(side) < -0.99
    # The printed caster sits on the axle line (no triangle) at the start heading.
    h = np.array([np.cos(alpha[k]), np.sin(alpha[k])])
    assert abs(pr["K"][k] @ h) < 1e-15 and abs(ok["K"][k] @ h - p.l_K) < 1e-15


# --- the rigid-body variant ----------------------------------------------------

@pytest.mark.parametrize("name", ["fig9", "fig10"])
def test_rigid_reduces_to_paper_at_zero_cog_offset(name):
    p = PAPER.replace(l_T=0.0)
    a = analytic.simulate_scenario(name, p, model="rigid")
    b = analytic.simulate_scenario(name, p, model="paper")
    # ODE path vs exact: the ODE budget (2e-8 relative, 1e-9 m).
    assert max(rel_err(a, b, SIGNALS).values()) < 2e-8
    assert max(abs_err(a, b, POSE).values()) < 1e-9
    assert analytic.steady_state(p, 0, 1, "rigid") == pytest.approx(analytic.steady_state(p, 0, 1), rel=1e-9)


def test_rigid_differs_from_paper_by_the_cog_terms():
    # With l_T != 0 the difference is real and scales with l_T (first order).
    def gap(l_T):
        p = PAPER.replace(l_T=l_T, l_L=0.05, l_P=0.05)
        return abs(analytic.steady_state(p, 0, 1, "rigid")["omega_L"] - analytic.steady_state(p, 0, 1)["omega_L"])

    g1, g2 = gap(0.01), gap(0.02)
    assert g1 > 1e-3 and g2 / g1 == pytest.approx(2.0, rel=0.05)


@pytest.mark.parametrize("case,l_T", [("B", 0.02), ("B", -0.03), ("D", 0.02), ("C", 0.05)])
def test_rigid_steady_turn_closed_form_pins_the_signs_of_the_cog_terms(case, l_T):
    """In a steady turn (dw/dt = 0) the chassis balances (R1), (R3) of docs/rigid-body.md hold with
    the signs derived there:

        F_L + F_P           = k_v v_B - m l_T w_B^2        (centrifugal force along the heading)
        -l_L F_L + l_P F_P  = k_w w_B + m l_T v_B w_B      (transport term in the yaw balance)

    with F_x = (K i_x - k_r w_x) / r_G from the steady currents and speeds. A flipped sign misses by
    2 m l_T w_B^2 (or 2 m l_T v_B w_B), far above the Newton solve's 1e-9; the tests above (power
    balance, first-order scaling) cannot see the sign.
    """
    c = analytic.get_case(case)
    p = c.params(PAPER.replace(l_T=l_T))
    ss = analytic.steady_state(p, c.u_L, c.u_P, model="rigid")
    F_L = (p.K * ss["i_L"] - p.k_r * ss["omega_L"]) / p.r_G
    F_P = (p.K * ss["i_P"] - p.k_r * ss["omega_P"]) / p.r_G
    v, w = ss["v_B"], ss["omega_B"]
    cf, tr = p.m * l_T * w * w, p.m * l_T * v * w
    r1 = F_L + F_P - (p.k_v * v - cf)
    r3 = -p.l_L * F_L + p.l_P * F_P - (p.k_omega * w + tr)
    scale1 = abs(F_L) + abs(F_P) + abs(p.k_v * v)
    scale3 = abs(p.l_L * F_L) + abs(p.l_P * F_P) + abs(p.k_omega * w)
    assert abs(r1) <= 1e-9 * scale1 and abs(r3) <= 1e-9 * scale3, (r1, r3)
    # the terms are resolved: each is far larger than the residual, so a sign error could not pass
    assert abs(cf) > 1e3 * max(abs(r1), 1e-12 * scale1) and abs(tr) > 1e3 * max(abs(r3), 1e-12 * scale3)
    # and the paper's steady state solves the balances without them
    sp = analytic.steady_state(p, c.u_L, c.u_P, model="paper")
    G_L = (p.K * sp["i_L"] - p.k_r * sp["omega_L"]) / p.r_G
    G_P = (p.K * sp["i_P"] - p.k_r * sp["omega_P"]) / p.r_G
    assert G_L + G_P == pytest.approx(p.k_v * sp["v_B"], rel=1e-9, abs=1e-12 * scale1)
    assert -p.l_L * G_L + p.l_P * G_P == pytest.approx(p.k_omega * sp["omega_B"], rel=1e-9)


def test_rigid_lateral_terms_do_no_work():
    """m l_T (w^2 v - v w w) = 0: the rigid model's energy balance is the paper's."""
    p = PAPER
    rm = analytic.RigidModel(p)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(size=4) * [1, 1, 60, 60]
        u = rng.uniform(-1, 1, 2)
        d = rm.rhs(x, u)
        gv, gw = analytic.kinematic_rows(p)
        v, w = gv @ x[2:], gw @ x[2:]
        Mq = analytic.mass_matrix(p)
        kin_rate = x[2:] @ Mq @ d[2:]                     # d/dt (1/2 w^T M_q w)
        power = x[2:] @ (p.K * x[:2]) - p.k_r * x[2:] @ x[2:] - p.k_v * v * v - p.k_omega * w * w
        assert kin_rate == pytest.approx(power, rel=1e-10, abs=1e-12)
