"""The robot of real parts (physics="real") against its parameters; the paper's world unchanged."""

from __future__ import annotations

import hashlib
import os
import tempfile

import mujoco
import numpy as np
import pytest

from analytic import PAPER, get_case, get_scenario
from analytic.limits import base_params
from diffbot_mj.robot import WHEEL_MASS, build_model, inertia_report


def _fingerprint(bm) -> str:
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "m.mjb")
        mujoco.mj_saveModel(bm.model, f, None)
        with open(f, "rb") as fh:
            return hashlib.sha256(fh.read()).hexdigest()


# SHA-256 of mj_saveModel of the paper-physics model, per MuJoCo version (the binary format is
# version specific). 4.0.1: produced by build_model at the commit before the physics variant existed
# (b61f7fe). 4.1.0: the same models at the first commit on 4.1.0, whose 4.0.1 digests were still those
# above; mj_printModel of the two differs only in the fields 4.1.0 reorganised (geom_solmix gone for
# mjOption.solmix/fricmix, whose defaults are 4.0.1's rules: solref/solimp averaged, larger friction)
# and the new cam_distortion.
PAPER_MODELS = {
    "table1": lambda: build_model(PAPER),
    "fig9": lambda: build_model(get_scenario("fig9").params(PAPER)),
    "caseC": lambda: build_model(get_case("C").params(PAPER)),
    "fig9_dt5e-4_plugin": lambda: build_model(get_scenario("fig9").params(PAPER), dt=5e-4, motor="plugin"),
}
PAPER_FINGERPRINTS = {
    "4.0.1": {"table1": "6df0cfe4f921b5bee630a7408ff6046b57b3657ff114ef4c0b1357fd521f0ad7",
              "fig9": "633a425e0da4d95a4f34f7e231f5c3ad5d82879c64debc94c225b686ec9a3e94",
              "caseC": "97ee3777c11ddbc9ea93d22173c761b02f058039e2a34eae6049edb682a04146",
              "fig9_dt5e-4_plugin": "0fa5cffbea8870b40b810f539609e15eccd74e012d8d209eda1bb0d1d31433c8"},
    "4.1.0": {"table1": "cd139c2a39fd70bff853e7030c208c2c3af1ca4dce4f15efd7e41cdcc2fc3750",
              "fig9": "4ee5cc5f8bf039b9ceb9130138e90fe344d95da7acc5417cf6fcdf13368a596f",
              "caseC": "00305d6e737f184a6507a0364c58dfc0ebc3437f6d3376ae0d9d3d9b2842d1d0",
              "fig9_dt5e-4_plugin": "08be991df2130902e4a7094c49a3bc95bc63d746c13c4dfcc7cb3ece1f280845"},
}


def test_the_pinned_mujoco_has_paper_fingerprints():
    # without this, a MuJoCo upgrade would skip the byte-identity test below instead of failing it
    assert mujoco.__version__ in PAPER_FINGERPRINTS, sorted(PAPER_FINGERPRINTS)


@pytest.mark.skipif(mujoco.__version__ not in PAPER_FINGERPRINTS, reason="no fingerprints for this MuJoCo's format")
@pytest.mark.parametrize("name", sorted(PAPER_MODELS))
def test_paper_physics_model_is_byte_identical_to_before(name):
    assert _fingerprint(PAPER_MODELS[name]()) == PAPER_FINGERPRINTS[mujoco.__version__][name]


def test_paper_physics_ignores_the_real_parameters():
    p = get_scenario("fig9").params(PAPER)
    q = p.replace(rotor_mass=0.3, rotor_radius=0.04, gear_sense=-1.0, h_T=0.09)
    assert _fingerprint(build_model(p, physics="paper")) == _fingerprint(build_model(q, physics="paper"))


def _real(p, **kw):
    return build_model(p, physics="real", **kw)


