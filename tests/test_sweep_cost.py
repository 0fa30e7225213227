"""A sweep's cost: the stage clocks, the floor and its throughput figure, the shared references, and the
vectorised analytic paths that must not change a bit of the results."""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time

import numpy as np
import pytest

import analytic
from analytic import limits
from analytic.rigid import RigidModel
from diffbot_mj import sweep as sw
from diffbot_mj.sweep import _files as sweep_files
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep import _worker as sweep_worker
from diffbot_mj.sweep import _cost as sweep_cost
from diffbot_mj.sweep import _references as sweep_refs
from diffbot_mj.stageclock import add, clocking, stage


# ---------------------------------------------------------------------------- the analytic fast paths


def _rigid_run(name="fig9", **kw):
    sc = analytic.get_scenario(name)
    p = sc.params(analytic.PAPER.replace(**kw))
    return p, analytic.simulate(p, sc.u_L, sc.u_P, sc.t_end, model="rigid", alpha0=sc.alpha0)


def test_float_rhs_is_rhs_bit_for_bit():
    rng = np.random.default_rng(3)
    for l_T, R_z in ((0.02, 0.2), (0.0, 0.0), (0.05, 1.0)):
        rm = RigidModel(analytic.PAPER.replace(l_T=l_T, R_z=R_z))
        f = rm.float_rhs()
        for _ in range(500):
            x = rng.standard_normal(4) * rng.uniform(0.01, 300.0)
            u = rng.uniform(-1.0, 1.0, 2)
            want = rm.rhs(x, u)
            got = np.array(f(*(float(v) for v in x), float(u[0]), float(u[1])))
            assert np.array_equal(got, want), (x, u, got - want)


def test_vectorised_torques_and_loads_are_the_per_sample_loop_bit_for_bit():
    p, tr = _rigid_run(l_T=0.02)
    rm = RigidModel(p)
    X = np.column_stack([tr["i_L"], tr["i_P"], tr["omega_L"], tr["omega_P"]])
    U = np.column_stack([tr["u_L"], tr["u_P"]])
    d = np.array([rm.rhs(xi, ui) for xi, ui in zip(X, U)])
    want = p.K * X[:, :2] - p.k_r * X[:, 2:4] - p.J * d[:, 2:4]
    assert np.array_equal(rm.torques(X, U), want)
    # the trajectory's own M_L, M_P come from the same vectorised call
    assert np.array_equal(np.column_stack([tr["M_L"], tr["M_P"]]), want)


def _first_run_loop(mask, n_hold):
    """The specification: a scan for the first run of >= n_hold True (or one reaching the end)."""
    m = list(np.asarray(mask, bool))
    k, n = 0, len(m)
    while k < n:
        if m[k]:
            j = k
            while j < n and m[j]:
                j += 1
            if j - k >= n_hold or j == n:
                return k
            k = j
        else:
            k += 1
    return None


def test_first_run_is_the_scan():
    rng = np.random.default_rng(7)
    for _ in range(2000):
        n = int(rng.integers(0, 50))
        m = rng.random(n) < rng.random()
        h = int(rng.integers(0, 10))
        assert limits.first_run(m, h) == _first_run_loop(m, h), (m.astype(int), h)


# ---------------------------------------------------------------------------- the stage clocks


def test_stages_nest_by_name_and_cost_nothing_without_a_clock():
    with stage("x"):                        # no clock: nothing to record, no error
        pass
    with clocking() as c:
        with stage("outer"):
            with stage("inner"):
                time.sleep(0.01)
            add("given", 2.5)
        with stage("inner"):
            pass
    assert set(c.seconds) == {"outer", "outer/inner", "outer/given", "inner"}
    assert c.seconds["outer/given"] == 2.5
    assert c.seconds["outer"] >= c.seconds["outer/inner"] >= 0.01
    assert c.calls["inner"] == 1 and c.calls["outer/inner"] == 1


# ---------------------------------------------------------------------------- shared references


def _alt(p, name):
    """Another valid value of field ``name``."""
    v = getattr(p, name)
    if name == "gear_sense":
        return -v
    if name == "mu_caster":
        return v + 0.1
    return v * 1.5 if v else 0.1


