"""diffbot.dcmotor: bad configurations fail at load with the reason, never crash.

A minimal robot of its own (a free chassis with two wheel hinges), so these
tests do not depend on the full diffbot model.
"""

import mujoco
import numpy as np
import pytest

from diffbot_mj import native, robot

GOOD = {"R": "2", "L": "0.05", "K": "0.1", "R_z": "0.2", "U0": "10", "site": "B", "k_v": "0.1", "k_omega": "1.35"}
ACTS = ('<plugin name="left" joint="jl" instance="m" actdim="1" gear="25"/>'
        '<plugin name="right" joint="jr" instance="m" actdim="1" gear="25"/>')


@pytest.fixture(scope="module", autouse=True)
def _loaded():
    native.load()


def robot_xml(cfg=GOOD, acts=ACTS, extra=""):
    c = "".join(f'<config key="{k}" value="{v}"/>' for k, v in cfg.items())
    return f"""<mujoco>
  <extension><plugin plugin="diffbot.dcmotor"><instance name="m">{c}</instance></plugin></extension>
  <worldbody>
    <site name="world_site"/>
    <body name="chassis" pos="0 0 1">
      <freejoint/><geom size=".1" mass="1"/><site name="B"/>
      <body pos="0 .1 0"><joint name="jl" axis="0 1 0" armature="1"/><geom size=".05" mass=".1"/></body>
      <body pos="0 -.1 0"><joint name="jr" axis="0 1 0" armature="1"/><geom size=".05" mass=".1"/></body>
    </body>
  </worldbody>
  <tendon><fixed name="tl"><joint joint="jl" coef="1"/></fixed></tendon>
  <actuator>{acts}</actuator>{extra}
</mujoco>"""


def without(key):
    return {k: v for k, v in GOOD.items() if k != key}


def test_good_configuration_loads_and_steps():
    m = mujoco.MjModel.from_xml_string(robot_xml())
    assert m.nplugin == 1 and m.na == 2 and list(m.actuator_plugin) == [0, 0]
    d = mujoco.MjData(m)
    d.ctrl[:] = [0.5, 1.0]
    for _ in range(50):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.act)) and d.act[0] > 0 and d.act[1] > d.act[0]


@pytest.mark.parametrize("cfg, message", [
    (without("R"), "missing config attribute 'R'"),
    (without("L"), "missing config attribute 'L'"),
    (without("K"), "missing config attribute 'K'"),
    (without("R_z"), "missing config attribute 'R_z'"),
    (without("U0"), "missing config attribute 'U0'"),
    ({**GOOD, "R": ""}, "missing config attribute 'R'"),   # MuJoCo stores an absent attribute as ""
    ({**GOOD, "R": "0"}, "R = '0' is outside its range (allowed: > 0 ohm"),
    ({**GOOD, "L": "-0.05"}, "L = '-0.05' is outside its range (allowed: > 0 H"),
    ({**GOOD, "K": "0"}, "K = '0' is outside its range (allowed: > 0 N*m/A = V*s/rad"),
    ({**GOOD, "U0": "-10"}, "U0 = '-10' is outside its range (allowed: > 0 V"),
    ({**GOOD, "R_z": "-0.1"}, "R_z = '-0.1' is outside its range (allowed: >= 0 ohm"),
    ({**GOOD, "k_v": "-1"}, "k_v = '-1' is outside its range (allowed: >= 0 kg/s"),
    ({**GOOD, "k_omega": "-1"}, "k_omega = '-1' is outside its range (allowed: >= 0 N*m*s/rad"),
    ({**GOOD, "R": "two"}, "R = 'two' is not a number (allowed: > 0 ohm"),
    ({**GOOD, "R": "2 ohm"}, "R = '2 ohm' is not a number"),
    ({**GOOD, "R": "0x10"}, "R = '0x10' is not a number"),             # strtod alone would read 16
    ({**GOOD, "R": " "}, "R = ' ' is not a number"),
    ({**GOOD, "R_z": "1e-400"}, None),                                 # underflows to 0, as float() does
    ({**GOOD, "L": "inf"}, "L = 'inf' is not finite"),
    ({**GOOD, "K": "nan"}, "K = 'nan' is not finite"),
    ({**GOOD, "U0": "1e999"}, "U0 = '1e999' is not finite"),
    ({**GOOD, "site": "nowhere"}, "site = 'nowhere' names no site"),
    ({**GOOD, "site": "world_site"}, "is on the world body"),
    (without("k_v"), "needs all of 'site', 'k_v' and 'k_omega'"),
    (without("site"), "needs all of 'site', 'k_v' and 'k_omega'"),
], ids=lambda x: x if isinstance(x, str) else ("accepted" if x is None else None))
def test_bad_attribute_fails_at_load(cfg, message):
    if message is None:
        mujoco.MjModel.from_xml_string(robot_xml(cfg))
        return
    with pytest.raises(ValueError, match="diffbot.dcmotor instance 'm'") as e:
        mujoco.MjModel.from_xml_string(robot_xml(cfg))
    assert message in str(e.value)


