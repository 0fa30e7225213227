"""The compiled MjModel agrees with the Params, field by field.

Every check reads the COMPILED mjModel (not the spec, not the XML text), so a
number that MuJoCo's compiler changed, or that build_model forgot to set, fails.
Tolerances are roundoff (1e-12 relative): these are equalities by construction.
"""

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analytic import PAPER, get_case, get_scenario
from diffbot_mj import MJCF_DIR, ModelBuildError, build_model, cog_inside_support, inertia_report
from diffbot_mj.robot import CASTER_RADIUS, STAND_HEIGHT

RT = 1e-12


def _id(m, kind, name):
    i = mujoco.mj_name2id(m, kind, name)
    assert i >= 0, f"{name} missing"
    return i


def check_against_params(bm):
    p, m = bm.params, bm.model
    O = mujoco.mjtObj
    # whole robot: mass, CoG l_T ahead of B on the heading line, yaw inertia about T
    rep = inertia_report(m, _id(m, O.mjOBJ_BODY, "chassis"))
    assert rep["m"] == pytest.approx(p.m, rel=RT)
    assert rep["x_T"] == pytest.approx(p.l_T, abs=1e-14)
    assert rep["y_T"] == pytest.approx(0.0, abs=1e-14)
    assert rep["J_T"] == pytest.approx(p.J_T, rel=1e-11)
    # (the products of inertia I_xz, I_yz are not Params: the caster sits below the
    # axle, so they are small but not zero; they only matter for roll/pitch)
    # geometry: wheels l_L left and l_P right of B, wheel radius r, caster at
    # l_K ahead and a = (l_P - l_L)/2 to the right, touching the ground
    ch = _id(m, O.mjOBJ_BODY, "chassis")
    lw, rw = _id(m, O.mjOBJ_BODY, "left_wheel"), _id(m, O.mjOBJ_BODY, "right_wheel")
    np.testing.assert_allclose(m.body_pos[lw], [0, p.l_L, 0], atol=1e-15)
    np.testing.assert_allclose(m.body_pos[rw], [0, -p.l_P, 0], atol=1e-15)
    a = 0.5 * (p.l_P - p.l_L)
    cs = _id(m, O.mjOBJ_BODY, "caster")
    np.testing.assert_allclose(m.body_pos[cs], [p.l_K, -a, CASTER_RADIUS - p.r], atol=1e-15)
    stand = STAND_HEIGHT if m.body_jntnum[ch] == 0 else 0.0
    assert m.body_pos[ch][2] == pytest.approx(p.r + stand, rel=RT)
    for g in ("left_wheel_collision", "right_wheel_collision"):
        gi = _id(m, O.mjOBJ_GEOM, g)
        assert m.geom_type[gi] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[gi][0] == pytest.approx(p.r, rel=RT)
        assert m.geom_friction[gi][0] == pytest.approx(p.mu, rel=RT)
        assert m.geom_condim[gi] == 3
    kc = _id(m, O.mjOBJ_GEOM, "caster_collision")
    assert m.geom_condim[kc] == 1 and m.geom_friction[kc][0] == 0.0
    s = _id(m, O.mjOBJ_SITE, "B")
    np.testing.assert_allclose(m.site_pos[s], 0.0, atol=0)
    assert m.site_bodyid[s] == ch
    # wheel hinges: total inertia p_G^2 J (armature + the wheel's own spin inertia), damping p_G^2 k_r
    for side, body in (("left", lw), ("right", rw)):
        j = _id(m, O.mjOBJ_JOINT, f"{side}_wheel_joint")
        dof = m.jnt_dofadr[j]
        np.testing.assert_allclose(m.jnt_axis[j], [0, 1, 0])
        assert m.dof_armature[dof] + m.body_inertia[body][1] == pytest.approx(p.p_G**2 * p.J, rel=RT)
        assert m.dof_damping[dof] == pytest.approx(p.p_G**2 * p.k_r, rel=RT)
        act = _id(m, O.mjOBJ_ACTUATOR, f"{side}_motor")
        assert m.actuator_trnid[act][0] == j
        assert m.actuator_gear[act][0] == pytest.approx(p.p_G, rel=RT)
        if bm.motor == "callback":
            assert m.actuator_dyntype[act] == mujoco.mjtDyn.mjDYN_USER
            assert m.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_FIXED
            assert m.actuator_gainprm[act][0] == pytest.approx(p.K, rel=RT)
            assert m.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_NONE
        else:   # MuJoCo's dcmotor stores R, K in gainprm and L/R in dynprm (measured layout, 4.0.1)
            assert m.actuator_dyntype[act] == mujoco.mjtDyn.mjDYN_DCMOTOR
            assert m.actuator_gainprm[act][0] == pytest.approx(p.R, rel=RT)
            assert m.actuator_gainprm[act][1] == pytest.approx(p.K, rel=RT)
            assert m.actuator_dynprm[act][0] == pytest.approx(p.L / p.R, rel=RT)
    assert m.na == 2
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -p.g])
    # the whole mass is in bodies with explicit inertia; visual geoms carry none
    assert sum(m.body_mass) == pytest.approx(p.m, rel=RT)


