"""The paper's Tables III-VI against the computed steady states (docs/paper-reproduction.md)."""

import math
from pathlib import Path

import pytest

from analytic import CASES, steady_state_15
from analytic import reproduction as rep

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", list(CASES))
def test_tables_currents_need_rG_komega(name):
    c = CASES[name]
    p = c.params()
    good = steady_state_15(p, c.u_L, c.u_P)
    bad = steady_state_15(p, c.u_L, c.u_P, as_printed=True)
    for k in ("i_L", "i_P"):
        assert rep.printed_matches(good[k], rep.PRINTED[name][k]), (k, good[k])
        if name != "A":  # A does not turn: omega_B = 0 and row 6 does not matter
            assert not rep.printed_matches(bad[k], rep.PRINTED[name][k])


def test_tables_scale_factors():
    marks = {(n, k): rep.match_mark(steady_state_15(CASES[n].params(), CASES[n].u_L, CASES[n].u_P)[k],
                                    rep.PRINTED[n][k], 10)
             for n in CASES for k in ("omega_L", "omega_P", "M_L", "M_P", "v_B")}
    bad = {key for key, m in marks.items() if m == "✗"}
    assert bad == {("A", "v_B"), ("B", "omega_P"), ("B", "M_L"), ("B", "M_P"), ("D", "omega_L"), ("D", "omega_P")}
    for n in ("B", "C", "D"):
        c = CASES[n]
        w = steady_state_15(c.params(), c.u_L, c.u_P)["omega_B"]
        assert w / float(rep.PRINTED[n]["omega_B"]) == pytest.approx(10 / (2 * math.pi), rel=2e-4)
    assert rep.match_mark(steady_state_15(CASES["A"].params(), 1, 1)["v_B"], rep.PRINTED["A"]["v_B"], 100) == "✓"


def test_printed_rows_break_their_own_voltage_balance_unless_speeds_x10():
    for n in CASES:
        r1 = rep.own_balance_residuals(n, 1.0)
        assert max(abs(r1["11a"]), abs(r1["11b"])) > 5.0           # volts, of a 10 V supply
    for n in ("C",):
        r10 = rep.own_balance_residuals(n, 10.0)
        assert max(abs(r10["11a"]), abs(r10["11b"])) <= rep.rounding_budget(n)
    assert abs(rep.own_balance_residuals("B", 10.0)["11b"]) > 100 * rep.rounding_budget("B")
    assert abs(rep.own_balance_residuals("D", 10.0)["11b"]) > rep.rounding_budget("D")


def test_table_iv_row_is_not_reproducible():
    best = rep.single_parameter_search("B", n=301)
    assert best[0][2] > 0.01     # no parameter brings the printed currents and speeds within 1 %


def test_computed_steady_states_are_self_consistent():
    import numpy as np

    for c in CASES.values():
        p = c.params()
        s = steady_state_15(p, c.u_L, c.u_P)
        M = rep.KEYS
        x = np.array([s[k] for k in M])
        res = rep.steady_state_matrix(p) @ x - np.array([c.u_L * p.U_0, c.u_P * p.U_0, 0, 0, 0, 0, 0, 0])
        assert np.max(np.abs(res)) < 1e-13


def test_reproduction_document_is_current(tmp_path):
    from diffbot_mj.report import write_reproduction

    out = write_reproduction(tmp_path / "r.md")
    committed = (ROOT / "docs" / "paper-reproduction.md").read_text()
    assert out.read_text() == committed, "docs/paper-reproduction.md is stale: run python comparisons/paper_tables.py"


