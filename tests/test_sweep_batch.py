"""The batched rollout of a sweep's points (diffbot_mj.sweep._batch) against the unbatched path, bit for bit.

Half-second runs (500 steps) keep it cheap: the batched path differs from the unbatched one
in how the steps are grouped into rollout calls, not in how many there are.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from diffbot_mj import sweep as sw
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep import _worker as sweep_worker
from diffbot_mj.sweep import _batch as sb
from diffbot_mj.sweep import _cost as sweep_cost
from diffbot_mj.simulation import simulate_scenario

T = 0.5


def _unbatched(spec, i):
    return simulate_scenario(spec.point_scenario(i), spec.point_params(i), dt=spec.dt, t_end=spec.t_end,
                             settle_time=sweep_point.SETTLE_S, model_kwargs={"physics": spec.physics})


def test_batched_runs_on_two_threads_are_the_unbatched_runs_bit_for_bit():
    # four models (R_z and U_0 are the plugin's own configuration; l_T = 0 adds the outrigger caster and its contact
    # sensor, another model size) in one rollout on two threads: each thread's MjData steps several models in turn
    spec = sw.make_spec("fig9", {"R_z": [0.0, 0.4], "U_0": [9.0, 12.0], "l_T": [0.0, 0.02]}, t_end=T)
    pre = [sb.prepare(spec, i, sweep_point.SETTLE_S) for i in range(spec.n_points)]
    assert len({pp.bm.model.nsensordata for pp in pre}) == 2
    trs = sb.trajectories(spec, pre, sb.roll_out(pre, nthread=2))
    assert sorted(trs) == list(range(spec.n_points))
    finals = set()
    for i, tr in trs.items():
        ref = _unbatched(spec, i)
        assert np.array_equal(tr.data, ref.data, equal_nan=True), i
        assert tr.meta == ref.meta, i
        finals.add(float(tr["x_B"][-1]))
    # the points differ, so a model's configuration leaking into another's run would show
    assert len(finals) == spec.n_points


def test_a_rollout_warning_hands_the_point_back_and_leaves_the_others_untouched():
    spec = sw.make_spec("fig9", {"R_z": [0.0, 0.2, 0.4]}, t_end=T)
    pre = [sb.prepare(spec, i, sweep_point.SETTLE_S) for i in range(spec.n_points)]
    # point 1 starts with a speed MuJoCo refuses (mjWARN_BADQVEL and a reset at its first step): the rollout on the
    # same thread's MjData goes on to point 2
    pre[1].state0 = pre[1].state0.copy()
    pre[1].state0[1 + pre[1].bm.model.nq] = 1e11
    runs = sb.roll_out(pre, nthread=1)
    st = runs[1][0]
    assert not np.all(np.diff(st[:, 0]) > 0)          # its time does not advance: MuJoCo reset it
    trs = sb.trajectories(spec, pre, runs)
    assert sorted(trs) == [0, 2]
    for i in (0, 2):
        assert np.array_equal(trs[i].data, _unbatched(spec, i).data, equal_nan=True)


def test_a_warning_in_the_last_recorded_step_shows_in_the_extra_step():
    spec = sw.make_spec("fig9", {"R_z": [0.0]}, t_end=T)
    pre = [sb.prepare(spec, 0, sweep_point.SETTLE_S)]
    st, sd = sb.roll_out(pre)[0]
    assert st.shape[0] == spec.n_steps + 2
    assert sb.trajectories(spec, pre, [(st, sd)])
    # a rollout that warned in step n repeats that step's state in row n + 1 (MuJoCo's rollout stops stepping)
    frozen = st.copy()
    frozen[-1] = frozen[-2]
    assert sb.trajectories(spec, pre, [(frozen, sd)]) == {}


def test_the_sweep_rows_are_the_unbatched_rows_with_points_that_cannot_be_batched():
    # k_r = 2000: MuJoCo flags a bad qvel while the robot settles (tests/test_sweep.py): those points are handed
    # back and run on the unbatched path, which names the warning; L = 1e-4 H makes the current loop unstable at
    # 1 ms, which the plugin refuses when the model compiles: an error point
    spec = sw.make_spec("fig9", {"k_r": [0.002, 2000.0], "L": [0.05, 1e-4]}, t_end=0.2)
    with sweep_worker.quiet_mujoco():
        want = [sweep_point.run_point(spec, i) for i in range(spec.n_points)]
        got = sweep_worker.run_chunk(spec, 0, spec.n_points)
    assert got == want
    assert [r["status"] for r in got] == ["ok", "error", "diverged", "error"]
    assert [sb.prepare(spec, i, sweep_point.SETTLE_S) is None for i in range(4)] == [False, True, True, True]


def test_batches_of_any_size_give_the_same_rows(monkeypatch):
    spec = sw.make_spec("fig9", {"U_0": [9.0, 10.0, 11.0]}, t_end=0.2)
    one = sb.rows(spec, 0, 3, sweep_point.run_point, sweep_point.SETTLE_S, batch=1)
    assert sb.rows(spec, 0, 3, sweep_point.run_point, sweep_point.SETTLE_S, batch=3, nthread=2) == one
    assert sb.batchable(spec)
    assert not sb.batchable(sw.make_spec("square", {"T_s": [0.01]}, t_end=0.2))
    monkeypatch.setattr(sb, "BATCH", 0)            # off: every point on the unbatched path, the same rows
    assert not sb.batchable(spec)
    with sweep_worker.quiet_mujoco():
        assert sweep_worker.run_chunk(spec, 0, 3) == one


# ---------------------------------------------------------------------------- the floor on as many threads


def test_the_floor_carries_the_warmstart_of_a_copy_that_ran(monkeypatch):
    """MuJoCo's pool may give every copy to one thread's MjData and leave the first untouched (measured: in 5 of
    200 two-copy rollouts of 20 steps the first data did not run, in 189 it ran both): the second half must
    continue from a data that ran, or it starts from a stale warmstart and ends elsewhere. Forced here: every
    copy runs on the last data."""
    from mujoco import rollout

    real = rollout.rollout

    def last_data_only(model, data, *args, **kwargs):
        return real(model, [data[-1]] if isinstance(data, list) else data, *args, **kwargs)

    spec = sw.make_spec("fig9", {"mu": [5.0]}, t_end=0.4)
    whole = sweep_cost.FloorRun(spec, threads=1)
    whole.measure()
    halves = sweep_cost.FloorRun(spec, threads=2)
    monkeypatch.setattr(rollout, "rollout", last_data_only)
    halves.measure(150)
    halves.measure()
    assert halves.datas[0].time == 0.0            # the first data never ran
    assert np.array_equal(whole.state, halves.state)


def test_the_floor_in_halves_is_its_whole_run_and_counts_every_thread():
    spec = sw.make_spec("fig9", {"mu": [5.0]}, t_end=0.4)
    whole = sweep_cost.FloorRun(spec, threads=1)
    st_whole = whole.measure()
    halves = sweep_cost.FloorRun(spec, threads=2)
    a = halves.measure(150)
    b = halves.measure()
    assert (a.steps, b.steps, a.threads) == (300, 500, 2)
    assert whole.done == halves.done == 400
    # the second half continues the first: state and warmstart carried, the same end as the whole run
    assert np.array_equal(whole.state, halves.state)
    both = a.combined(b)
    assert both.steps_per_s == pytest.approx(800 / (2 * (a.wall_s + b.wall_s)))
    assert st_whole.steps == 400 and st_whole.steps_per_cpu_s > 0
    with pytest.raises(ValueError, match="nothing left"):
        halves.measure()
    with pytest.raises(ValueError, match="1 and 2 threads; expected the same"):
        st_whole.combined(a)
    with pytest.raises(ValueError, match="threads = 0"):
        sweep_cost.FloorRun(spec, threads=0)
    one = sweep_cost.floor_rate(spec, steps=50, threads=2)
    assert (one.steps, one.threads) == (100, 2) and one.steps_per_s > 0


def test_the_time_split_is_arithmetic_on_the_scheduler_seconds():
    spec = sw.make_spec("fig9", {"mu": [5.0]}, t_end=2.0)
    floor = sweep_cost.Floor(steps=1000, wall_s=0.2, cpu_s=0.1)
    tp = sweep_cost.throughput(spec, 8, 4.0, 2, floor, cpu_seconds=3.2, sched=(4.0, 3.0))
    assert tp.time_split() == pytest.approx({"on_cpu": 0.5, "waiting": 0.375, "asleep": 0.125})
    assert "50 % on a CPU, 38 % waiting for one (other work), 12 % asleep" in tp.line()
    assert sweep_cost.throughput(spec, 8, 4.0, 2, floor).time_split() is None
    on, wait = sweep_cost.sched_seconds()
    assert on > 0 and wait >= 0


def test_a_sweep_without_the_floor_records_no_throughput(tmp_path):
    spec = sw.make_spec("fig9", {"mu": [5.0]}, t_end=0.05)
    oc = sw.run_to_folder(spec, tmp_path / "S", progress=None, command=["test"], measure_floor=False)
    assert oc.throughput is None and oc.counts["ok"] == 1