def test_unknown_attribute_is_rejected_by_mujoco():
    with pytest.raises(ValueError, match="unrecognized attribute 'plugin:Rz'"):
        mujoco.MjModel.from_xml_string(robot_xml({**GOOD, "Rz": "0.2"}))


ONE = '<plugin joint="jl" instance="m" actdim="1"/>'


@pytest.mark.parametrize("acts, message", [
    ("", "drives 0 actuator(s); it must drive exactly 2"),
    (ONE, "drives 1 actuator(s); it must drive exactly 2"),
    (ONE * 3, "drives 3 actuator(s); it must drive exactly 2"),
    ('<plugin joint="jl" instance="m"/><plugin joint="jr" instance="m"/>', "has 0 activation(s)"),
    ('<plugin joint="jl" instance="m" actdim="2"/><plugin joint="jr" instance="m" actdim="2"/>',
     "has 2 activation(s)"),
    (ONE + '<plugin joint="jr" instance="m" actdim="1" dyntype="filter"/>', 'has dyntype "filter"'),
    (ONE + '<plugin joint="jr" instance="m" actdim="1" dyntype="integrator"/>', 'has dyntype "integrator"'),
    (ONE + '<plugin name="userdyn" joint="jr" instance="m" actdim="1" dyntype="user"/>',
     "actuator 1 'userdyn' has dyntype \"user\"; it must be \"none\""),
    (ONE + '<plugin name="ontendon" tendon="tl" instance="m" actdim="1"/>', "must act on a joint"),
], ids=["none", "one", "three", "actdim0", "actdim2", "filter", "integrator", "user", "tendon"])
def test_bad_actuators_fail_at_load(acts, message):
    with pytest.raises(ValueError, match="diffbot.dcmotor instance 'm'") as e:
        mujoco.MjModel.from_xml_string(robot_xml(acts=acts))
    assert message in str(e.value)


def test_bad_model_fails_when_making_mjdata_too():
    # a compiled model made invalid afterwards (as a model loaded from MJB
    # could be): mujoco.MjData raises, the process survives
    m = mujoco.MjModel.from_xml_string(robot_xml())
    m.actuator_plugin[1] = -1
    with pytest.raises(mujoco.FatalError, match="drives 1 actuator"):
        mujoco.MjData(m)
    m.actuator_plugin[1] = 0
    mujoco.mj_step(m, mujoco.MjData(m))


def test_zero_supply_resistance_and_no_drag_are_valid():
    cfg = {k: GOOD[k] for k in ("R", "L", "K", "U0")} | {"R_z": "0"}
    m = mujoco.MjModel.from_xml_string(robot_xml(cfg))
    d = mujoco.MjData(m)
    d.qvel[:6] = [0.3, 0.2, 0, 0, 0, 0.5]
    d.qvel[6:8] = [1.0, -2.0]
    d.ctrl[:] = [1.0, -1.0]
    mujoco.mj_forward(m, d)
    # no drag: the only passive forces are MuJoCo's own (none here)
    np.testing.assert_array_equal(d.qfrc_passive, 0.0)
    # R_z = 0: each motor alone, L di/dt = u U0 - K w - R i (act = 0 here)
    w = d.actuator_velocity
    np.testing.assert_allclose(d.act_dot, (np.array([1.0, -1.0]) * 10 - 0.1 * w) / 0.05, rtol=1e-15)


