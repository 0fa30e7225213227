"""Sweep engines side by side, and the memory of a sweep against its size.

    .venv/bin/python benchmarks/bench_sweep.py [--json] [--points 1000] [--t-end 0.05] [--skip-memory]

1. Per-point cost of a full-length fig9 point (20 s, RK4, 1 ms), by stage: model
   build, settling, rollout, the two analytic references (one process, one thread).
2. Throughput on a ``--points`` grid (fig9, R_z x l_T x k_v, ``--t-end`` seconds
   per point, default chunking) of the threads engine (this machine's cores) and
   of the Ray engine (a local instance, as many workers), each as points per
   second of sweep time; Ray's start-up (``ray.init`` plus every worker importing
   MuJoCo and the plugin) is measured and reported separately. Ray's overhead per
   task is measured with empty chunks; the driver's serial work per chunk (CSV
   rows appended and fsynced) and per point (validation) are timed apart.
3. Peak RSS of a whole ``diffbot sweep`` process (subprocess, ``os.wait4``) for
   100 and for 10,000 points at ``--t-end`` 0.01 s, and the peak before the
   report (from the manifest): memory is bounded by the chunks in flight, so the
   ratio stays near 1.

Targets: Ray's throughput >= 0.8 x the threads engine's (1,000 points);
peak RSS(10,000 points) <= 2 x peak RSS(100 points). Exit 0 when both are
met, 1 naming the one missed. The machine has 2 cores shared with others:
the load average is recorded with the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import analytic
from diffbot_mj import sweep as sw
from diffbot_mj.sweep_engines import RayEngine, ThreadsEngine, usable_cores


def grid_of(n: int) -> dict[str, list[float]]:
    """A fig9 grid of about n points over R_z, l_T, k_v (every point a healthy robot)."""
    k = max(1, round(n ** (1 / 3)))
    m = max(1, n // (k * k))
    return {"R_z": list(np.linspace(0.0, 0.5, k)), "l_T": list(np.linspace(0.0, 0.03, k)),
            "k_v": list(np.linspace(0.05, 0.2, m))}


def stage_costs(rounds: int = 3) -> dict[str, float]:
    """Seconds per stage of one full fig9 point (best of ``rounds``)."""
    import mujoco
    from mujoco import rollout

    from diffbot_mj.robot import build_model
    from diffbot_mj.runner import scenario_controls, settle

    sc = analytic.get_scenario("fig9")
    p = sc.params(analytic.PAPER)
    n = int(round(sc.t_end / 1e-3))
    best = {k: math.inf for k in ("build", "settle", "rollout", "analytic")}
    for _ in range(rounds):
        t = time.perf_counter()
        bm = build_model(p, motor="plugin")
        t1 = time.perf_counter()
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, sw.SETTLE_S)
        t2 = time.perf_counter()
        S = mujoco.mjtState.mjSTATE_FULLPHYSICS
        s0 = np.empty(mujoco.mj_stateSize(bm.model, S))
        mujoco.mj_getState(bm.model, d, s0, S)
        U, _ = scenario_controls(sc, n, 1e-3)
        t3 = time.perf_counter()
        rollout.rollout(bm.model, mujoco.MjData(bm.model), s0[None], U[None, :n])
        t4 = time.perf_counter()
        for model in ("rigid", "paper"):
            analytic.simulate(p, sc.u_L, sc.u_P, sc.t_end, dt=1e-3, model=model, alpha0=sc.alpha0)
        t5 = time.perf_counter()
        for k, v in zip(best, (t1 - t, t2 - t1, t4 - t3, t5 - t4)):
            best[k] = min(best[k], v)
    best["total"] = sum(best.values())
    best["steps"] = n
    best["rollout_us_per_step"] = best["rollout"] / n * 1e6
    return best


def spec_cost(n: int) -> float:
    """Seconds per point of make_spec (every point's parameters validated up front)."""
    g = grid_of(n)
    g["l_L"] = [0.04, 0.05]                 # a grid that touches the track width: combinations are checked
    t = time.perf_counter()
    spec = sw.make_spec("fig9", g, t_end=0.01)
    return (time.perf_counter() - t) / spec.n_points


def throughput(engine, spec, chunk=None) -> tuple[float, float]:
    """(points/s of sweep time, seconds) with ``engine`` already entered."""
    size = chunk or sw.default_chunk(spec.n_points, engine.workers)
    bounds = [(a, min(a + size, spec.n_points)) for a in range(0, spec.n_points, size)]
    t = time.perf_counter()
    n = 0
    with sw.quiet_mujoco():
        for rows in engine.map_ordered(sw.run_chunk, spec, bounds):
            n += len(rows)
    s = time.perf_counter() - t
    assert n == spec.n_points
    return n / s, s


def ray_task_overhead(eng: RayEngine, spec, tasks: int = 400) -> float:
    """Seconds per empty task (no point), with the engine's window of tasks in flight."""
    bounds = [(0, 0)] * tasks
    t = time.perf_counter()
    for _ in eng.map_ordered(sw.run_chunk, spec, bounds):
        pass
    return (time.perf_counter() - t) / tasks


def driver_chunk_cost(spec, rows_per_chunk: int, rounds: int = 50) -> float:
    """Seconds the driver spends per chunk on sweep.csv: format the rows, append, flush, fsync."""
    rows = sw.run_chunk(spec, 0, 1) * rows_per_chunk
    cols = sw.columns(spec)
    # in the temporary directory (here the same ext4 disk as the work tree), never the current one
    with tempfile.NamedTemporaryFile("w", prefix="bench-sweep-", suffix=".csv") as fh:
        t = time.perf_counter()
        for _ in range(rounds):
            fh.write(sw.csv_text(cols, rows))
            fh.flush()
            os.fsync(fh.fileno())
        return (time.perf_counter() - t) / rounds


def peak_rss(n: int, t_end: float, workdir: Path) -> dict:
    """Peak RSS [MiB] and wall time of a ``diffbot sweep`` process over a k x k grid, k = sqrt(n)."""
    k = round(math.sqrt(n))
    g = {"R_z": list(np.linspace(0, 0.5, k)), "l_T": list(np.linspace(0, 0.03, k))}
    args = [sys.executable, "-m", "diffbot_mj.cli", "sweep", "--scenario", "fig9", "--t-end", str(t_end),
            "--out", str(workdir / f"S{n}")]
    for k, v in g.items():
        args += ["--grid", f"{k}=" + ",".join(repr(float(x)) for x in v)]
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    t = time.perf_counter()
    proc = subprocess.Popen(args, cwd=workdir, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    err = proc.stderr.read().decode()
    proc.stderr.close()
    rc = os.waitstatus_to_exitcode(status)
    if rc != 0:
        raise SystemExit(f"bench_sweep: the {n}-point sweep exited {rc}: {err[-2000:]}")
    points = math.prod(len(v) for v in g.values())
    man = json.loads((workdir / f"S{n}" / "sweep.manifest.json").read_text())
    return {"points": points, "peak_rss_mib": ru.ru_maxrss / 1024, "wall_s": wall,
            "peak_rss_mib_after_points": man["peak_rss_mib_after_points"], "chunk": man["chunk"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--t-end", type=float, default=0.05, help="seconds simulated per point in the throughput runs")
    ap.add_argument("--skip-memory", action="store_true")
    a = ap.parse_args(argv)
    res: dict = {"cores": usable_cores(), "loadavg_1min_start": os.getloadavg()[0]}
    res["stage_s"] = stage_costs()
    spec = sw.make_spec("fig9", grid_of(a.points), t_end=a.t_end)
    res["points"], res["t_end"] = spec.n_points, spec.t_end
    w = usable_cores()
    with ThreadsEngine(1) as eng:
        res["threads1_points_per_s"], _ = throughput(eng, sw.make_spec("fig9", grid_of(a.points // 4), t_end=a.t_end))
    with ThreadsEngine(w) as eng:
        res["threads_points_per_s"], res["threads_s"] = throughput(eng, spec)
    t = time.perf_counter()
    with RayEngine(workers=w) as eng:
        res["ray_startup_s"] = eng.startup_s
        res["ray_points_per_s"], res["ray_s"] = throughput(eng, spec)
        res["ray_s_per_empty_task"] = ray_task_overhead(eng, spec)
    res["ray_shutdown_s"] = time.perf_counter() - t - res["ray_startup_s"] - res["ray_s"]
    res["chunk"] = sw.default_chunk(spec.n_points, w)
    res["ratio_ray_vs_threads"] = res["ray_points_per_s"] / res["threads_points_per_s"]
    res["ratio_threads_vs_1_thread"] = res["threads_points_per_s"] / res["threads1_points_per_s"]
    res["driver_s_per_chunk_csv"] = driver_chunk_cost(spec, res["chunk"])
    res["make_spec_s_per_point"] = spec_cost(a.points)
    targets = {"ray_ge_0.8x_threads": res["ratio_ray_vs_threads"] >= 0.8}
    if not a.skip_memory:
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
            res["memory_small"] = peak_rss(100, 0.01, Path(tmp))
            res["memory_large"] = peak_rss(10_000, 0.01, Path(tmp))
        res["ratio_rss_10000_vs_100"] = res["memory_large"]["peak_rss_mib"] / res["memory_small"]["peak_rss_mib"]
        targets["rss_10000_le_2x_100"] = res["ratio_rss_10000_vs_100"] <= 2.0
    res["targets_met"] = targets
    res["loadavg_1min_end"] = os.getloadavg()[0]
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        st = res["stage_s"]
        print(f"one fig9 point (20 s): build {st['build'] * 1e3:.1f} ms, settle {st['settle'] * 1e3:.1f} ms, "
              f"rollout {st['rollout']:.3f} s ({st['rollout_us_per_step']:.1f} us/step), analytic x2 "
              f"{st['analytic']:.3f} s; total {st['total']:.3f} s")
        print(f"{res['points']} points x {res['t_end']:g} s, chunk {res['chunk']}: threads ({w}) "
              f"{res['threads_points_per_s']:.1f} points/s = {res['ratio_threads_vs_1_thread']:.2f} x 1 thread; "
              f"ray ({w} workers) {res['ray_points_per_s']:.1f} points/s = {res['ratio_ray_vs_threads']:.3f} x threads "
              f"(start-up {res['ray_startup_s']:.2f} s, shutdown {res['ray_shutdown_s']:.2f} s, not counted)")
        print(f"ray overhead: {res['ray_s_per_empty_task'] * 1e3:.2f} ms per empty task; driver writes a chunk "
              f"of {res['chunk']} rows to sweep.csv (fsync) in {res['driver_s_per_chunk_csv'] * 1e3:.2f} ms; "
              f"grid validation {res['make_spec_s_per_point'] * 1e6:.1f} us per point")
        if not a.skip_memory:
            ms, ml = res["memory_small"], res["memory_large"]
            print(f"peak RSS: {ms['points']} points {ms['peak_rss_mib']:.0f} MiB ({ms['wall_s']:.1f} s), "
                  f"{ml['points']} points {ml['peak_rss_mib']:.0f} MiB ({ml['wall_s']:.1f} s): "
                  f"ratio {res['ratio_rss_10000_vs_100']:.3f}; before the report "
                  f"{ms['peak_rss_mib_after_points']:.0f} vs {ml['peak_rss_mib_after_points']:.0f} MiB")
        print(f"load average {res['loadavg_1min_start']:.2f} -> {res['loadavg_1min_end']:.2f}")
        print("targets met: " + ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in targets.items()))
    missed = [k for k, v in targets.items() if not v]
    if missed:
        print("bench_sweep: target missed: " + ", ".join(missed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