def test_final_states_reuse_only_the_runs_that_are_their_own(monkeypatch):
    """scenario_final_states(known) takes a known run where its meta says it is the same run (scenario, model,
    dt, t_end, parameters, every sample) and simulates the rest; the main job passes its references."""
    import numpy as np

    import analytic
    from analytic import SCENARIOS, Trajectory

    calls = []

    def fake(p, u_L, u_P, t_end, model="paper", alpha0=0.0, **kw):
        calls.append(model)
        return Trajectory(np.full((2, 2), 7.0), ("t", "v_B"), {})

    def run(name, model, **meta):
        sc = SCENARIOS[name]
        n = int(round(sc.t_end / 1e-3)) + 1
        m = {"scenario": name, "model": model, "dt": 1e-3, "t_end": sc.t_end, "params": sc.params().as_dict()}
        m.update(meta)
        return Trajectory(np.column_stack([np.arange(n) * 1e-3, np.full(n, 3.0)]), ("t", "v_B"), m)

    monkeypatch.setattr(rep, "simulate", fake)
    known = {(n, m): run(n, m) for n in SCENARIOS for m in ("paper", "rigid")}
    known[("fig9", "rigid")] = run("fig9", "rigid", params=analytic.PAPER.replace(mu=1.0).as_dict())
    known[("fig8", "paper")] = run("fig8", "paper", dt=5e-4)
    rows = {(n, m): last for n, m, _, last in rep.scenario_final_states(known)}
    assert sorted(calls) == ["paper", "rigid"]                     # the two runs that are not their own
    assert rows[("fig9", "rigid")]["v_B"] == rows[("fig8", "paper")]["v_B"] == 7.0
    assert all(v["v_B"] == 3.0 for k, v in rows.items() if k not in {("fig9", "rigid"), ("fig8", "paper")})


def test_the_stacked_parameter_search_is_the_one_by_one_search():
    """single_parameter_search solves each parameter's candidates as one stack of (15); here the plain loop
    (a validated Params and steady_state_15 per candidate, the smallest (mismatch, value) wins) on two
    tables: the same rows, bit for bit (gear_sense allows +-1 only: the stack must pass over the 20
    candidates below 1 that tie with it)."""
    import math

    import numpy as np
    from analytic.params import ParameterError, names

    n = 41
    for case in ("B", "C"):            # the table the document searches, and one that (15) matches
        c, pr = CASES[case], rep.PRINTED[case]
        base = c.params()
        target = {"i_L": float(pr["i_L"]), "i_P": float(pr["i_P"]),
                  "omega_L": 10 * float(pr["omega_L"]), "omega_P": 10 * float(pr["omega_P"])}
        rows = []
        for pname in names():
            if pname in ("g", "mu", "l_T", "l_K", "T_s"):
                continue
            best = (math.inf, getattr(base, pname))
            for v in getattr(base, pname) * np.logspace(-1.5, 1.5, n):
                try:
                    s = steady_state_15(base.replace(**{pname: float(v)}), c.u_L, c.u_P)
                except ParameterError:
                    continue
                best = min(best, (max(abs(s[k] - t) / abs(t) for k, t in target.items()), float(v)))
            rows.append((pname, best[1], best[0]))
        assert rep.single_parameter_search(case, n) == sorted(rows, key=lambda r: r[2]), case


def test_the_matrix_of_15_over_a_stack_of_parameters_is_the_scalar_one_entry_for_entry():
    from types import SimpleNamespace

    import numpy as np

    p = CASES["B"].params()
    f = np.array([0.5, 1.0, 3.0])
    for name in ("R", "p_G", "l_L", "k_omega"):
        each = [p.replace(**{name: getattr(p, name) * k}) for k in f]
        stack = SimpleNamespace(**{a: np.array([getattr(q, a) for q in each]) for a in (*p.as_dict(), "r_G", "track")})
        for as_printed in (False, True):
            A = rep.steady_state_matrix(stack, as_printed)
            assert A.shape == (3, 8, 8)
            for k, q in enumerate(each):
                assert np.array_equal(A[k], rep.steady_state_matrix(q, as_printed)), (name, k)


def test_a_singular_candidate_is_passed_over_not_the_whole_stack(monkeypatch):
    """A singular matrix stops numpy's stacked solve for all n candidates: the search then solves them one by
    one and passes over the singular one only. Here the stacked solve is made to fail, and the smallest R
    candidate's matrix to be singular: the same rows as without (the best R is elsewhere)."""
    import numpy as np

    n = 41
    want = rep.single_parameter_search("B", n)
    solve = np.linalg.solve
    p = CASES["B"].params()
    r_min = p.R * np.logspace(-1.5, 1.5, n)[0]
    singular = []

    def failing(A, b):
        if A.ndim == 3:
            raise np.linalg.LinAlgError("Singular matrix")
        if A[0, 0] == r_min + p.R_z:
            singular.append(A[0, 0])
            raise np.linalg.LinAlgError("Singular matrix")
        return solve(A, b)

    monkeypatch.setattr(np.linalg, "solve", failing)
    assert rep.single_parameter_search("B", n) == want
    assert singular == [r_min + p.R_z]