def test_act_dot_force_and_drag_values():
    m = mujoco.MjModel.from_xml_string(robot_xml())
    d = mujoco.MjData(m)
    d.qpos[3:7] = [np.cos(0.3), 0, 0, np.sin(0.3)]           # heading 0.6 rad
    d.qvel[:6] = [0.3, 0.2, 0.0, 0.0, 0.0, 0.5]             # free joint: world lin. vel., local ang. vel.
    d.qvel[6:8] = [1.0, -2.0]
    d.act[:] = [0.7, -0.4]
    d.ctrl[:] = [0.5, 2.0]                                   # no ctrlrange: used as given
    mujoco.mj_forward(m, d)
    iL, iP = d.act
    w = 25 * d.qvel[6:8]
    np.testing.assert_allclose(d.actuator_velocity, w, rtol=1e-15)
    expect = (np.array([0.5, 2.0]) * 10 - 0.1 * w - 2 * d.act - 0.2 * (iL + iP)) / 0.05
    np.testing.assert_allclose(d.act_dot, expect, rtol=1e-14)
    np.testing.assert_allclose(d.actuator_force, 0.1 * d.act, rtol=1e-15)
    np.testing.assert_allclose(d.qfrc_actuator[6:8], 25 * 0.1 * d.act, rtol=1e-15)
    # drag: -k_v v_B h at B, -k_omega w_B about z, w_B = 0.5 (local z = world z here)
    h = np.array([np.cos(0.6), np.sin(0.6), 0.0])
    vB = 0.3 * h[0] + 0.2 * h[1]
    f = np.zeros(6)
    f[:3] = -0.1 * vB * h                                    # B is the body origin: no moment
    f[5] = -1.35 * 0.5
    np.testing.assert_allclose(d.qfrc_passive[:6], f, rtol=1e-13, atol=1e-16)


def test_ctrlrange_clamps_the_duty():
    acts = ACTS.replace('gear="25"', 'gear="25" ctrlrange="-1 1"')
    m = mujoco.MjModel.from_xml_string(robot_xml(acts=acts))
    d = mujoco.MjData(m)
    d.ctrl[:] = [3.0, -7.0]
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.act_dot, np.array([1.0, -1.0]) * 10 / 0.05, rtol=1e-15)


def test_actearly_and_disabled_actuator_groups_follow_mujoco_semantics():
    acts = ACTS.replace('gear="25"/>', 'gear="25" actearly="true"/>', 1).replace(
        '<plugin name="right"', '<plugin name="right" group="3"')
    m = mujoco.MjModel.from_xml_string(robot_xml(acts=acts))
    assert list(m.actuator_actearly) == [1, 0]
    d = mujoco.MjData(m)
    d.act[:] = [0.7, -0.4]
    d.ctrl[:] = [1.0, 1.0]
    mujoco.mj_forward(m, d)
    # actearly: the force uses the current after this step's Euler update
    assert d.actuator_force[0] == pytest.approx(0.1 * (0.7 + m.opt.timestep * d.act_dot[0]), rel=1e-15)
    assert d.actuator_force[1] == pytest.approx(0.1 * -0.4, rel=1e-15)
    # group 3 disabled: no force from the right motor (and MuJoCo integrates its current with act_dot = 0)
    m.opt.disableactuator = 1 << 3
    mujoco.mj_forward(m, d)
    assert d.actuator_force[1] == 0.0 and d.actuator_force[0] != 0.0


# --------------------------------------------------------------------------- wiring

TWO_ON_JL = ('<plugin name="left" joint="jl" instance="m" actdim="1" gear="25"/>'
             '<plugin name="right" joint="jl" instance="m" actdim="1" gear="25"/>')


def _xml_with(**replace):
    xml = robot_xml()
    for old, new in replace.values():
        assert old in xml, old
        xml = xml.replace(old, new)
    return xml


JR = '<joint name="jr" axis="0 1 0" armature="1"/>'


