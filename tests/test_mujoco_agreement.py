"""MuJoCo vs the analytic models, with the error budget of every tolerance.

Error budget at RK4, dt = 1 ms (measured, README.md "Error budget"):

* integrator: RK4 on the motor ODE alone is 3e-8 relative at 1 ms
  (tests/test_mujoco_motor.py) -- negligible here.
* contact softness (dominant): MuJoCo's friction constraint drives the slip
  velocity to zero with gain b = 2 / timeconst (timeconst = 2 dt = 2 ms), and it
  ignores the curvature term of the rotating contact frame, so while the robot
  turns the wheels slide sideways at v_lat = v_B omega_B timeconst / 2
  (fig9 steady state: 0.0676 * 1.237 * 1 ms = 8.4e-5 m/s, measured 8.29e-5).
  B then strays from the rigid-model path by a distance of scale
  v_B timeconst / 2 = 0.068 mm, at most 2 * 0.068 = 0.135 mm (measured: it swings
  between 0.030 and 0.096 mm over the turn, final 0.0675 mm). The same sliding costs the wheel
  speeds up to 7.7e-6 of the peak (omega_L). Both halve with dt (measured at
  dt = 0.5 ms: 3.85e-6, 0.034 mm final): linear in timeconst, not the integrator.
* neglected terms of the paper model: exactly rigid - paper (checked below).

Tolerances: 2e-5 relative (the goal; 2.6x the measured worst, omega_L) and
0.1 mm final distance (the goal; 1.5x the measured 0.0675 mm).
"""

import numpy as np
import pytest

from analytic import PAPER
from diffbot_mj import compare, simulate_scenario
from diffbot_mj.comparison import POINTS
from analytic.trajectory import SIGNALS

REL = 2e-5
POS = 1e-4


@pytest.fixture(scope="module")
def fig9():
    return compare("fig9", PAPER, dt=1e-3, integrator="rk4")


@pytest.fixture(scope="module")
def fig9_lt0():
    return compare("fig9", PAPER.replace(l_T=0.0), dt=1e-3, integrator="rk4")


def _check_rigid(res, rel=REL, pos=POS):
    r = res.metrics["models"]["rigid"]
    for s in SIGNALS:
        assert r["signals"][s]["max_rel"] <= rel, (s, r["signals"][s])
    for k in POINTS:
        assert r["points"][k]["final"] <= pos, (k, r["points"][k])


def test_fig9_rk4_matches_rigid_model(fig9):
    assert fig9.ok, fig9.failures
    _check_rigid(fig9)
    # the contact points are MuJoCo's own contacts, and all three stayed loaded
    tr = fig9.trajectory
    for k in "LPK":
        assert np.all(np.isfinite(tr[f"x_{k}"])) and np.min(tr[f"N_{k}"]) > 1.0
    # curvature slip as budgeted: v_B omega_B timeconst / 2
    vb, wb = tr["v_B"][-1], tr["omega_B"][-1]
    predicted = abs(vb * wb) * tr.meta["contact_timeconst"] / 2
    assert tr["slip_L"][-1] == pytest.approx(predicted, rel=0.05)


def test_fig9_paper_model_misses_mujoco_by_a_resolved_gap(fig9):
    """MuJoCo - paper is the paper's neglected CoG terms, and the comparison can see them.

    That MuJoCo - paper equals rigid - paper to within |MuJoCo - rigid| is the
    triangle inequality applied to test_fig9_rk4_matches_rigid_model, so it is
    not asserted again here; the signs of the terms are pinned in closed form by
    tests/test_analytic.py::test_rigid_steady_turn_closed_form_pins_the_signs_of_the_cog_terms.
    What this test adds: the gap is far above the agreement budget (so agreeing
    with rigid is not agreeing with paper by another name), and MuJoCo departs
    from the paper in the direction the CoG terms push, at the end of the turn.
    """
    m = fig9.metrics
    for s in ("i_L", "omega_L", "v_B", "omega_B"):
        assert m["models"]["paper"]["signals"][s]["max_rel"] > 5 * REL, s
    assert m["models"]["paper"]["points"]["P"]["final"] > 2 * POS
    tr, ref = fig9.trajectory, fig9.references
    for s in ("omega_L", "omega_B"):
        gap = ref["rigid"][s][-1] - ref["paper"][s][-1]
        assert np.sign(tr[s][-1] - ref["paper"][s][-1]) == np.sign(gap) != 0, s


