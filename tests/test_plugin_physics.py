"""diffbot.dcmotor on the diffbot robot: parity with the Python callbacks, state handling, rollout.

Reference: the other engineer's callback motor (diffbot_mj.motors, mjcb_act_dyn +
mjcb_passive) on the same robot (diffbot_mj.robot.build_model(motor="callback")).
Scenario: fig. 9 of the paper, u_L = 0, u_P = 1 from rest, dt = 1 ms.
"""

import copy

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from analytic import PAPER
from diffbot_mj import robot, motors, native

FIG9 = (0.0, 1.0)
PARITY_RTOL = 1e-12
QUANTITIES = ("x_B", "y_B", "alpha", "omega_wheel_L", "omega_wheel_P", "i_L", "i_P")


@pytest.fixture(scope="module", autouse=True)
def _loaded():
    native.load()


def _record(m, d, n, callback=None):
    """(n, 7): x_B, y_B, heading (unwrapped later), wheel speeds, currents; and the full states."""
    X = np.empty((n, 7))
    S = np.empty((n, m.nq + m.nv + m.na))

    def run():
        for k in range(n):
            mujoco.mj_step(m, d)
            q = d.qpos
            X[k] = (q[0], q[1], 2.0 * np.arctan2(q[6], q[3]), d.qvel[6], d.qvel[7], d.act[0], d.act[1])
            S[k, :m.nq] = q
            S[k, m.nq:m.nq + m.nv] = d.qvel
            S[k, m.nq + m.nv:] = d.act

    if callback is None:
        run()
    else:
        with motors.motor_callbacks(m, callback):
            run()
    X[:, 2] = np.unwrap(X[:, 2])
    return X, S


def _callback_run(integrator, n, drag=True):
    bm = robot.build_model(PAPER, 1e-3, integrator, "callback")
    d = mujoco.MjData(bm.model)
    d.ctrl[:] = FIG9
    return _record(bm.model, d, n, motors.MotorHandler(bm.model, PAPER, bm.ids, drag=drag))


def _plugin_run(integrator, n, drag=True):
    bm = robot.build_model(PAPER, 1e-3, integrator, "plugin", plugin_drag=drag)
    d = mujoco.MjData(bm.model)
    d.ctrl[:] = FIG9
    return _record(bm.model, d, n)


def _rel(A, B):
    return np.abs(A - B).max(axis=0) / np.abs(A).max(axis=0)


@pytest.mark.parametrize("integrator, seconds", [("euler", 5.0), ("implicitfast", 5.0), ("rk4", 20.0)])
def test_parity_with_callback_motor(integrator, seconds):
    n = int(round(seconds / 1e-3))
    A, _ = _callback_run(integrator, n)
    B, _ = _plugin_run(integrator, n)
    rel = _rel(A, B)
    worst = dict(zip(QUANTITIES, rel))
    assert rel.max() <= PARITY_RTOL, worst
    # it really drove: the robot turned and the currents are the fig. 9 ones
    assert abs(A[-1, 2]) > 1.0 and A[-1, 6] > 1.0


@pytest.mark.parametrize("integrator", ["euler", "implicitfast", "rk4"])
def test_motor_alone_is_bit_identical_to_callback(integrator):
    # without the drag (whose velocity the plugin takes from mj_objectVelocity at
    # site B, the callback from the free joint's qvel: equal up to roundoff), the
    # plugin's arithmetic is the callback's, operation for operation
    _, SA = _callback_run(integrator, 1500, drag=False)
    _, SB = _plugin_run(integrator, 1500, drag=False)
    np.testing.assert_array_equal(SA, SB)