@pytest.mark.parametrize("sense", [1.0, -1.0])
@pytest.mark.parametrize("geom", ["fig9", "C"])
def test_real_model_masses_inertias_and_reflected_inertia(sense, geom):
    base = base_params("real").replace(gear_sense=sense, h_T=0.062, rotor_mass=0.12)
    p = get_scenario(geom).params(base) if geom == "fig9" else get_case(geom).params(base)
    bm = _real(p)
    m, ids = bm.model, bm.ids
    rep = inertia_report(m, ids["chassis"])
    # float sums of a few terms: 1e-12 relative
    assert rep["m"] == pytest.approx(p.m, rel=1e-12)
    assert rep["x_T"] == pytest.approx(p.l_T, abs=1e-12)
    assert rep["y_T"] == pytest.approx(0.0, abs=1e-12)
    assert rep["z_T"] + p.r == pytest.approx(p.h_T, abs=1e-12)
    assert rep["J_T"] == pytest.approx(p.J_T, rel=1e-12)
    I_s = 0.5 * WHEEL_MASS * p.r**2
    for side, key in (("left", "L"), ("right", "P")):
        rb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_rotor")
        wb = ids[f"{'left' if key == 'L' else 'right'}_wheel"]
        assert m.body_mass[rb] == pytest.approx(p.rotor_mass, rel=1e-15)
        j_ax = m.body_inertia[rb][1]
        assert j_ax == pytest.approx(p.J - I_s / p.p_G**2, rel=1e-15)
        # the least transverse inertia the triangle inequality allows
        assert m.body_inertia[rb][0] == pytest.approx(0.5 * j_ax, rel=1e-15)
        jw = ids[f"jnt_{key}"]
        assert m.dof_armature[m.jnt_dofadr[jw]] == 0.0
        assert m.dof_damping[m.jnt_dofadr[jw]] == pytest.approx(p.p_G**2 * p.k_r, rel=1e-15)
        eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"{side}_gear")
        assert m.eq_type[eq] == mujoco.mjtEq.mjEQ_JOINT
        assert m.eq_obj1id[eq] == ids[f"jnt_rotor_{key}"] and m.eq_obj2id[eq] == jw
        ratio = m.eq_data[eq][1]
        assert ratio == sense * p.p_G
        # reflected inertia about the axle: wheel spin + ratio^2 x rotor axial = the paper's p_G^2 J
        reflected = m.body_inertia[wb][1] + ratio**2 * j_ax
        assert reflected == pytest.approx(p.p_G**2 * p.J, rel=1e-12)
    # the stated contact law by default (test_contact_law checks its numbers); asked for, the solver
    # contact is MuJoCo's default softness and impratio; no outrigger either way
    assert bm.contact == "law" and m.npair == 4
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    solver = _real(p, contact="solver")
    ms = solver.model
    assert solver.contact == "solver" and ms.npair == 0
    fresh = mujoco.MjSpec()
    for g in ("geom_L", "geom_P", "geom_K"):
        np.testing.assert_array_equal(ms.geom_solref[ids[g]], fresh.default.geom.solref)
        np.testing.assert_array_equal(ms.geom_solimp[ids[g]], fresh.default.geom.solimp)
    assert ms.opt.impratio == fresh.option.impratio
    assert ms.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert ms.geom_friction[ids["geom_L"]][0] == p.mu == 1.0
    assert not bm.outrigger and ids["geom_K2"] == -1


def test_real_model_matches_paper_reflected_inertia():
    p = get_scenario("fig9").params(base_params("real"))
    paper = build_model(p)
    real = _real(p)
    jw = paper.ids["jnt_L"]
    total_paper = paper.model.dof_armature[paper.model.jnt_dofadr[jw]] + paper.model.body_inertia[paper.ids["left_wheel"]][1]
    rb = mujoco.mj_name2id(real.model, mujoco.mjtObj.mjOBJ_BODY, "left_rotor")
    total_real = real.model.body_inertia[real.ids["left_wheel"]][1] + p.p_G**2 * real.model.body_inertia[rb][1]
    assert total_real == pytest.approx(total_paper, rel=1e-12)


def test_real_refuses_an_outrigger_and_unknown_physics():
    p = get_case("C").params(base_params("real"))
    with pytest.raises(ValueError, match="no outrigger"):
        _real(p, outrigger=True)
    bm = _real(p)
    assert any("may tip" in n for n in bm.notes)
    with pytest.raises(ValueError, match="physics"):
        build_model(p, physics="planar")


def test_refsafe_is_disabled_exactly_below_two_dt():
    p = get_scenario("fig9").params(PAPER)
    flag = int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    assert not build_model(p, dt=1e-3).model.opt.disableflags & flag
    assert not build_model(p, dt=1e-3, contact_timeconst=2e-3).model.opt.disableflags & flag
    assert build_model(p, dt=1e-3, contact_timeconst=1e-3).model.opt.disableflags & flag