@pytest.mark.parametrize("name", ["fig8", "fig9", "fig10"])
def test_scenario_geometry(name):
    check_against_params(build_model(get_scenario(name).params(PAPER)))


def test_paper_table1_geometry_and_builtin_motor():
    check_against_params(build_model(PAPER))
    check_against_params(build_model(PAPER, motor="builtin"))
    check_against_params(build_model(PAPER, stand=True))


@pytest.mark.parametrize("case", ["A", "B", "C", "D"])
def test_case_geometry(case):
    p = get_case(case).params(PAPER)
    bm = build_model(p)
    check_against_params(bm)
    inside, _ = cog_inside_support(p)
    # cases C/D put B on the left wheel: the CoG lies outside L-P-K and the
    # builder adds (and says so) the frictionless outrigger caster
    assert bm.outrigger == (not inside)
    assert bool(bm.notes) == bm.outrigger
    if bm.outrigger:
        assert cog_inside_support(p, outrigger=True)[0]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(l_L=st.floats(0.0, 0.1), l_P=st.floats(0.01, 0.1), l_T=st.floats(-0.03, 0.05), l_K=st.floats(0.02, 0.1),
       r=st.floats(0.02, 0.1), m=st.floats(0.8, 5.0), J_T=st.floats(0.05, 1.0), J=st.floats(1e-4, 0.05),
       p_G=st.floats(1.0, 50.0), k_r=st.floats(0.0, 0.01), mu=st.floats(0.5, 20.0), K=st.floats(0.01, 1.0))
def test_non_default_params(l_L, l_P, l_T, l_K, r, m, J_T, J, p_G, k_r, mu, K):
    p = PAPER.replace(l_L=l_L, l_P=l_P, l_T=l_T, l_K=l_K, r=r, m=m, J_T=J_T, J=J, p_G=p_G, k_r=k_r, mu=mu, K=K)
    try:
        bm = build_model(p)
    except ModelBuildError as e:     # an impossible mass distribution is refused, with a reason
        assert "J_T" in str(e) or "m =" in str(e) or "spin inertia" in str(e)
        return
    check_against_params(bm)


def test_impossible_params_are_refused_with_a_reason():
    with pytest.raises(ModelBuildError, match="J_T"):
        build_model(PAPER.replace(J_T=1e-6))
    with pytest.raises(ModelBuildError, match="spin inertia"):
        build_model(PAPER.replace(J=1e-9, p_G=1.0))


def test_xml_alone_is_the_paper_preset():
    """diffbot.xml's literal numbers are PAPER with Table I geometry (no drift between file and code)."""
    m = mujoco.MjModel.from_xml_path(str(MJCF_DIR / "scene.xml"))
    bm = build_model(PAPER)
    for f in ("body_mass", "body_pos", "body_ipos", "body_inertia", "dof_armature", "dof_damping",
              "actuator_gear", "actuator_gainprm", "geom_size", "geom_friction", "geom_solref", "geom_solimp"):
        np.testing.assert_allclose(getattr(m, f), getattr(bm.model, f), rtol=1e-12, atol=1e-15, err_msg=f)


def test_menagerie_style():
    root = ET.parse(MJCF_DIR / "diffbot.xml").getroot()
    comp = root.find("compiler")
    assert comp.get("angle") == "radian" and comp.get("autolimits") == "true"
    classes = {d.get("class") for d in root.iter("default")}
    assert {"wheel", "caster", "visual", "collision"} <= classes
    assert root.find("worldbody/body/freejoint") is not None
    scene = ET.parse(MJCF_DIR / "scene.xml").getroot()
    assert scene.find("include").get("file") == "diffbot.xml"
    m = mujoco.MjModel.from_xml_path(str(MJCF_DIR / "scene.xml"))
    for kind, names in ((mujoco.mjtObj.mjOBJ_CAMERA, ("top", "chase")), (mujoco.mjtObj.mjOBJ_LIGHT, ("sun",)),
                        (mujoco.mjtObj.mjOBJ_GEOM, ("floor",)),
                        (mujoco.mjtObj.mjOBJ_JOINT, ("left_wheel_joint", "right_wheel_joint")),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, ("left_motor", "right_motor")), (mujoco.mjtObj.mjOBJ_SITE, ("B",))):
        for n in names:
            assert mujoco.mj_name2id(m, kind, n) >= 0, n
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert math.isclose(m.opt.impratio, 100.0)