@pytest.mark.parametrize("name", sweep_refs.UNUSED_BY_REFERENCES)
def test_the_references_do_not_read_the_fields_they_share(name):
    sc = dataclasses.replace(analytic.get_scenario("fig9"), t_end=0.3)
    p = sc.params(analytic.limits.base_params("real"))
    q = p.replace(**{name: _alt(p, name)})
    assert getattr(q, name) != getattr(p, name)
    assert sweep_refs.reference_key(sc, p, 1e-3) == sweep_refs.reference_key(sc, q, 1e-3)
    for model in ("rigid", "paper"):
        a = analytic.simulate_scenario(sc, p, model=model, dt=1e-3)
        b = analytic.simulate_scenario(sc, q, model=model, dt=1e-3)
        assert np.array_equal(a.data, b.data), (name, model)


def test_a_used_field_makes_another_key():
    sc = analytic.get_scenario("fig9")
    p = sc.params(analytic.PAPER)
    assert sweep_refs.reference_key(sc, p, 1e-3) != sweep_refs.reference_key(sc, p.replace(U_0=12.0), 1e-3)
    assert sweep_refs.reference_key(sc, p, 1e-3) != sweep_refs.reference_key(sc, p, 5e-4)


def _refs(n=4):
    tr = analytic.simulate_scenario(dataclasses.replace(analytic.get_scenario("fig9"), t_end=0.01 * n), model="paper")
    return {"rigid": tr, "paper": tr}


def test_shared_references_compute_once_wait_for_each_other_and_keep_nothing_failed():
    sweep_refs.clear_references()
    sc = analytic.get_scenario("fig9")
    p = sc.params(analytic.PAPER)
    calls = []
    gate = threading.Event()

    def slow():
        calls.append(1)
        gate.wait(5)
        return _refs()

    out = []
    th = [threading.Thread(target=lambda: out.append(sweep_refs.shared_references(sc, p, 1e-3, slow)))
          for _ in range(3)]
    for t in th:
        t.start()
    time.sleep(0.2)
    gate.set()
    for t in th:
        t.join(10)
    assert len(calls) == 1 and len(out) == 3 and all(o is out[0] for o in out)
    assert not out[0]["rigid"].data.flags.writeable           # one point cannot change another's reference
    q = p.replace(U_0=11.0)

    def boom():
        raise RuntimeError("solver failed")

    with pytest.raises(RuntimeError, match="solver failed"):
        sweep_refs.shared_references(sc, q, 1e-3, boom)
    assert sweep_refs.shared_references(sc, q, 1e-3, _refs) is not None      # the failure was not kept
    sweep_refs.clear_references()


def test_the_cache_keeps_to_its_budget(monkeypatch):
    sweep_refs.clear_references()
    sc = analytic.get_scenario("fig9")
    one = sum(tr.data.nbytes for tr in _refs().values())
    monkeypatch.setattr(sweep_refs, "CACHE_BYTES", 2 * one)
    counts = []
    for U_0 in (9.0, 10.0, 11.0, 9.0):          # the first one was dropped for the third: computed again
        p = sc.params(analytic.PAPER.replace(U_0=U_0))
        sweep_refs.shared_references(sc, p, 1e-3, lambda: counts.append(U_0) or _refs())
    assert counts == [9.0, 10.0, 11.0, 9.0]
    p = sc.params(analytic.PAPER.replace(U_0=11.0))
    sweep_refs.shared_references(sc, p, 1e-3, lambda: counts.append("again") or _refs())
    assert "again" not in counts                # the most recent ones stay
    monkeypatch.setattr(sweep_refs, "CACHE_BYTES", 0)
    sweep_refs.clear_references()
    for _ in range(2):
        sweep_refs.shared_references(sc, p, 1e-3, lambda: counts.append("none kept") or _refs())
    assert counts[-2:] == ["none kept", "none kept"]


