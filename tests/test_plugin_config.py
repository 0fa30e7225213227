"""diffbot.dcmotor: bad configurations fail at load with the reason, never crash.

A minimal robot of its own (a free chassis with two wheel hinges), so these
tests do not depend on the full diffbot model.
"""

import mujoco
import numpy as np
import pytest

from diffbot_mj import _plugin

GOOD = {"R": "2", "L": "0.05", "K": "0.1", "R_z": "0.2", "U0": "10", "site": "B", "k_v": "0.1", "k_omega": "1.35"}
ACTS = ('<plugin name="left" joint="jl" instance="m" actdim="1" gear="25"/>'
        '<plugin name="right" joint="jr" instance="m" actdim="1" gear="25"/>')


@pytest.fixture(scope="module", autouse=True)
def _loaded():
    _plugin.load()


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
    ({**GOOD, "R": ""}, "missing config attribute 'R'"),
    ({**GOOD, "R": "0"}, "R = 0 must be > 0"),
    ({**GOOD, "L": "-0.05"}, "L = -0.05 must be > 0"),
    ({**GOOD, "K": "0"}, "K = 0 must be > 0"),
    ({**GOOD, "U0": "-10"}, "U0 = -10 must be > 0"),
    ({**GOOD, "R_z": "-0.1"}, "R_z = -0.1 must be >= 0"),
    ({**GOOD, "k_v": "-1"}, "k_v = -1 must be >= 0"),
    ({**GOOD, "k_omega": "-1"}, "k_omega = -1 must be >= 0"),
    ({**GOOD, "R": "two"}, "R = 'two' is not a finite number"),
    ({**GOOD, "R": "2 ohm"}, "R = '2 ohm' is not a finite number"),
    ({**GOOD, "L": "inf"}, "L = 'inf' is not a finite number"),
    ({**GOOD, "K": "nan"}, "K = 'nan' is not a finite number"),
    ({**GOOD, "site": "nowhere"}, "site = 'nowhere' names no site"),
    ({**GOOD, "site": "world_site"}, "is on the world body"),
    (without("k_v"), "needs all of 'site', 'k_v' and 'k_omega'"),
    (without("site"), "needs all of 'site', 'k_v' and 'k_omega'"),
], ids=lambda x: x if isinstance(x, str) else None)
def test_bad_attribute_fails_at_load(cfg, message):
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
