"""The callback DC motor (eq. 11a,b with R_z, eq. 12 with M = 0) on a test stand, and callback hygiene.

Test stand: chassis fixed to the world, wheels in the air. Each wheel then obeys
(motor side) J dw/dt = K i - k_r w, and the currents eq. (11a,b): a linear
4-state ODE, solved exactly here (matrix exponential). Measured errors at
dt = 1 ms over 0.3 s, relative to each signal's peak (u = (1, 0.3)):

    euler, implicitfast: 8.6e-3 / 1.2e-2 (currents), 7e-4 (speeds); ratio dt -> dt/2 = 2.02 (order 1)
    rk4:                 1.4e-8 / 3.3e-8 (currents), 2.3e-9 (speeds); ratio 16.3 (order 4)

so the tolerances below are these numbers x ~2, and the order checks accept
1.8..2.2 (order 1) and 14..18 (order 4).
"""

import mujoco
import numpy as np
import pytest
from scipy.linalg import expm

from analytic import PAPER
from diffbot_mj import MotorHandler, build_model, installed, motor_callbacks, registered_models

U = (1.0, 0.3)
T = 0.3


def exact(p, u, T, dt):
    A = np.array([[-(p.R + p.R_z) / p.L, -p.R_z / p.L, -p.K / p.L, 0],
                  [-p.R_z / p.L, -(p.R + p.R_z) / p.L, 0, -p.K / p.L],
                  [p.K / p.J, 0, -p.k_r / p.J, 0], [0, p.K / p.J, 0, -p.k_r / p.J]])
    b = np.array([u[0] * p.U_0 / p.L, u[1] * p.U_0 / p.L, 0, 0])
    M = np.zeros((5, 5))
    M[:4, :4] = A * dt
    M[:4, 4] = b * dt
    E = expm(M)
    x = np.zeros(4)
    out = [x]
    for _ in range(int(round(T / dt))):
        x = E[:4, :4] @ x + E[:4, 4]
        out.append(x)
    return np.array(out)


def stand_run(p, integrator, dt, motor="callback", u=U):
    bm = build_model(p, dt=dt, integrator=integrator, stand=True, motor=motor)
    m = bm.model
    d = mujoco.MjData(m)
    scale = 1.0 if motor == "callback" else p.U_0
    out = []
    with motor_callbacks(m, MotorHandler(m, p, bm.ids)):
        d.ctrl[:] = np.array(u) * scale
        for _ in range(int(round(T / dt)) + 1):
            mujoco.mj_forward(m, d)
            out.append([d.act[0], d.act[1], d.actuator_velocity[0], d.actuator_velocity[1]])
            mujoco.mj_step(m, d)
    return np.array(out)


def rel_err(x, xe):
    return np.max(np.abs(x - xe), axis=0) / np.max(np.abs(xe), axis=0)


@pytest.mark.parametrize("integrator,tol,order", [
    ("euler", [2e-2, 2.5e-2, 1.5e-3, 1.5e-3], 2.0),
    ("implicitfast", [2e-2, 2.5e-2, 1.5e-3, 1.5e-3], 2.0),
    ("rk4", [3e-8, 7e-8, 5e-9, 5e-9], 16.0),
])
def test_callback_motor_against_exact_solution(integrator, tol, order):
    e1 = rel_err(stand_run(PAPER, integrator, 1e-3), exact(PAPER, U, T, 1e-3))
    e2 = rel_err(stand_run(PAPER, integrator, 5e-4), exact(PAPER, U, T, 5e-4))
    assert np.all(e1 <= tol), e1
    ratio = e1 / e2
    assert np.all((ratio > 0.9 * order) & (ratio < 1.1 * order)), ratio


def test_rz_coupling_is_in_the_callback():
    """With u = (1, 0.3) the R_z coupling changes i_P by ~50 %: the exact solution
    WITHOUT R_z must be far off (the callback really couples the motors)."""
    x = stand_run(PAPER, "rk4", 1e-3)
    assert rel_err(x, exact(PAPER, U, T, 1e-3)).max() < 1e-7
    assert rel_err(x, exact(PAPER.replace(R_z=0.0), U, T, 1e-3))[1] > 0.3


def test_builtin_dcmotor_matches_callbacks_without_rz():
    """MuJoCo's dcmotor: ctrl = voltage, act = current, force K i, gear p_G.

    Budget: it integrates its current as an exact exponential filter over the
    step with the speed held, and uses the new current at once (actearly), so
    it is first order in dt under EVERY integrator. Measured at dt = 1 ms vs
    the exact solution (R_z = 0): rk4 7.7e-3 (currents) / 2.1e-3 (speeds), ratio 2
    per halving; euler 3.2e-6 / 1.8e-3.
    """
    p0 = PAPER.replace(R_z=0.0)
    xe = exact(p0, U, T, 1e-3)
    for integ, tol in (("rk4", [1.5e-2, 1.5e-2, 4e-3, 4e-3]), ("euler", [1e-5, 1e-5, 4e-3, 4e-3])):
        xb = stand_run(p0, integ, 1e-3, motor="builtin")
        assert np.all(rel_err(xb, xe) <= tol), (integ, rel_err(xb, xe))
    e1 = rel_err(stand_run(p0, "rk4", 1e-3, motor="builtin"), xe)
    e2 = rel_err(stand_run(p0, "rk4", 5e-4, motor="builtin"), exact(p0, U, T, 5e-4))
    assert np.all((e1 / e2 > 1.8) & (e1 / e2 < 2.2))
    # and the callback motor with R_z = 0 is the same model, 4th order
    assert rel_err(stand_run(p0, "rk4", 1e-3), xe).max() < 1e-7