def test_shared_references_change_no_bit_of_the_rows(monkeypatch):
    """A mu x U_0 map with its references shared across mu against the per-point path (every point
    computing its own references, the cache off): every column, MuJoCo's and the analytic ones, equal."""
    grid = {"mu": [5.0, 6.0], "U_0": [9.0, 12.0]}
    spec = sw.make_spec("fig9", grid, t_end=1.0)
    sweep_refs.clear_references()
    with sweep_worker.quiet_mujoco():
        shared = sweep_worker.run_chunk(spec, 0, spec.n_points)
        monkeypatch.setattr(sweep_refs, "CACHE_BYTES", 0)
        sweep_refs.clear_references()
        alone = sweep_worker.run_chunk(spec, 0, spec.n_points)
    assert [r["status"] for r in shared] == ["ok"] * 4
    cols = sweep_point.columns(spec)
    for a, b in zip(shared, alone):
        for c in cols:
            assert a[c] == b[c] or (isinstance(a[c], float) and math.isnan(a[c]) and math.isnan(b[c])), (c, a[c], b[c])
    # and the rows do differ between U_0 values: the test can see a wrong share
    assert shared[0]["B_vs_rigid_m"] != shared[1]["B_vs_rigid_m"]


# ---------------------------------------------------------------------------- the floor and the throughput figure


def test_throughput_against_the_floor_is_arithmetic_on_its_inputs():
    spec = sw.make_spec("fig9", {"mu": [5.0, 6.0]}, t_end=2.0)
    floor = sweep_cost.Floor(steps=1000, wall_s=0.2, cpu_s=0.1)          # 5,000 steps/s, 10,000 per CPU s
    tp = sweep_cost.throughput(spec, 8, 4.0, 2, floor)
    assert tp.steps == 8 * 2000
    assert tp.steps_per_s_per_core == pytest.approx(2000.0)
    assert tp.ratio == pytest.approx(0.4)
    assert tp.cpu_ratio is None
    assert "0.40 x the floor" in tp.line() and "5,000 steps/s" in tp.line() and "CPU" not in tp.line()
    tp = sweep_cost.throughput(spec, 8, 4.0, 2, floor, cpu_seconds=3.2)   # 5,000 steps per CPU s
    assert tp.cpu_ratio == pytest.approx(0.5)
    assert "per CPU second this process got, 0.50 x" in tp.line()
    both = floor.combined(sweep_cost.Floor(steps=1000, wall_s=0.3, cpu_s=0.3))
    assert (both.steps, both.steps_per_s, both.steps_per_cpu_s) == (2000, pytest.approx(4000.0), pytest.approx(5000.0))
    with pytest.raises(ValueError, match="a floor > 0"):
        sweep_cost.Throughput(1, 1.0, 1, 0.0)


def test_a_sweep_records_its_throughput_against_a_floor_measured_in_the_run(tmp_path):
    spec = sw.make_spec("fig9", {"mu": [5.0, 6.0]}, t_end=0.2)
    with clocking() as c:
        oc = sw.run_to_folder(spec, tmp_path / "S", progress=None, command=["test"])
    tp = oc.throughput
    assert tp is not None and tp.steps == 2 * 200 and tp.workers >= 1
    assert c.calls["floor"] == 2                # before and after the points
    assert tp.floor_steps_per_s > 0 and 0 < tp.ratio < 10 and 0 < tp.cpu_ratio < 10
    man = json.loads((tmp_path / "S" / sweep_files.MANIFEST_NAME).read_text())
    assert man["throughput"]["ratio_to_floor"] == pytest.approx(tp.ratio)
    # a MuJoCo-only sweep: its own floor alone, the line and the manifest's keys as they were before Drake's floor
    assert set(man["throughput"]) == {"steps", "seconds", "workers", "floor_steps_per_s", "steps_per_s_per_core",
                                      "ratio_to_floor", "cpu_seconds", "floor_steps_per_cpu_s", "cpu_ratio_to_floor",
                                      "on_cpu_s", "waiting_s", "time_split"}
    assert tp.line().startswith("throughput ") and "x the floor (the plugin's own rollout: " in tp.line()
    assert "Drake" not in tp.line() and tp.drake_steps is None
    # the stages the benchmark's breakdown reads were all clocked
    for k in ("floor", "references", "compare", "compare/physics", "mujoco", "predictions", "classification",
              "writing", "report"):
        assert c.seconds.get(k, 0) > 0, k
    assert c.seconds["compare/physics"] < c.seconds["mujoco"] < c.seconds["compare"]