@pytest.mark.parametrize("xml, message", [
    (robot_xml(acts=TWO_ON_JL), "actuators 0 'left' and 1 'right' both drive joint 'jl'"),
    (_xml_with(j=(JR, JR.replace('axis=', 'type="slide" axis='))),
     "actuator 1 'right' drives joint 'jr' of type slide; a motor turns a wheel: the joint must be a hinge"),
    (_xml_with(j=(JR + '<geom size=".05" mass=".1"/></body>', '<geom size=".05" mass=".1"/></body>'),
               k=('<joint name="jl" axis="0 1 0" armature="1"/>',
                  '<joint name="jl" axis="0 1 0" armature="1"/>' + JR.replace('0 1 0', '1 0 0'))),
     "joints 'jl' and 'jr' are on the same body"),
    (_xml_with(s=('<site name="B"/>', ''), w=('</worldbody>', '<body name="other" pos="2 0 1"><freejoint/>'
                                             '<geom size=".1"/><site name="B"/></body></worldbody>')),
     "the wheel joint 'jl' is not on a body below the chassis body of site 'B'"),
    (_xml_with(s=('<site name="B"/>', ''), j=(JR, JR + '<site name="B"/>')),
     "the wheel joint 'jl' is not on a body below the chassis body of site 'B'"),
    (robot_xml(acts=ACTS.replace('gear="25"/>', 'gear="-25"/>', 1)),
     "actuator 0 'left' has gear -25; it is the gearbox ratio p_G (allowed: > 0, finite)"),
    (robot_xml(acts=ACTS.replace('gear="25"/>', 'gear="0"/>', 1)), "actuator 0 'left' has gear 0"),
    (robot_xml(acts=ACTS.replace('gear="25"', 'gear="25" ctrlrange="-2 2"')),
     "actuator 0 'left' has ctrlrange [-2, 2]; the control is the duty u"),
], ids=["one-joint", "slide", "one-body", "site-elsewhere", "site-on-wheel", "gear-negative", "gear-zero",
        "duty-range"])
def test_impossible_wiring_fails_at_load(xml, message):
    with pytest.raises(ValueError, match="diffbot.dcmotor instance 'm'") as e:
        mujoco.MjModel.from_xml_string(xml)
    assert message in str(e.value)


def test_duty_range_within_one_is_valid():
    mujoco.MjModel.from_xml_string(robot_xml(acts=ACTS.replace('gear="25"', 'gear="25" ctrlrange="0 0.5"')))


# --------------------------------------------------------------------------- current-loop stability

# Independent of the C code: the common-mode eigenvalue of the current loop is
# -(R + 2 R_z)/L; an explicit Euler update of act (MuJoCo's Euler, implicit and
# implicitfast) multiplies it by 1 + h lambda, RK4 by P(h lambda) with
# P(x) = 1 + x + x^2/2 + x^3/6 + x^4/24. Stable: |factor| < 1.
def z_limit(integrator: str) -> float:
    if integrator != "rk4":
        return 2.0  # |1 - z| < 1
    # |P(-z)| < 1 for z in (0, z*): P(-z) = 1 at z* (P > 0 everywhere), i.e. z* solves z^3 - 4z^2 + 12z - 24 = 0
    roots = np.roots([1.0, -4.0, 12.0, -24.0])
    z = float(roots[np.abs(roots.imag) < 1e-12].real[0])
    x = -z
    assert abs(1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24 - 1) < 1e-12
    return z


INTEGRATORS = {"euler": "Euler", "implicit": "implicit", "implicitfast": "implicitfast", "rk4": "RK4",
               "discrete": "discrete"}
R, RZ, DT = 2.0, 0.2, 1e-3


def stable_L(integrator: str, dt: float = DT) -> float:
    return dt * (R + 2 * RZ) / z_limit(integrator)


def _model_xml(L: float, integrator: str, dt: float = DT) -> str:
    return robot_xml({**GOOD, "L": repr(L)}).replace(
        "<mujoco>", f'<mujoco><option timestep="{dt!r}" integrator="{INTEGRATORS[integrator]}"/>', 1)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_inductance_below_the_stable_range_is_refused(integrator):
    Lmin = stable_L(integrator)
    mujoco.MjModel.from_xml_string(_model_xml(Lmin * 1.001, integrator))
    with pytest.raises(ValueError) as e:
        mujoco.MjModel.from_xml_string(_model_xml(Lmin * 0.999, integrator))
    msg = str(e.value)
    assert f"under the {INTEGRATORS[integrator]} integrator" in msg
    assert f"L = {Lmin * 0.999:.6g} H makes the current loop unstable at the model's timestep 0.001 s" in msg
    assert f"stable range: L > h (R + 2 R_z) / {z_limit(integrator):.10g} = {Lmin:.6g} H" in msg, msg


