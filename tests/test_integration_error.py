"""RK4's truncation error on the paper's model, and its place in the agreement budget.

The agreement tolerance against the rigid model is the contacts' share (first order in dt) plus twice RK4's
truncation error computed for the run (analytic.integration_error). At dt = 10 ms on fig9 the second part
dominates: MuJoCo's i_L error against the rigid model is 5.93e-4 of its peak, the computed one 5.93e-4, and
the contacts' share scaled from 1 ms only 2e-4, so without it the run failed its own check.
"""

import numpy as np
import pytest
import scipy.linalg as sla

import analytic
import analytic.integration_error as ie
from analytic.linear import reduced_state_space
from diffbot_mj.comparison._compare import INTEGRATION_MARGIN
from diffbot_mj.comparison import compare

FIG9 = analytic.get_scenario("fig9")
P9 = FIG9.params(analytic.PAPER)


def test_it_equals_rk4_stepped_on_the_ode_beside_the_exact_hold():
    """An independent implementation: the classical four stages on x' = A x + B u, the exact hold by
    scipy's expm, stepped one by one (the module decouples the modes instead)."""
    ss = reduced_state_space(P9)
    A, B, C = ss.A, ss.B, ss.C
    dt, n = 0.008, 1250                                    # the first 10 s of fig9
    ex = sla.expm(dt * np.block([[A, B], [np.zeros((2, 6))]]))
    f = lambda x, u: A @ x + B @ u
    x, x4, worst = np.zeros(4), np.zeros(4), np.zeros(6)
    for k in range(n):
        u = np.array([FIG9.u_L(k * dt), FIG9.u_P(k * dt)])
        k1 = f(x4, u)
        k2 = f(x4 + dt / 2 * k1, u)
        k3 = f(x4 + dt / 2 * k2, u)
        k4 = f(x4 + dt * k3, u)
        x4 = x4 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = ex[:4, :4] @ x + ex[:4, 4:] @ u
        e = x4 - x
        worst = np.maximum(worst, np.abs(np.concatenate([e, C @ e])))
    got = ie.rk4_error(P9, FIG9.u_L, FIG9.u_P, n * dt, dt)
    for s, w in zip(ie.SIGNALS, worst):
        assert got[s] == pytest.approx(w, rel=1e-7), s


def test_rk4s_error_is_fourth_order_in_the_step():
    e10 = ie.rk4_error(P9, FIG9.u_L, FIG9.u_P, FIG9.t_end, 0.010)
    e5 = ie.rk4_error(P9, FIG9.u_L, FIG9.u_P, FIG9.t_end, 0.005)
    # global error O(h^4): halving the step divides it by 16 as h -> 0; measured 19.3-20.3 from 10 to
    # 5 ms (the next order still adds a quarter at h |lambda| = 0.48) and 17.5-18.2 from 5 to 2.5 ms
    e25 = ie.rk4_error(P9, FIG9.u_L, FIG9.u_P, FIG9.t_end, 0.0025)
    for s in ("i_L", "i_P", "omega_L"):
        assert 16 <= e5[s] / e25[s] <= e10[s] / e5[s] <= 24, (s, e10[s] / e5[s], e5[s] / e25[s])


def test_mujoco_at_10_ms_fails_only_by_rk4s_own_error_which_the_budget_now_holds():
    res = compare("fig9", dt=0.010)
    assert res.ok, res.failures
    measured = res.metrics["models"]["rigid"]["signals"]["i_L"]
    computed = ie.rk4_error(P9, FIG9.u_L, FIG9.u_P, FIG9.t_end, 0.010)["i_L"]
    # MuJoCo's error is RK4's plus the contacts' (2.2e-6 of the peak at 1 ms, first order: ~2e-5 here)
    assert computed == pytest.approx(measured["max_abs"], rel=0.05)
    tol = res.metrics["tolerances"]
    assert measured["max_rel"] > tol["signal_rel"]                     # the contacts' share alone would fail it
    c = next(c for c in res.checks if c.name == "agreement with rigid model: i_L")
    assert c.tolerance == pytest.approx(tol["signal_rel"] + INTEGRATION_MARGIN * computed / measured["scale"])
    assert "RK4 truncation" in c.message


def test_a_mode_outside_rk4s_stability_region_has_no_finite_budget():
    # k_r = 2000 N m s: the yaw mode's h |lambda| at 1 ms is far beyond RK4's 2.79 (MuJoCo warns a bad qvel)
    p = P9.replace(k_r=2000.0)
    assert np.max(np.abs(np.linalg.eigvals(reduced_state_space(p).A))) * 1e-3 > 2.79
    got = ie.rk4_error(p, FIG9.u_L, FIG9.u_P, FIG9.t_end, 1e-3)
    assert all(v == float("inf") for v in got.values())
