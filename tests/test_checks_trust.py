"""The trust checks of one run (:func:`diffbot_mj.comparison.judge_run`), each driven to fail.

Every check that can say "this run cannot be trusted" fails here on a run made to break it, with its typed
cause, and :func:`diffbot_mj.checks.status_of` (a sweep row's ``status``, ``metrics.json``'s ``status``) names
that cause: a diverging run, a non-finite state and non-finite references, a MuJoCo warning, a jump in B's
path, contacts that do not carry the robot (in the paper's world and on the robot of real parts).
Runs are short (<= 1 s simulated, most 0.1-0.3 s).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import analytic
from analytic import PAPER, Trajectory, get_scenario
from analytic.inputs import Constant, Function
from analytic.scenarios import Scenario
from diffbot_mj import simulate_scenario, sweep as sw
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.checks import CAUSES, Check, status_of
from diffbot_mj.comparison._compare import JUMP_MARGIN, SCHEMA_VERSION
from diffbot_mj.comparison import compare, judge_experiment, judge_run
from diffbot_mj.simulation import speed_bound

FIG9 = get_scenario("fig9")
P9 = FIG9.params(PAPER)


def _short(t_end: float) -> Scenario:
    return dataclasses.replace(FIG9, t_end=t_end)


@pytest.fixture(scope="module")
def clean():
    """fig9 for 0.2 s in the paper's world: every trust check passes."""
    return simulate_scenario(_short(0.2), PAPER)


def _failed(checks) -> dict:
    return {c.name: c for c in checks if not c.passed}


def _with(tr, column: str, k: int, add: float) -> Trajectory:
    """``tr`` with ``add`` added to ``column`` from row ``k`` on (a copy)."""
    data = np.array(tr.data, float)
    data[k:, tr.columns.index(column)] += add
    return Trajectory(data, tr.columns, dict(tr.meta))


def test_a_clean_run_passes_every_trust_check_and_has_no_cause(clean):
    checks, _ = judge_run(clean, P9, "paper")
    assert _failed(checks) == {} and all(c.cause is None for c in checks)
    assert status_of(checks) == ("ok", "")


def test_a_diverging_run_is_diverged_with_the_runners_own_cause():
    """Euler at dt = 0.1 s with the Python motor (the plugin refuses it): the chassis runs away at t = 1.5 s."""
    tr = simulate_scenario("fig9", dt=0.1, integrator="euler", t_end=5.0, motor="callback")
    assert tr.meta["diverged_cause"] == "diverged" and tr.meta["warnings"] == {}
    checks, _ = judge_run(tr, P9, "real")
    bad = _failed(checks)
    assert bad["no divergence"].cause == "diverged" and bad["no divergence"].first_time == pytest.approx(1.5)
    assert bad["no divergence"].fails                    # a trust check fails even the real world
    status, reason = status_of(checks)
    assert status == "diverged" and "chassis speed" in reason


def test_a_non_finite_state_is_non_finite(clean):
    """A NaN in the recorded state (another simulator's run, which no runner stopped) is named non_finite."""
    tr = _with(clean, "x_B", 80, math.nan)
    checks, _ = judge_run(tr, P9, "paper")
    bad = _failed(checks)
    assert bad["no divergence"].cause == "non_finite" and bad["no divergence"].first_time == pytest.approx(0.08)
    assert status_of(checks)[0] == "non_finite"


@pytest.mark.filterwarnings("ignore:invalid value encountered")      # inf - inf in the errors: None there
def test_non_finite_references_are_non_finite():
    sc = _short(0.1)
    refs = {m: analytic.simulate_scenario(sc, PAPER, model=m) for m in ("rigid", "paper")}
    refs["paper"] = _with(refs["paper"], "v_B", 50, math.inf)
    res = compare(sc, PAPER, references=refs)
    c = {c.name: c for c in res.checks}["analytic references finite"]
    assert not c.passed and c.cause == "non_finite" and c.value == 51 and c.first_time == pytest.approx(0.05)
    assert res.status == "non_finite" and not res.ok
    assert res.metrics["status"] == "non_finite" and res.metrics["status_reason"] == c.message
    json.dumps(res.metrics["checks"], allow_nan=False)       # a check's value is None where not finite


def test_a_case_whose_steady_state_is_not_finite_is_non_finite(monkeypatch):
    """A case's references are both models' steady states: one that is not finite is named (its values), the
    run's status non_finite, the table and metrics still written (strict JSON)."""
    real = analytic.steady_state

    def broken(p, u_L, u_P, model="paper"):
        ss = dict(real(p, u_L, u_P, model=model))
        if model == "paper":
            ss["omega_B"] = math.inf
        return ss
    monkeypatch.setattr(analytic, "steady_state", broken)
    res = compare("A", PAPER, t_end=0.05)
    c = {c.name: c for c in res.checks}["analytic references finite"]
    assert not c.passed and c.cause == "non_finite" and c.value == 1 and "paper.omega_B" in c.message
    assert res.status == "non_finite" and not res.ok and "paper ss" in res.table
    json.dumps(res.metrics, allow_nan=False)