def test_with_drake_the_floor_is_the_sum_of_its_simulators_floors():
    spec = sw.make_spec("fig9", {"mu": [5.0, 6.0]}, t_end=2.0, physics="real", simulators=("mujoco", "drake"))
    mj = sweep_cost.Floor(steps=1000, wall_s=0.2, cpu_s=0.1)          # 5,000 steps/s, 10,000 per CPU s
    dr = sweep_cost.Floor(steps=1000, wall_s=1.0, cpu_s=0.5)          # 1,000 steps/s, 2,000 per CPU s
    tp = sweep_cost.throughput(spec, 8, 40.0, 2, mj, cpu_seconds=50.0, drake_floor=dr, drake_points=6)
    # 8 x 2,000 MuJoCo steps at 5,000/s: 3.2 core-s; 6 x 2,001 Drake steps at 1,000/s: 12.006 core-s; over 80 core-s
    assert (tp.steps, tp.drake_steps) == (16_000, 12_006)
    assert tp.floor_core_s == {"mujoco": pytest.approx(3.2), "drake": pytest.approx(12.006)}
    assert tp.ratio == pytest.approx((3.2 + 12.006) / 80.0)
    assert tp.cpu_ratio == pytest.approx((1.6 + 6.003) / 50.0)
    line = tp.line()
    assert f"= {tp.ratio:.2f} x the floor of its simulators (MuJoCo 5,000 + Drake 1,000 steps/s per core" in line
    assert f"per CPU second this process got, {tp.cpu_ratio:.2f} x" in line
    d = tp.as_dict()
    assert d["ratio_to_floor"] == tp.ratio
    assert d["floors"]["drake"] == {"steps": 12_006, "floor_steps_per_s": pytest.approx(1000.0),
                                    "floor_steps_per_cpu_s": pytest.approx(2000.0), "floor_core_s": pytest.approx(12.006),
                                    "floor_cpu_s": pytest.approx(6.003), "stepping_cpu_s": None,
                                    "floor_run": {"steps_per_s": 1000.0, "steps_per_cpu_s": 2000.0}}
    assert d["floors"]["mujoco"]["floor_core_s"] == pytest.approx(3.2)
    json.dumps(d, allow_nan=False)
    # the points' own stepping known (9 CPU s): Drake's floor is it, in core-seconds at the floor run's share of a
    # core (1,000 steps/s per core against 2,000 per CPU s: 2 core-s per CPU s)
    tp = sweep_cost.throughput(spec, 8, 40.0, 2, mj, cpu_seconds=50.0, drake_floor=dr, drake_points=6,
                               drake_stepping_cpu_s=9.0)
    assert tp.floor_core_s == {"mujoco": pytest.approx(3.2), "drake": pytest.approx(18.0)}
    assert tp.ratio == pytest.approx((3.2 + 18.0) / 80.0) and tp.cpu_ratio == pytest.approx((1.6 + 9.0) / 50.0)
    fl = tp.as_dict()["floors"]["drake"]
    assert (fl["floor_cpu_s"], fl["stepping_cpu_s"]) == (9.0, 9.0)
    assert fl["floor_steps_per_cpu_s"] == pytest.approx(12_006 / 9.0)
    assert "MuJoCo 5,000 + Drake 667 steps/s per core" in tp.line()
    # without CPU times: no per-CPU ratio, the wall ratio still the sum
    assert sweep_cost.throughput(spec, 8, 40.0, 2, mj, drake_floor=dr, drake_points=6).cpu_ratio is None
    with pytest.raises(ValueError, match="Drake's floor > 0"):
        sweep_cost.Throughput(1, 1.0, 1, 1.0, drake_steps=1, drake_floor_steps_per_s=0.0)