def test_changing_the_timestep_after_making_mjdata_is_checked_again():
    L = stable_L("rk4") * 1.5
    m = mujoco.MjModel.from_xml_string(_model_xml(L, "rk4"))
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d)
    m.opt.timestep = 2 * DT              # z = 1.5 * 2 / 1 of the limit: unstable
    with pytest.raises(mujoco.FatalError, match="makes the current loop unstable at the model's timestep 0.002 s"):
        mujoco.mj_step(m, d)
    m.opt.timestep = DT
    mujoco.mj_step(m, d)
    # z = 2.785 / 1.5 = 1.86 < 2: Euler accepts it too; at 1.1 x the RK4 bound (z = 2.53) it does not
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    mujoco.mj_step(m, d)
    m2 = mujoco.MjModel.from_xml_string(_model_xml(stable_L("rk4") * 1.1, "rk4"))
    d2 = mujoco.MjData(m2)
    m2.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    with pytest.raises(mujoco.FatalError, match="under the Euler integrator"):
        mujoco.mj_step(m2, d2)


@pytest.mark.parametrize("integrator", ["euler", "implicitfast", "rk4", "discrete"])
def test_the_bound_is_where_mujoco_really_goes_unstable(integrator, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a diverging MuJoCo writes MUJOCO_LOG.TXT into the working directory
    # The same current loop in MuJoCo without the plugin's guard: the Python
    # callback motor (diffbot_mj.motors) on the full robot. Within 10 % of the
    # bound on either side the current decays or blows up within 300 steps
    # (growth per step |factor| >= 1.2 below, <= 0.85 above, for all three).
    from analytic import PAPER
    from diffbot_mj import robot, motors

    peak, final = {}, {}
    for scale in (0.9, 1.1):
        p = PAPER.replace(L=scale * DT * (PAPER.R + 2 * PAPER.R_z) / z_limit(integrator))
        bm = robot.build_model(p, DT, "euler" if integrator == "discrete" else integrator, "callback")
        if integrator == "discrete":   # not a robot.build_model option; MuJoCo 4's discrete step map
            bm.model.opt.integrator = mujoco.mjtIntegrator.mjINT_DISCRETE
        d = mujoco.MjData(bm.model)
        d.act[:] = [1.0, 1.0]                 # a common-mode current disturbance, ctrl = 0
        peak[scale] = 0.0
        with motors.motor_callbacks(bm.model, motors.MotorHandler(bm.model, p, bm.ids)):
            for _ in range(300):
                mujoco.mj_step(bm.model, d)
                a = np.max(np.abs(d.act)) if np.all(np.isfinite(d.act)) else float("inf")
                peak[scale] = max(peak[scale], a)
                if a > 1e6:
                    break
        final[scale] = a
    # above the bound: never above the 1 A kick, and down by > 1e3 (the electrical mode
    # falls like 0.85^300; what is left, ~1e-4 A, is the slow mechanical mode the kick set going)
    assert peak[1.1] <= 1.0 and final[1.1] < 1e-3, (peak, final)
    assert peak[0.9] > 1e6, (peak, final)          # below it: grew like 1.2^n
    # and the plugin refuses the unstable one, accepts the stable one
    if integrator == "discrete":
        return  # the plugin's refusal under discrete: test_inductance_below_the_stable_range_is_refused
    for scale, ok in ((0.9, False), (1.1, True)):
        p = PAPER.replace(L=scale * DT * (PAPER.R + 2 * PAPER.R_z) / z_limit(integrator))
        if ok:
            robot.build_model(p, DT, integrator, "plugin")
        else:
            with pytest.raises(ValueError, match="makes the current loop unstable"):
                robot.build_model(p, DT, integrator, "plugin")