def test_fig9_lt0_both_models_coincide_and_match(fig9_lt0):
    """l_T = 0: the CoG is on the axle, rigid == paper; an outrigger caster behind
    the axle (frictionless) keeps the robot standing and is named in the notes."""
    assert fig9_lt0.ok, fig9_lt0.failures
    assert any("outrigger" in n for n in fig9_lt0.metrics["notes"])
    _check_rigid(fig9_lt0)
    p = fig9_lt0.metrics["models"]["paper"]
    for s in SIGNALS:
        assert p["signals"][s]["max_rel"] <= REL
    for k in POINTS:
        assert p["points"][k]["final"] <= POS


@pytest.mark.parametrize("integrator", ["implicitfast", "euler"])
def test_fig9_first_order_integrators(integrator):
    """euler and implicitfast at 1 ms: first order, dominated by the current loop
    (L/R = 25 ms): measured 8.3e-3 relative (i_P), B 0.023 mm / P 0.066 mm final,
    identical for both (the drag callback is explicit and the joint damping is
    implicit in both). Budget 2e-2 / 0.3 mm (TOLERANCES)."""
    res = compare("fig9", PAPER, dt=1e-3, integrator=integrator)
    assert res.ok, res.failures
    worst = max(res.metrics["models"]["rigid"]["signals"][s]["max_rel"] for s in SIGNALS)
    assert 1e-3 < worst < 2e-2          # genuinely first order, not accidentally exact


def test_fig10_inputs_are_the_analytic_zoh(tmp_path):
    """The controls are the analytic zero-order hold, sample by sample (pulse edges on the grid)."""
    import analytic
    from diffbot_mj import simulate_scenario
    tr = simulate_scenario("fig10", t_end=45.0, dt=5e-3)
    ref = analytic.simulate_scenario("fig10", model="paper", dt=5e-3)
    n = len(tr.t)
    np.testing.assert_array_equal(tr["u_L"], ref["u_L"][:n])
    np.testing.assert_array_equal(tr["u_P"], ref["u_P"][:n])


@pytest.mark.parametrize("case", ["A", "B"])
def test_steady_states_symmetric_cases(case):
    """Cases A, B from rest for settle_time = ceil(ln(1e6) / 0.2475 s^-1) = 56 s
    (slowest mode 4.04 s). dt = 2 ms (timeconst 4 ms) to keep the suite fast.
    Measured vs rigid steady state: A 2.0e-6, B 8.5e-6 (v_B). Budget 2e-5 x 2 (dt)."""
    res = compare(case, PAPER, dt=2e-3)
    assert res.ok, res.failures
    assert res.metrics["t_end"] == 56.0
    for s in SIGNALS:
        assert res.metrics["models"]["rigid"]["rel_error"][s] <= 4e-5
    if case == "B":                # the paper's steady state misses the l_T terms: 3.2e-4 on i_L
        assert res.metrics["models"]["paper"]["rel_error"]["i_L"] > 1e-4


@pytest.mark.parametrize("case", ["C", "D"])
def test_steady_states_asymmetric_cases(case):
    """Cases C, D put B on the left wheel: the CoG is outside L-P-K (outrigger
    added, named in the notes), and the right wheel, 0.1 m from B, carries only
    ~1.5 N while the yaw drag needs F_P = k_w omega_B / l_P ~ 16.7 N from it:
    measured friction demand 11.46 (C), 11.06 (D): more than mu = 10, within the
    default mu = 20. They agree: measured 9.2e-6 (C, v_B), 1.1e-6 (D) at dt = 2 ms;
    budget 2e-5 x 2 (dt)."""
    assert PAPER.mu == 20.0
    res = compare(case, PAPER, dt=2e-3)
    assert res.ok, res.failures
    assert any("outrigger" in n for n in res.metrics["notes"])
    for s in SIGNALS:
        assert res.metrics["models"]["rigid"]["rel_error"][s] <= 4e-5
    fd = max(np.max(res.trajectory["fd_L"]), np.max(res.trajectory["fd_P"]))
    assert 10.5 < fd < 12.0