@pytest.mark.skipif(not __import__("importlib").util.find_spec("pydrake"), reason="Drake not installed")
def test_drakes_floor_steps_the_drake_columns_own_run():
    """The floor advances exactly the run the sweep's Drake column simulates (the same robot, settling and duty): its
    state after k steps is bit for bit that run's row k."""
    from diffbot_mj.drake import simulate_drake

    spec = sw.make_spec("fig9", {"mu": [5.0]}, t_end=0.05, physics="real", simulators=("mujoco", "drake"))
    fr = sweep_cost.DrakeFloorRun(spec, threads=2, settle_time=sweep_point.SETTLE_S)
    assert fr.n == spec.n_steps + 1
    a = fr.measure(20)
    b = fr.measure()
    assert (a.steps, b.steps, a.threads) == (40, 2 * (spec.n_steps + 1 - 20), 2) and b.steps_per_s > 0
    with pytest.raises(ValueError, match="nothing left to measure"):
        fr.measure()
    fr2 = sweep_cost.DrakeFloorRun(spec, settle_time=sweep_point.SETTLE_S)
    fr2.measure(spec.n_steps)
    td = simulate_drake(spec.point_scenario(0), spec.point_params(0), dt=spec.dt, t_end=spec.t_end,
                        physics="real", settle_time=sweep_point.SETTLE_S)
    s = fr2.runs[0][0]
    q, v = s.state()
    assert q[s.q0 + 4] == td["x_B"][-1] and q[s.q0 + 5] == td["y_B"][-1] and q[s.q0 + 6] == td["z_B"][-1]
    assert np.array_equal(s.currents(), [td["i_L"][-1], td["i_P"][-1]])
    with pytest.raises(ValueError, match="threads = 0"):
        sweep_cost.DrakeFloorRun(spec, threads=0)


@pytest.mark.skipif(not __import__("importlib").util.find_spec("pydrake"), reason="Drake not installed")
def test_a_sweep_with_drake_records_both_floors_and_their_sum(tmp_path):
    from diffbot_mj.sweep._engines import ThreadsEngine

    spec = sw.make_spec("fig9", {"mu": [5.0, 6.0]}, t_end=0.05, physics="real", simulators=("mujoco", "drake"))
    with clocking() as c:
        oc = sw.run_to_folder(spec, tmp_path / "S", ThreadsEngine(1), progress=None, command=["test"])
    assert oc.counts["ok"] == 2
    assert c.calls["floor"] == 4                # MuJoCo's and Drake's, each before and after the points
    tp = oc.throughput
    man = json.loads((tmp_path / "S" / sweep_files.MANIFEST_NAME).read_text())["throughput"]
    fl = man["floors"]
    assert fl["mujoco"]["steps"] == 2 * spec.n_steps and fl["drake"]["steps"] == 2 * (spec.n_steps + 1)
    for sim in ("mujoco", "drake"):
        assert fl[sim]["floor_core_s"] == pytest.approx(fl[sim]["steps"] / fl[sim]["floor_steps_per_s"])
        assert fl[sim]["floor_cpu_s"] == pytest.approx(fl[sim]["steps"] / fl[sim]["floor_steps_per_cpu_s"])
    assert man["ratio_to_floor"] == pytest.approx((fl["mujoco"]["floor_core_s"] + fl["drake"]["floor_core_s"])
                                                  / (man["seconds"] * man["workers"]))
    assert man["cpu_ratio_to_floor"] == pytest.approx((fl["mujoco"]["floor_cpu_s"] + fl["drake"]["floor_cpu_s"])
                                                      / man["cpu_seconds"])
    # Drake's floor is the points' own stepping, at the floor run's share of a core; no row carries it as a column
    dr = fl["drake"]
    assert dr["floor_cpu_s"] == dr["stepping_cpu_s"] and 0 < dr["stepping_cpu_s"] < man["cpu_seconds"]
    assert dr["floor_core_s"] == pytest.approx(dr["stepping_cpu_s"] * dr["floor_run"]["steps_per_cpu_s"]
                                               / dr["floor_run"]["steps_per_s"])
    header = (tmp_path / "S" / sweep_files.CSV_NAME).read_text().splitlines()[0]
    assert header.split(",") == sweep_point.columns(spec) and sweep_point.DRAKE_STEPPING_KEY not in header
    # Drake steps some 10 times slower than MuJoCo: its floor is the larger part of the point's
    assert fl["drake"]["floor_steps_per_cpu_s"] < fl["mujoco"]["floor_steps_per_cpu_s"]
    assert "x the floor of its simulators (MuJoCo " in tp.line() and 0 < tp.ratio < 10