def test_a_mujoco_warning_that_does_not_reset_is_mujoco_warning(tmp_path, monkeypatch):
    """A NaN duty: MuJoCo warns mjWARN_BADCTRL (it zeroes the control, no reset) and the runner stops."""
    monkeypatch.chdir(tmp_path)         # MuJoCo writes MUJOCO_LOG.TXT into the cwd on warnings
    sc = Scenario("nan", Function(lambda t: math.nan if t > 0.05 else 0.0), Constant(1.0), 0.1)
    # the analytic models refuse the NaN duty: their references from the same run's finite twin
    twin = dataclasses.replace(sc, u_L=Constant(0.0))
    res = compare(sc, PAPER, references={m: analytic.simulate_scenario(twin, PAPER, model=m) for m in ("rigid", "paper")})
    assert "mjWARN_BADCTRL" in res.trajectory.meta["warnings"]
    bad = _failed(res.checks)
    assert bad["no MuJoCo warnings"].cause == "mujoco_warning"
    assert res.status == "mujoco_warning" and "mjWARN_BADCTRL" in res.status_reason
    assert res.metrics["schema_version"] == SCHEMA_VERSION == 3 and res.metrics["status"] == "mujoco_warning"
    assert [c["cause"] for c in res.metrics["checks"] if c["name"] == "no MuJoCo warnings"] == ["mujoco_warning"]


def test_a_jump_in_bs_path_is_diverged_and_just_below_the_margin_is_not(clean):
    lim = JUMP_MARGIN * speed_bound(P9) * 1e-3
    checks, _ = judge_run(_with(clean, "x_B", 120, 1.1 * lim), P9, "paper")
    jump = _failed(checks)["no jump in B's path"]
    assert jump.cause == "diverged" and jump.first_time == pytest.approx(0.12) and jump.tolerance == lim
    assert status_of(checks)[0] == "diverged" and "at t = 0.12 s" in status_of(checks)[1]
    # 0.9 x the margin on top of fig9's own 1e-5 m steps: below it, passed
    ok, _ = judge_run(_with(clean, "x_B", 120, 0.9 * lim), P9, "paper")
    assert "no jump in B's path" not in _failed(ok)


def test_untrusted_contacts_in_the_paper_world_are_diverged():
    """tc = 0.5 ms at dt = 1 ms: the contacts chatter with no warning, NaN or runaway speed
    (tests/test_limits.py); the paper's world now judges it as the real one does."""
    res = compare(_short(0.1), PAPER, contact_timeconst=5e-4)
    bad = _failed(res.checks)
    assert set(bad) & {"no MuJoCo warnings", "no divergence"} == set()
    assert bad["contacts carry the robot's weight"].cause == "diverged"
    assert res.status == "diverged" and not res.ok and "chatter" in res.status_reason


def test_untrusted_contacts_on_real_parts_make_a_diverged_sweep_row():
    """k_wheel = 1e8 N/m on the robot of real parts: the settled robot carries 0 N (baseline of the sweep)."""
    oc = sw.run_in_memory("fig9", {"k_wheel": [1e8]}, physics="real", t_end=0.05, threads=1)
    row = oc.rows[0]
    assert row["status"] == "diverged" and row["status_reason"].startswith("contacts carry the robot's weight:")
    assert all(row[c] is None for c in sweep_point.RESULT_COLUMNS)


def test_a_check_with_a_cause_is_a_failed_one_and_the_cause_is_typed():
    with pytest.raises(ValueError, match="passed, so it has no cause"):
        Check("no divergence", True, 0.0, 0.0, "", None, "error", "x", "diverged")
    with pytest.raises(ValueError, match="cause 'nan' is not one of"):
        Check("no divergence", False, 1.0, 0.0, "", None, "error", "x", "nan")
    a = Check("no MuJoCo warnings", False, 1.0, 0.0, "", 0.1, "error", "warned", "mujoco_warning")
    b = Check("no divergence", False, 1.0, 0.0, "", 0.1, "error", "stopped", "diverged")
    finding = Check("no tipping", False, 1.0, 0.05, "rad", 0.0, "finding", "tipped")
    # the first check with a cause in list order; a failed check without one (a finding) is not a status
    assert status_of([finding, a, b]) == ("mujoco_warning", "warned") and status_of([finding]) == ("ok", "")
    assert set(CAUSES) == {"diverged", "non_finite", "mujoco_warning"}


def test_a_run_simulated_elsewhere_is_judged_into_the_same_row():
    """judge_experiment of a run made outside compare (a batch of rollouts would) gives the experiment compare
    gives, and experiment_row reduces it to the very row run_point writes."""
    spec = sw.make_spec("fig9", {"R_z": [0.1]}, t_end=0.1)
    row = sweep_point.run_point(spec, 0)
    sc, p = spec.point_scenario(0), spec.point_params(0)
    tr = simulate_scenario(sc, p, t_end=spec.t_end, settle_time=sweep_point.SETTLE_S, model_kwargs={"physics": "paper"})
    exp = judge_experiment(sc, tr, p, physics="paper")
    ran = compare(sc, p, t_end=spec.t_end, settle_time=sweep_point.SETTLE_S, model_kwargs={"physics": "paper"})
    assert exp.metrics == ran.metrics and [c.to_dict() for c in exp.checks] == [c.to_dict() for c in ran.checks]
    assert sweep_point.experiment_row(spec, exp, sweep_point.blank_row(spec, 0)) == row and row["status"] == "ok"