def test_builtin_dcmotor_misses_rz():
    """With the paper's R_z = 0.2 ohm the builtin motor is the R_z = 0 model: it
    matches the exact R_z = 0 solution (first-order budget) and misses the
    coupled one by 12 % (i_L) and 54 % (i_P) of the peak for u = (1, 0.3)."""
    xb = stand_run(PAPER, "rk4", 1e-3, motor="builtin")
    assert rel_err(xb, exact(PAPER.replace(R_z=0.0), U, T, 1e-3)).max() < 1.5e-2
    miss = rel_err(xb, exact(PAPER, U, T, 1e-3))
    assert miss[0] > 0.1 and miss[1] > 0.4


def test_two_models_in_one_process_do_not_share_callbacks():
    """Two models registered at once, stepped interleaved, each with its own Params."""
    pa, pb = PAPER, PAPER.replace(U_0=5.0, R=3.0, R_z=0.0)
    runs = []
    for p in (pa, pb):
        bm = build_model(p, dt=1e-3, integrator="rk4", stand=True)
        runs.append((p, bm, mujoco.MjData(bm.model)))
    outs = [[], []]
    with motor_callbacks(runs[0][1].model, MotorHandler(runs[0][1].model, pa, runs[0][1].ids)):
        with motor_callbacks(runs[1][1].model, MotorHandler(runs[1][1].model, pb, runs[1][1].ids)):
            assert registered_models() == 2
            for k, (p, bm, d) in enumerate(runs):
                d.ctrl[:] = U
            for _ in range(int(round(T / 1e-3)) + 1):
                for k, (p, bm, d) in enumerate(runs):
                    mujoco.mj_forward(bm.model, d)
                    outs[k].append([d.act[0], d.act[1], d.actuator_velocity[0], d.actuator_velocity[1]])
                    mujoco.mj_step(bm.model, d)
    for k, (p, bm, d) in enumerate(runs):
        assert rel_err(np.array(outs[k]), exact(p, U, T, 1e-3)).max() < 1e-7
    assert not installed() and registered_models() == 0


def test_unregistered_model_falls_through_and_previous_callbacks_are_restored():
    calls = []

    def sentinel_dyn(m, d, i):
        calls.append(i)
        return 0.0

    def sentinel_passive(m, d):
        calls.append("p")

    # compile BEFORE installing any Python callback: MjSpec.compile() runs the
    # engine on a model the bindings have no Python object for, and a Python
    # callback then raises ("engine error: Python exception raised")
    bm = build_model(PAPER, stand=True)
    other = build_model(PAPER, stand=True)       # a second, unregistered model
    mujoco.set_mjcb_act_dyn(sentinel_dyn)
    mujoco.set_mjcb_passive(sentinel_passive)
    try:
        d, d2 = mujoco.MjData(bm.model), mujoco.MjData(other.model)
        with motor_callbacks(bm.model, MotorHandler(bm.model, PAPER, bm.ids)):
            assert installed()
            d.ctrl[:] = U
            mujoco.mj_step(bm.model, d)
            assert not calls                           # registered model: ours only
            mujoco.mj_step(other.model, d2)
            assert calls                               # unregistered: the previous callbacks
        assert mujoco.get_mjcb_act_dyn() is sentinel_dyn
        assert mujoco.get_mjcb_passive() is sentinel_passive
        # an exception inside the context also restores
        with pytest.raises(RuntimeError):
            with motor_callbacks(bm.model, MotorHandler(bm.model, PAPER, bm.ids)):
                raise RuntimeError("boom")
        assert mujoco.get_mjcb_act_dyn() is sentinel_dyn
    finally:
        mujoco.set_mjcb_act_dyn(None)
        mujoco.set_mjcb_passive(None)
    assert mujoco.get_mjcb_act_dyn() is None and mujoco.get_mjcb_passive() is None


def test_no_callbacks_left_after_a_run():
    from diffbot_mj import simulate_scenario
    simulate_scenario("fig9", t_end=0.01)
    assert mujoco.get_mjcb_act_dyn() is None and mujoco.get_mjcb_passive() is None


def test_chassis_drag_generalized_force():
    """mjcb_passive adds exactly -k_v v_B along the heading at B and -k_w w_B about z."""
    p = PAPER.replace(k_v=0.7, k_omega=1.9)
    bm = build_model(p)
    m, d = bm.model, mujoco.MjData(bm.model)
    a = 0.3
    d.qpos[3:7] = [np.cos(a / 2), 0, 0, np.sin(a / 2)]
    d.qvel[0:3] = [0.2 * np.cos(a), 0.2 * np.sin(a), 0.0]     # v_B = 0.2 along the heading
    d.qvel[3:6] = [0.0, 0.0, 0.5]                            # w_B = 0.5 (body z = world z here)
    mujoco.mj_forward(m, d)
    base = d.qfrc_passive.copy()                              # no callbacks: joint damping only
    with motor_callbacks(m, MotorHandler(m, p, bm.ids)):
        mujoco.mj_forward(m, d)
        extra = d.qfrc_passive - base
    np.testing.assert_allclose(extra[0:3], [-0.7 * 0.2 * np.cos(a), -0.7 * 0.2 * np.sin(a), 0.0], atol=1e-15)
    np.testing.assert_allclose(extra[3:6], [0.0, 0.0, -1.9 * 0.5], atol=1e-15)
    np.testing.assert_allclose(extra[6:], 0.0, atol=0)
