"""The physical contact law (physics="real", contact="law") against its specification.

Measured (MuJoCo 4.0.1, dt = 1e-4 s, fig9 geometry): sag within 1.1e-3 of N_i / k_i (the residual is
the rigid statics' geometry: the loaded robot pitches by 1e-3 rad and its contacts move 20 um), heave
frequency 207.09 Hz against 207.40 Hz predicted (-0.149 %: the virtual contact mass of
robot.LAW_IMPEDANCE, 0.1 % of m per contact). The bands are the specification's 2 %.
Cost: ~6 s (four short MuJoCo runs at dt = 1e-4 s).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from analytic import PAPER, ParameterError, get_scenario
from analytic.limits import base_params
from diffbot_mj.contact_law import FREQ_TOL, SAG_TOL, measure_mujoco, predicted_sag, static_loads
from diffbot_mj.robot import LAW_IMPEDANCE, build_model

FIG9_REAL = get_scenario("fig9").params(base_params("real"))


def test_static_loads_balance_the_weight_and_the_pitch_moment():
    n = static_loads(FIG9_REAL)
    p = FIG9_REAL
    assert sum(n.values()) == pytest.approx(p.m * p.g, rel=1e-12)
    assert n["K"] * p.l_K == pytest.approx(p.l_T * p.m * p.g, rel=1e-12)
    assert predicted_sag(p)["K"] == pytest.approx(n["K"] / p.k_caster, rel=1e-12)


@pytest.mark.parametrize("changes", [{}, {"gear_sense": -1.0, "k_wheel": 2e5, "mu_caster": 0.5, "c_wheel": 5.0}],
                         ids=["defaults", "stiffer_wheel_caster_friction"])
def test_mujoco_meets_the_contact_law(changes):
    r = measure_mujoco(FIG9_REAL.replace(**changes))
    for key, err in r.sag_errors().items():
        assert abs(err) < SAG_TOL, (key, err)
    assert abs(r.frequency_error) < FREQ_TOL, (r.frequency, r.frequency_predicted)
    # the error budget: sag is statics (< 2e-3 measured), the frequency's is the virtual contact mass
    assert max(abs(e) for e in r.sag_errors().values()) < 2e-3
    assert -3 * LAW_IMPEDANCE < r.frequency_error < 0


def test_every_law_pair_carries_its_kind_s_stiffness():
    p = FIG9_REAL.replace(k_wheel=1.234e5, c_wheel=7.0, k_caster=3.0e6, c_caster=11.0)
    bm = build_model(p, physics="real", contact="law")
    m = bm.model
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) for g in m.pair_geom2]
    assert sorted(names) == ["caster_collision", "chassis_collision", "left_wheel_collision", "right_wheel_collision"]
    assert all(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) == "floor" for g in m.pair_geom1)
    for i, name in enumerate(names):
        k, c = (1.234e5, 7.0) if "wheel" in name else (3.0e6, 11.0)
        a_hat = m.body_invweight0[m.geom_bodyid[m.pair_geom2[i]], 0]
        np.testing.assert_allclose(-m.pair_solref[i] / ((1 - LAW_IMPEDANCE) * a_hat), [k, c], rtol=1e-12)
    # no dynamic robot-floor contact beside the explicit pairs
    for g in m.pair_geom2:
        assert m.geom_conaffinity[g] == 0 and m.geom_contype[g] == 0


def test_the_law_is_the_default_contact_of_the_real_world_in_both_simulators():
    """--physics real means the stated law in MuJoCo and Drake alike; a time constant given asks for the solver's."""
    from diffbot_mj.robot import default_contact

    assert build_model(FIG9_REAL, physics="real").contact == "law"
    assert build_model(FIG9_REAL, physics="real", contact_timeconst=2e-3).contact == "solver"
    assert build_model(FIG9_REAL).contact == "solver"
    assert (default_contact("real"), default_contact("real", 1e-3), default_contact("paper")) == ("law", "solver", "solver")
    a = build_model(FIG9_REAL, physics="real").model
    b = build_model(FIG9_REAL, physics="real", contact="law").model
    np.testing.assert_array_equal(a.pair_solref, b.pair_solref)
    np.testing.assert_array_equal(a.pair_solimp, b.pair_solimp)
    pytest.importorskip("pydrake")
    from diffbot_mj.drake import build

    assert build(FIG9_REAL, physics="real").contact == "law"
    assert build(FIG9_REAL).contact == "solver"