def test_plugin_model_differs_from_callback_model_only_in_the_actuators():
    a = robot.build_model(PAPER, 1e-3, "rk4", "callback").model
    b = robot.build_model(PAPER, 1e-3, "rk4", "plugin").model
    allowed = {"actuator_dyntype", "actuator_plugin", "nplugin", "plugin", "plugin_stateadr", "plugin_statenum",
               "plugin_attr", "plugin_attradr", "name_pluginadr", "names", "names_map", "npluginattr",
               "plugin_actuator", "actuator_gaintype", "actuator_biastype", "nbuffer", "nnames", "nnames_map"}
    differ = []
    for name in dir(a):
        if name.startswith("_") or name in allowed:
            continue
        try:
            x, y = getattr(a, name), getattr(b, name)
        except Exception:
            continue
        if isinstance(x, np.ndarray) and (x.shape != y.shape or not np.array_equal(x, y)):
            differ.append(name)
        elif isinstance(x, (int, float)) and x != y:
            differ.append(name)
    assert differ == []
    assert a.opt.timestep == b.opt.timestep and a.opt.integrator == b.opt.integrator


def test_stand_matches_the_linear_motor_model():
    # wheels in the air: eq. (11), (12) with M = 0 are linear, x' = A x + B u,
    # x = (i_L, i_P, w_L, w_P) motor side; the exact solution via expm
    from scipy.linalg import expm

    p = PAPER
    bm = robot.build_model(p, 1e-3, "rk4", "plugin", stand=True)
    A = np.array([[-(p.R + p.R_z) / p.L, -p.R_z / p.L, -p.K / p.L, 0],
                  [-p.R_z / p.L, -(p.R + p.R_z) / p.L, 0, -p.K / p.L],
                  [p.K / p.J, 0, -p.k_r / p.J, 0],
                  [0, p.K / p.J, 0, -p.k_r / p.J]])
    b = np.array([FIG9[0] * p.U_0 / p.L, FIG9[1] * p.U_0 / p.L, 0, 0])
    t = 2.0
    M = expm(np.block([[A, b[:, None]], [np.zeros((1, 5))]]) * t)
    x_exact = M[:4, 4]
    m = bm.model
    d = mujoco.MjData(m)
    d.ctrl[:] = FIG9
    for _ in range(int(round(t / m.opt.timestep))):
        mujoco.mj_step(m, d)
    x = np.array([d.act[0], d.act[1], p.p_G * d.qvel[0], p.p_G * d.qvel[1]])
    np.testing.assert_allclose(x, x_exact, rtol=1e-7, atol=1e-9)


def _state(m, d):
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s, spec)
    return s


def _steps(m, d, n):
    out = []
    for _ in range(n):
        mujoco.mj_step(m, d)
        out.append(_state(m, d))
    return np.array(out)


def test_mjdata_copy_and_reset():
    m = robot.build_model(PAPER, 1e-3, "rk4", "plugin").model
    d = mujoco.MjData(m)
    d.ctrl[:] = FIG9
    first = _steps(m, d, 300)
    # copies continue exactly like the original
    c1 = copy.copy(d)
    c2 = copy.deepcopy(d)
    c3 = mujoco.MjData(m)
    mujoco.mj_copyData(c3, m, d)
    ref = _steps(m, d, 200)
    for c in (c1, c2, c3):
        np.testing.assert_array_equal(_steps(m, c, 200), ref)
    del c1, c2  # destroy of copies leaves the others working
    mujoco.mj_step(m, c3)
    # reset: currents back to 0, the same trajectory again
    mujoco.mj_resetData(m, d)
    assert np.all(d.act == 0)
    d.ctrl[:] = FIG9
    np.testing.assert_array_equal(_steps(m, d, 300), first)