def test_case_C_with_mu_10_fails_naming_friction():
    res = compare("C", PAPER.replace(mu=10.0), dt=2e-3)
    assert not res.ok
    assert any(f.startswith("friction demand within mu") for f in res.failures), res.failures
    assert "FAILED" in res.table and "friction demand within mu" in res.table


def test_builtin_dcmotor_fig9_without_rz():
    """motor="builtin" with R_z = 0 against the exact motor with R_z = 0: the default plugin motor, which
    reproduces the callback motor to roundoff (measured on this run: 8.5e-14 at most, so the numbers
    below are the same to 15 digits against either; tests/test_plugin_physics.py checks the parity), at
    a 20th of the callbacks' CPU time (0.65 s against 14.6 s).

    Budget: the builtin current is first order in dt under every integrator
    (exact exponential filter per step, speed held, actearly; see
    tests/test_mujoco_motor.py). Measured at 1 ms: i_P 7.7e-3 of its peak (the
    start-up transient), omega_B 1.8e-4, B 0.014 mm apart at 20 s; tolerance
    1.5e-2 / 0.1 mm. compare() gives the builtin motor the first-order budget.
    """
    from diffbot_mj import simulate_scenario
    p0 = PAPER.replace(R_z=0.0)
    a = simulate_scenario("fig9", p0, motor="builtin")
    b = simulate_scenario("fig9", p0, motor="plugin")
    for s in SIGNALS:
        assert np.max(np.abs(a[s] - b[s])) <= 1.5e-2 * np.max(np.abs(b[s])), s
    assert np.hypot(a["x_B"] - b["x_B"], a["y_B"] - b["y_B"])[-1] < 1e-4


def test_builtin_dcmotor_with_rz_fails_naming_it():
    """With the paper's R_z = 0.2 ohm the builtin motor misses the supply coupling:
    measured i_L off by 100 % of its peak, omega_L 112 %, B 9.8 mm off after 20 s."""
    res = compare("fig9", PAPER, motor="builtin")
    assert not res.ok
    assert any("R_z" in f for f in res.failures)
    assert res.metrics["models"]["rigid"]["points"]["B"]["final"] > 5e-3


@pytest.mark.parametrize("name", ["fig8", "fig10"])
def test_other_scenarios_rk4_match_rigid(name):
    """fig8 (straight line) and fig10 (80 s of pulses, both inputs switching).
    Measured at 1 ms: fig8 1.7e-8 / 0.0000 mm (a straight line has no curvature
    slip); fig10 2.1e-7 (v_B) / 0.039 mm final (0.073 mm max). Same budget as fig9."""
    res = compare(name, PAPER, dt=1e-3)
    assert res.ok, res.failures
    _check_rigid(res)


def test_plugin_is_the_default_motor_and_equals_the_callbacks_through_the_runner():
    """The runner's default motor is the native plugin; over 5 s of fig9 (RK4, 1 ms) it
    reproduces the callback motor to roundoff (the two compute the drag velocity by
    different routes: site Jacobian vs free-joint qvel; measured 7e-15 relative)."""
    import inspect

    assert inspect.signature(simulate_scenario).parameters["motor"].default == "plugin"
    assert inspect.signature(compare).parameters["motor"].default == "plugin"
    a = simulate_scenario("fig9", t_end=5.0)
    b = simulate_scenario("fig9", t_end=5.0, motor="callback")
    # no Python ran in the plugin's step loop; the callback run called Python every stage
    assert a.meta["motor"] == "plugin" and a.meta["callback_calls"] == {"act_dyn": 0, "passive": 0}
    assert b.meta["callback_calls"]["act_dyn"] > 4 * 5000
    for s in SIGNALS + ("x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K"):
        scale = max(np.max(np.abs(b[s])), 1e-3)
        assert np.max(np.abs(a[s] - b[s])) <= 1e-12 * scale, s


def test_compare_returns_and_reuses_its_references():
    import analytic

    res = compare("fig9", t_end=1.0)
    assert set(res.references) == {"rigid", "paper"}
    ref = {m: analytic.simulate_scenario("fig9", model=m) for m in ("rigid", "paper")}
    again = compare("fig9", t_end=1.0, references=ref)
    assert again.references["rigid"] is ref["rigid"]
    assert again.metrics["models"] == res.metrics["models"]