def test_the_paper_world_ignores_the_contact_law():
    from tests.test_physics_real import PAPER_MODELS, _fingerprint

    q = PAPER.replace(k_wheel=1e3, c_wheel=0.0, k_caster=7e5, c_caster=1.0, mu_caster=0.3)
    assert _fingerprint(build_model(q)) == _fingerprint(PAPER_MODELS["table1"]())


def test_bad_contact_inputs_are_named():
    with pytest.raises(ValueError, match="unknown contact 'soft'"):
        build_model(FIG9_REAL, physics="real", contact="soft")
    with pytest.raises(ValueError, match="physics='real'"):
        build_model(FIG9_REAL, contact="law")
    with pytest.raises(ValueError, match="contact_timeconst"):
        build_model(FIG9_REAL, physics="real", contact="law", contact_timeconst=1e-3)
    with pytest.raises(ValueError, match="cone='pyramidal'"):
        build_model(FIG9_REAL, physics="real", cone="pyramidal")
    assert build_model(FIG9_REAL, physics="real", contact="solver", cone="pyramidal").contact == "solver"
    for name, value in (("k_wheel", 0.0), ("k_caster", -1.0), ("c_wheel", -0.1), ("mu_caster", -1.0)):
        with pytest.raises(ParameterError, match=f"parameter {name} = {value!r} is outside its range"):
            PAPER.replace(**{name: value})


def test_drake_meets_the_contact_law():
    """Drake (SAP, point contact, tau = c/k): sag within 1.1e-3 (the same statics residual as MuJoCo's),
    heave -0.14 % at dt = 5e-5 s (SAP's dt^2 error: -0.56 % at 1e-4 s, -0.035 % at 2.5e-5 s). ~3 s."""
    pytest.importorskip("pydrake")
    from diffbot_mj.drake import measure_drake

    r = measure_drake(FIG9_REAL)
    for key, err in r.sag_errors().items():
        assert abs(err) < SAG_TOL, (key, err)
    assert max(abs(e) for e in r.sag_errors().values()) < 2e-3
    assert abs(r.frequency_error) < FREQ_TOL, (r.frequency, r.frequency_predicted)
    # Drake's own mass matrix and Jacobians give MuJoCo's prediction: the two robots have one mass layout
    assert r.frequency_predicted == pytest.approx(measure_mujoco(FIG9_REAL).frequency_predicted, rel=1e-6)


def test_the_law_s_range_refuses_a_contact_that_sinks_past_a_tenth_of_its_radius():
    from analytic import PAPER
    from diffbot_mj.contact_law import MAX_SAG_SHARE, law_range_violations, static_loads
    from diffbot_mj.robot import CASTER_RADIUS

    assert law_range_violations(PAPER) == []
    loads = static_loads(PAPER)
    k_wheel = max(loads["L"], loads["P"]) / (MAX_SAG_SHARE * PAPER.r)       # the edge of the range
    assert law_range_violations(PAPER.replace(k_wheel=1.001 * k_wheel)) == []
    (why,) = law_range_violations(PAPER.replace(k_wheel=0.999 * k_wheel))
    assert why.startswith("k_wheel = ") and f"allowed k_wheel >= {k_wheel:.3g} N/m" in why
    k_caster = loads["K"] / (MAX_SAG_SHARE * CASTER_RADIUS)
    (why,) = law_range_violations(PAPER.replace(k_caster=0.999 * k_caster))
    assert why.startswith("k_caster = ") and "caster radius" in why
    assert len(law_range_violations(PAPER.replace(k_caster=0.5 * k_caster, k_wheel=0.5 * k_wheel))) == 2