def test_keyframe_carries_the_currents():
    bm = robot.build_model(PAPER, 1e-3, "rk4", "plugin")
    m = bm.model
    d = mujoco.MjData(m)
    d.ctrl[:] = FIG9
    _steps(m, d, 400)
    assert d.act[1] > 1.0
    s = robot.build_spec(PAPER, "plugin", bm.outrigger)
    s.option.timestep = m.opt.timestep
    s.option.integrator = m.opt.integrator
    for g in s.geoms:
        if g.name.endswith("_collision") and g.name != "chassis_collision":
            g.solref = [bm.contact_timeconst, 1.0]
    s.add_key(name="driving", time=d.time, qpos=d.qpos, qvel=d.qvel, act=d.act, ctrl=d.ctrl)
    mk = s.compile()
    np.testing.assert_array_equal(mk.key_act[0], d.act)
    dk = mujoco.MjData(mk)
    mujoco.mj_resetDataKeyframe(mk, dk, 0)
    np.testing.assert_array_equal(dk.act, d.act)
    np.testing.assert_array_equal(dk.ctrl, d.ctrl)
    # with the solver's warm start copied too, the keyframe continues exactly
    dk.qacc_warmstart[:] = d.qacc_warmstart
    np.testing.assert_array_equal(_steps(mk, dk, 200), _steps(m, d, 200))
    # keyframe round trip through mj_setKeyframe as well
    mujoco.mj_setKeyframe(mk, dk, 0)
    np.testing.assert_array_equal(mk.key_act[0], dk.act)


def test_rollout_threads_match_serial_stepping_bit_for_bit():
    m = robot.build_model(PAPER, 1e-3, "rk4", "plugin").model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    s0 = _state(m, d)
    nb, ns = 6, 400
    ctrl = np.zeros((nb, ns, m.nu))
    for b in range(nb):
        ctrl[b, :, 0] = 0.2 * b
        ctrl[b, :, 1] = 1.0 - 0.1 * b
    init = np.tile(s0, (nb, 1))
    serial = np.empty((nb, ns, s0.size))
    for b in range(nb):
        dd = mujoco.MjData(m)
        mujoco.mj_setState(m, dd, init[b], spec)
        for k in range(ns):
            dd.ctrl[:] = ctrl[b, k]
            mujoco.mj_step(m, dd)
            mujoco.mj_getState(m, dd, serial[b, k], spec)
    one, _ = rollout.rollout(m, mujoco.MjData(m), init, ctrl)
    two, _ = rollout.rollout(m, [mujoco.MjData(m) for _ in range(2)], init, ctrl)
    with rollout.Rollout(nthread=3) as r:
        three, _ = r.rollout(m, [mujoco.MjData(m) for _ in range(3)], init, ctrl)
    np.testing.assert_array_equal(one, serial)
    np.testing.assert_array_equal(two, serial)
    np.testing.assert_array_equal(three, serial)
    assert not np.array_equal(serial[0], serial[-1])  # the batches really differ


def test_finite_difference_derivatives_see_the_motor_coupling():
    # mjd_transitionFD steps perturbed copies of the data: the plugin works there
    # too. The currents advance by one explicit Euler step (implicitfast), so
    #   d i_x' / d u_x = dt U0 / L,   d i_x' / d u_y = 0,
    #   d i_L' / d i_P = d i_P' / d i_L = -dt R_z / L   (the shared supply),
    #   d i_x' / d i_x = 1 - dt (R + R_z) / L
    bm = robot.build_model(PAPER, 1e-3, "implicitfast", "plugin")
    m = bm.model
    d = mujoco.MjData(m)
    d.ctrl[:] = FIG9
    _steps(m, d, 100)
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    B = np.zeros((nx, m.nu))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, B, None, None)
    ia = slice(2 * m.nv, nx)
    dt, p = m.opt.timestep, PAPER
    np.testing.assert_allclose(B[ia], np.eye(2) * dt * p.U_0 / p.L, rtol=1e-6, atol=1e-9)
    expect = np.array([[1 - dt * (p.R + p.R_z) / p.L, -dt * p.R_z / p.L],
                       [-dt * p.R_z / p.L, 1 - dt * (p.R + p.R_z) / p.L]])
    np.testing.assert_allclose(A[ia, ia], expect, rtol=1e-6, atol=1e-9)
