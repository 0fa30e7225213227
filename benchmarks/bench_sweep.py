"""Sweep engines side by side, and the memory of a sweep against its size.

    .venv/bin/python benchmarks/bench_sweep.py [--json] [--points 1000] [--t-end 0.05] [--skip-memory]
        [--breakdown] [--drake] [--maps] [--maps-ray] [--map-points 32] [--drake-map-points 8] [--drake-map-only]
        [--big-map N] [--only-new]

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

4. Where a full-length point's time goes (``--breakdown``, one thread, a real
   ``diffbot sweep`` run into a temporary folder with the stage clocks of
   :mod:`diffbot_mj.stageclock` on): MuJoCo's rollout (physics), the rest of the
   MuJoCo run (build, settle, recording), the rigid and paper references, the
   comparison's metrics, the predicted loads and events, classification
   (status, emergent events, the error measure), the convergence reruns, Drake,
   writing sweep.csv and the manifest, the report, the floor's own rollout, and
   what is left (the engine, Python glue): each as a share of the sweep's wall
   time, for paper and real physics, real also with ``--converge`` and with Drake
   as the second simulator (``--drake``; its cost per point against MuJoCo's alone).
5. The maps against the floor (``--maps``): fig9 maps of ``--map-points`` full-length
   points on the threads engine (and Ray with ``--maps-ray``), each one's MuJoCo
   steps/s/core over the plugin's own rollout steps/s per core on as many threads at once over a whole run, measured in the
   same run (:mod:`diffbot_mj.sweep._cost`): over mu x U_0 (references shared
   across mu), the same with sharing off (the per-point path), and over R_z x l_T
   (one reference per point). With ``--drake`` (or ``--drake-map-only``, which runs no other map): a real-physics
   map of ``--drake-map-points`` full-length points over mu x U_0 with Drake as the second simulator against the
   floor of its simulators (MuJoCo's rollout plus Drake's own stepping of point 0's run,
   :class:`diffbot_mj.sweep._cost.DrakeFloorRun`, both on as many threads as the map's workers, in the same run),
   and the same grid on MuJoCo alone: a point's cost with Drake against MuJoCo alone.

6. A big map (``--big-map N``): ``diffbot sweep`` of a full-length fig9 map of N points over
   mu x U_0 in a process of its own, and of 100 points: sweep and CPU seconds, the
   throughput its manifest records (the floor measured in that run), and its resident
   memory sampled against the rows written; the 10,000-point map's memory extrapolated
   from the growth per point over the second half of the N points, only where that is flat.

Targets: Ray's throughput >= 0.8 x the threads engine's (1,000 points);
peak RSS(10,000 points) <= 2 x peak RSS(100 points); with ``--maps``: mu x U_0
>= 0.8 x the floor, R_z x l_T >= 0.6 x (and Ray's mu x U_0 >= 0.8 x with
``--maps-ray``; with ``--drake`` the map with Drake >= 0.6 x the floor of its simulators, per CPU second, as
the load on a shared machine makes wall seconds unfair); with ``--big-map 1000``: the map's sweep time <= 300 s, and the extrapolated
10,000-point map's peak RSS <= 2 x the 100-point map's. Exit 0 when every target run is met, 1 naming the one missed.
The machine has 2 cores shared with others: the load average is recorded with
the numbers.

    .venv/bin/python benchmarks/bench_sweep.py --only-new --breakdown --maps    # ~2 min on 2 quiet cores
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
from diffbot_mj.sweep import _driver as sweep_driver
from diffbot_mj.sweep import _files as sweep_files
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep import _worker as sweep_worker
from diffbot_mj.sweep import _references as sweep_refs
from diffbot_mj.stageclock import clocking
from diffbot_mj.sweep._engines import ThreadsEngine
from diffbot_mj.sweep._ray_engine import RayEngine
from diffbot_mj.sweep import usable_cores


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
    from diffbot_mj.simulation import scenario_controls, settle

    sc = analytic.get_scenario("fig9")
    p = sc.params(analytic.PAPER)
    n = int(round(sc.t_end / 1e-3))
    best = {k: math.inf for k in ("build", "settle", "rollout", "analytic")}
    for _ in range(rounds):
        t = time.perf_counter()
        bm = build_model(p, motor="plugin")
        t1 = time.perf_counter()
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, sweep_point.SETTLE_S)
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
    size = chunk or sweep_driver.default_chunk(spec.n_points, engine.workers)
    bounds = [(a, min(a + size, spec.n_points)) for a in range(0, spec.n_points, size)]
    t = time.perf_counter()
    n = 0
    with sweep_worker.quiet_mujoco():
        for rows in engine.map_ordered(sweep_worker.run_chunk, spec, bounds):
            n += len(rows)
    s = time.perf_counter() - t
    assert n == spec.n_points
    return n / s, s


def ray_task_overhead(eng: RayEngine, spec, tasks: int = 400) -> float:
    """Seconds per empty task (no point), with the engine's window of tasks in flight."""
    bounds = [(0, 0)] * tasks
    t = time.perf_counter()
    for _ in eng.map_ordered(sweep_worker.run_chunk, spec, bounds):
        pass
    return (time.perf_counter() - t) / tasks


def driver_chunk_cost(spec, rows_per_chunk: int, rounds: int = 50) -> float:
    """Seconds the driver spends per chunk on sweep.csv: format the rows, append, flush, fsync."""
    rows = sweep_worker.run_chunk(spec, 0, 1) * rows_per_chunk
    cols = sweep_point.columns(spec)
    # in the temporary directory (here the same ext4 disk as the work tree), never the current one
    with tempfile.NamedTemporaryFile("w", prefix="bench-sweep-", suffix=".csv") as fh:
        t = time.perf_counter()
        for _ in range(rounds):
            fh.write(sweep_files.csv_text(cols, rows))
            fh.flush()
            os.fsync(fh.fileno())
        return (time.perf_counter() - t) / rounds


def peak_rss(n: int, t_end: float, workdir: Path) -> dict:
    """Peak RSS [MiB] and wall time of a ``diffbot sweep`` process over a k x k grid, k = sqrt(n)."""
    k = round(math.sqrt(n))
    g = {"R_z": list(np.linspace(0, 0.5, k)), "l_T": list(np.linspace(0, 0.03, k))}
    args = [sys.executable, "-m", "diffbot_mj", "sweep", "--scenario", "fig9", "--t-end", str(t_end),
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


#: the top-level stages of a sweep point (diffbot_mj.sweep._point and diffbot_mj.sweep mark them); "compare" holds
#: the MuJoCo run
TOP = ("references", "compare", "predictions", "classification", "convergence", "drake", "writing", "report", "floor")


def shares(clock, wall: float) -> dict[str, float]:
    """The breakdown of a sweep's wall time: seconds per stage, nested stages split out, and the rest."""
    sec = clock.seconds
    g = sec.get
    out = {"physics": g("compare/physics", 0.0),
           "mujoco_build_settle_record": g("mujoco", 0.0) - g("compare/physics", 0.0),
           "compare_metrics": g("compare", 0.0) - g("mujoco", 0.0),
           "references": g("references", 0.0), "predictions": g("predictions", 0.0),
           "classification": g("classification", 0.0),
           "convergence_physics": g("convergence/physics", 0.0),
           "convergence_rest": g("convergence", 0.0) - g("convergence/physics", 0.0),
           # Drake's Simulator.AdvanceTo of every Drake run of the point (its own and the verdict's studies), and
           # the rest of the stage: building, settling, recording each step, the events
           "drake_physics": g("drake/physics", 0.0), "drake_rest": g("drake", 0.0) - g("drake/physics", 0.0),
           "writing": g("writing", 0.0), "report": g("report", 0.0),
           "floor": g("floor", 0.0)}
    out["other"] = wall - sum(g(k, 0.0) for k in TOP)
    return out


def breakdown(physics: str, grid: dict, converge: bool = False, simulators=("mujoco",), workdir: Path = None) -> dict:
    """One thread, a real sweep into ``workdir``: seconds per stage (:func:`shares`) and per point."""
    spec = sw.make_spec("fig9", grid, physics=physics, converge=converge, simulators=simulators)
    sweep_refs.clear_references()
    out = workdir / f"B-{physics}-{int(converge)}-{len(simulators)}-{len(list(workdir.iterdir()))}"
    with clocking() as clock:
        t = time.perf_counter()
        oc = sw.run_to_folder(spec, out, ThreadsEngine(1), progress=None, command=["bench_sweep"])
        wall = time.perf_counter() - t
    sh = shares(clock, wall)
    return {"physics": physics, "converge": converge, "simulators": list(simulators), "points": spec.n_points,
            "n_steps": spec.n_steps, "wall_s": wall, "s_per_point": wall / spec.n_points, "seconds": sh,
            "share": {k: v / wall for k, v in sh.items()}, "counts": oc.counts,
            "throughput": oc.throughput.as_dict() if oc.throughput else None}


def map_grid(kind: str, n: int) -> dict:
    """A fig9 grid of >= n points: ``mu_U0`` (8 mu values x U_0) or ``Rz_lT`` (R_z x l_T, 4 l_T values)."""
    if kind == "mu_U0":
        k = max(1, math.ceil(n / 8))
        return {"mu": list(np.linspace(5.0, 6.0, 8)), "U_0": list(np.linspace(9.0, 12.0, k))}
    k = max(1, math.ceil(n / 4))
    return {"R_z": list(np.linspace(0.0, 0.5, k)), "l_T": list(np.linspace(0.0, 0.03, 4))}


def map_run(engine, grid: dict, workdir: Path, share: bool = True, physics: str | None = None,
            simulators=("mujoco",)) -> dict:
    """A full-length fig9 map written by ``sw.run_to_folder``: its seconds and its throughput against the floor (with Drake,
    the floor of its simulators)."""
    spec = sw.make_spec("fig9", grid, simulators=simulators, **({"physics": physics} if physics else {}))
    sweep_refs.clear_references()
    keep = sweep_refs.CACHE_BYTES
    if not share:
        sweep_refs.CACHE_BYTES = 0          # every reference computed for its point: the per-point path
    try:
        out = workdir / f"M{len(list(workdir.iterdir()))}"
        with clocking() as clock:
            oc = sw.run_to_folder(spec, out, engine, progress=None, command=["bench_sweep"])
    finally:
        sweep_refs.CACHE_BYTES = keep
    tp = oc.throughput.as_dict()
    return {"points": spec.n_points, "seconds": oc.seconds, "s_per_point": oc.seconds / spec.n_points,
            "cpu_s_per_point": tp["cpu_seconds"] / spec.n_points if tp["cpu_seconds"] else None,
            "counts": oc.counts, "shared_references": share, "physics": spec.physics,
            "simulators": list(spec.simulators), "stage_s": dict(clock.seconds), **tp}


#: a real-physics fig9 map's grid with Drake (mu x U_0; every point inside the contact law's range)
def drake_map_grid(n: int) -> dict:
    """mu x U_0, 4 mu values and ceil(n / 4) supply voltages: >= n real-physics points."""
    k = max(1, math.ceil(n / 4))
    return {"mu": list(np.linspace(5.0, 6.0, 4)), "U_0": list(np.linspace(9.0, 12.0, k))}


def drake_maps(n: int, workdir: Path, workers: int) -> dict:
    """The real-physics map with Drake as the second simulator against the floor of its simulators, and the same
    grid on MuJoCo alone: the cost per point of each (wall and CPU seconds) and their ratio."""
    g = drake_map_grid(n)
    with ThreadsEngine(workers) as eng:
        alone = map_run(eng, g, workdir, physics="real")
        both = map_run(eng, g, workdir, physics="real", simulators=("mujoco", "drake"))
    return {"mujoco_alone": alone, "with_drake": both,
            "cost_per_point_vs_mujoco_alone": both["s_per_point"] / alone["s_per_point"],
            "cpu_cost_per_point_vs_mujoco_alone": (both["cpu_s_per_point"] / alone["cpu_s_per_point"]
                                                   if both["cpu_s_per_point"] and alone["cpu_s_per_point"] else None)}


def _print_drake_map(d: dict) -> None:
    a, b = d["mujoco_alone"], d["with_drake"]
    fl = b["floors"]
    print(f"map real_drake_threads: {b['points']} full-length real-physics fig9 points with Drake in {b['seconds']:.2f} s "
          f"({b['s_per_point']:.2f} s a point, {b['cpu_s_per_point']:.2f} CPU s) on {b['workers']} threads = "
          f"{b['ratio_to_floor']:.2f} x the floor of its simulators (MuJoCo {fl['mujoco']['floor_steps_per_s']:,.0f} + "
          f"Drake {fl['drake']['floor_steps_per_s']:,.0f} steps/s per core on as many threads, this run: "
          f"{fl['mujoco']['floor_core_s']:.1f} + {fl['drake']['floor_core_s']:.1f} core-s); per CPU second "
          + (f"{b['cpu_ratio_to_floor']:.2f} x" if b["cpu_ratio_to_floor"] else "n/a")
          + f" (MuJoCo {fl['mujoco']['floor_steps_per_cpu_s']:,.0f} + Drake {fl['drake']['floor_steps_per_cpu_s']:,.0f} "
          "steps per CPU s)" + _split_text(b.get("time_split")))
    print(f"map real_mujoco_alone_threads: the same {a['points']} points on MuJoCo alone in {a['seconds']:.2f} s "
          f"({a['s_per_point']:.3f} s a point, {a['cpu_s_per_point']:.3f} CPU s) = {a['ratio_to_floor']:.2f} x its floor; "
          f"a point with Drake costs {d['cost_per_point_vs_mujoco_alone']:.1f} x the point on MuJoCo alone "
          f"(per CPU second {d['cpu_cost_per_point_vs_mujoco_alone']:.1f} x)")
    st = b["stage_s"]
    print("  the Drake map's stage seconds (summed over threads): " + ", ".join(
        f"{k} {v:.1f}" for k, v in sorted(st.items(), key=lambda kv: -kv[1]) if v >= 0.05))


def _tree(pid: int) -> list[int]:
    """``pid`` and every process descending from it (from ``/proc``)."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    ppid = int(fh.read().rpartition(")")[2].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        q = todo.pop()
        out.append(q)
        todo += kids.get(q, [])
    return out


def _tree_pss_mib(pid: int) -> float:
    """The proportional set size of ``pid``'s whole process tree [MiB]: with the Ray engine the map's memory is
    the driver's, the raylet's, the GCS's, the agents' and the workers' (each shared page counted once, split
    between its sharers; the object store's shared memory included)."""
    kib = 0
    for q in _tree(pid):
        try:
            with open(f"/proc/{q}/smaps_rollup") as fh:
                kib += next(int(ln.split()[1]) for ln in fh if ln.startswith("Pss:"))
        except (OSError, StopIteration):
            pass
    return kib / 1024


def big_map(n: int, workdir: Path, every_s: float = 2.0, engine: str = "threads") -> dict:
    """A ``diffbot sweep`` process of a full-length fig9 map of >= n points over mu x U_0 (:func:`map_grid`) on
    this machine's cores (``engine`` "threads", or "ray": a local instance of as many workers): wall and CPU
    seconds (``os.wait4``; with Ray the driver's alone), the throughput its manifest records, and its resident
    memory sampled every ``every_s`` against the rows written so far (from ``/proc``; with Ray also the whole
    process tree's proportional set size, the memory the map holds)."""
    g = map_grid("mu_U0", n)
    out = workdir / f"BIG{n}-{engine}"
    args = [sys.executable, "-m", "diffbot_mj", "sweep", "--scenario", "fig9", "--out", str(out)]
    if engine == "ray":
        args += ["--engine", "ray", "--workers", str(usable_cores())]
    # a 10,000-point map is some 2e8 steps, over the command's default --max-steps (4.5e7: the guard against
    # a mistyped grid); this one is meant
    args += ["--max-steps", f"{max(4.5e7, 1.5 * n * 20_000):.3g}"]
    for k, v in g.items():
        args += ["--grid", f"{k}=" + ",".join(repr(float(x)) for x in v)]
    load0 = os.getloadavg()[0]
    t = time.perf_counter()
    proc = subprocess.Popen(args, cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    samples = []                       # (seconds, rows written, RSS MiB[, the tree's PSS MiB with Ray])
    csv_path = out / sweep_files.CSV_NAME
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)      # not proc.poll(): it would reap the child's rusage
        if pid:
            break
        try:
            with open(f"/proc/{proc.pid}/status") as fh:
                rss = next(int(ln.split()[1]) / 1024 for ln in fh if ln.startswith("VmRSS:"))
            rows = max(0, sum(1 for _ in open(csv_path, "rb")) - 1) if csv_path.is_file() else 0
            samples.append((time.perf_counter() - t, rows, rss) +
                           ((_tree_pss_mib(proc.pid),) if engine == "ray" else ()))
        except (OSError, StopIteration):
            pass
        time.sleep(every_s)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t
    err = proc.stderr.read().decode()
    proc.stderr.close()
    rc = proc.returncode
    if rc != 0:
        raise SystemExit(f"bench_sweep: the {n}-point map exited {rc}: {err[-2000:]}")
    man = json.loads((out / sweep_files.MANIFEST_NAME).read_text())
    points = man["n_points"]
    # the running peak of the resident memory against the rows done: its growth per point over the second half of
    # the points (the first chunks fill the reference cache and the allocator's arenas); RSS itself swings by tens
    # of MiB as batches come and go, its peak is what a bigger map must stay under
    col = 3 if engine == "ray" else 2       # with Ray the tree's memory: the driver holds little of the map
    peak_half = max((sm[col] for sm in samples if sm[1] <= points // 2), default=None)
    peak_end = max((sm[col] for sm in samples if sm[1] < points), default=None)
    slope = ((peak_end - peak_half) / (points - points // 2)) if peak_half is not None and peak_end is not None \
        else None
    tree_peak = max((sm[3] for sm in samples), default=None) if engine == "ray" else None
    return {"points": points, "engine": engine, "wall_s": wall, "sweep_s": man["seconds"],
            "cpu_s": ru.ru_utime + ru.ru_stime, "tree_peak_pss_mib": tree_peak,
            # the memory a bigger map must stay under: the process's peak, with Ray its whole tree's sampled peak
            "peak_rss_mib": tree_peak if engine == "ray" else ru.ru_maxrss / 1024,
            "driver_peak_rss_mib": ru.ru_maxrss / 1024, "peak_rss_mib_after_points": man["peak_rss_mib_after_points"],
            "rss_mib_per_point_second_half": slope, "peak_rss_mib_half": peak_half,
            "peak_rss_mib_before_report": peak_end, "samples": samples, "loadavg_start": load0,
            "loadavg_end": os.getloadavg()[0], "throughput": man["throughput"], "counts": man["counts"]}


def _split_text(sp: dict | None) -> str:
    """The workers' thread-seconds split by the scheduler (sweep._cost.Throughput.time_split)."""
    if not sp:
        return ""
    return (f"; the workers' thread-seconds {sp['on_cpu'] * 100:.0f} % on a CPU, {sp['waiting'] * 100:.0f} % "
            f"runnable waiting for one (other work on the machine), {sp['asleep'] * 100:.0f} % asleep (GIL, "
            "waiting for work, writing)")


def _print_breakdown(b: dict) -> None:
    what = f"{b['physics']} physics" + (", --converge" if b["converge"] else "") + (
        ", with Drake" if "drake" in b["simulators"] else "")
    print(f"breakdown, {what}: {b['points']} full-length fig9 points on 1 thread, {b['s_per_point']:.3f} s a point"
          f" (wall {b['wall_s']:.2f} s); counts {b['counts']}")
    items = sorted(b["share"].items(), key=lambda kv: -kv[1])
    print("  " + ", ".join(f"{k} {v * 100:.1f} %" for k, v in items if abs(v) >= 0.0005))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--t-end", type=float, default=0.05, help="seconds simulated per point in the throughput runs")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--only-new", action="store_true", help="skip sections 1-3 (engines, memory)")
    ap.add_argument("--breakdown", action="store_true", help="section 4: where a point's time goes")
    ap.add_argument("--drake", action="store_true", help="sections 4 and 5 also with Drake as the second simulator")
    ap.add_argument("--maps", action="store_true", help="section 5: the maps against the floor")
    ap.add_argument("--maps-ray", action="store_true", help="section 5 also on a local Ray instance")
    ap.add_argument("--map-points", type=int, default=32)
    ap.add_argument("--drake-map-points", type=int, default=8,
                    help="points of section 5's real-physics map with Drake (--maps --drake)")
    ap.add_argument("--big-map", type=int, default=0, metavar="N",
                    help="section 6: a full-length N-point map (diffbot sweep), and a 100-point one for its memory")
    ap.add_argument("--big-map-engine", choices=("threads", "ray"), default="threads",
                    help="section 6 on this engine (ray: a local instance, the map's memory is its process tree's)")
    ap.add_argument("--drake-map-only", action="store_true",
                    help="section 5's map with Drake (and the same grid on MuJoCo alone) without the MuJoCo-only maps")
    a = ap.parse_args(argv)
    for opt, v, lo in (("--points", a.points, 1), ("--map-points", a.map_points, 1),
                       ("--drake-map-points", a.drake_map_points, 1), ("--big-map", a.big_map, 0)):
        if v < lo:
            ap.error(f"{opt} {v}: a whole number >= {lo} expected")
    if not (math.isfinite(a.t_end) and a.t_end > 0):
        ap.error(f"--t-end {a.t_end}: a finite number of seconds > 0 expected")
    if a.drake_map_only:
        a.maps = a.drake = True
    res: dict = {"cores": usable_cores(), "loadavg_1min_start": os.getloadavg()[0]}
    targets: dict[str, bool] = {}
    w = usable_cores()
    if not a.only_new:
        _engines_and_memory(a, res, targets)
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        tmp = Path(tmp)
        if a.breakdown:
            g = {"mu": [5.0, 6.0], "U_0": [9.0, 12.0]}
            res["breakdown"] = [breakdown("paper", g, workdir=tmp), breakdown("real", g, workdir=tmp),
                                breakdown("real", g, converge=True, workdir=tmp)]
            if a.drake:
                # Drake's point is some ten times MuJoCo's: two points, and MuJoCo alone on the same two
                g2 = {"mu": [5.0, 6.0]}
                alone = breakdown("real", g2, workdir=tmp)
                both = breakdown("real", g2, simulators=("mujoco", "drake"), workdir=tmp)
                res["breakdown"] += [alone, both]
                res["drake_point_cost_vs_mujoco_alone"] = both["s_per_point"] / alone["s_per_point"]
            for b in res["breakdown"]:
                if not a.json:
                    _print_breakdown(b)
            if a.drake and not a.json:
                print(f"a real-physics point with Drake as the second simulator costs "
                      f"{res['drake_point_cost_vs_mujoco_alone']:.2f} x the point on MuJoCo alone")
        if a.maps:
            n = a.map_points
            maps = res["maps"] = {}
            if not a.drake_map_only:
                with ThreadsEngine(w) as eng:
                    maps["mu_U0_threads"] = map_run(eng, map_grid("mu_U0", n), tmp)
                    maps["mu_U0_threads_unshared"] = map_run(eng, map_grid("mu_U0", n), tmp, share=False)
                    maps["Rz_lT_threads"] = map_run(eng, map_grid("Rz_lT", n), tmp)
                targets["mu_U0_threads_ge_0.8x_floor"] = maps["mu_U0_threads"]["ratio_to_floor"] >= 0.8
                targets["Rz_lT_threads_ge_0.6x_floor"] = maps["Rz_lT_threads"]["ratio_to_floor"] >= 0.6
            if a.maps_ray:
                with RayEngine(workers=w) as eng:
                    maps["mu_U0_ray"] = map_run(eng, map_grid("mu_U0", n), tmp)
                    maps["mu_U0_ray"]["ray_startup_s"] = eng.startup_s
            if a.maps_ray:
                targets["mu_U0_ray_ge_0.8x_floor"] = maps["mu_U0_ray"]["ratio_to_floor"] >= 0.8
            if a.drake:
                res["drake_map"] = dm = drake_maps(a.drake_map_points, tmp, w)
                # under load a process's wall seconds x workers overstate the cores it had: the target is judged
                # per CPU second where the CPU times are known (as the MuJoCo maps' two ratios, which agree there)
                r = dm["with_drake"]["cpu_ratio_to_floor"] or dm["with_drake"]["ratio_to_floor"]
                targets["real_drake_threads_ge_0.6x_floor_of_its_simulators"] = r >= 0.6
            if not a.json:
                for k, m in maps.items():
                    print(f"map {k}: {m['points']} full-length fig9 points in {m['seconds']:.2f} s "
                          f"({m['s_per_point']:.3f} s a point): {m['steps_per_s_per_core']:,.0f} steps/s/core on "
                          f"{m['workers']} worker(s) = {m['ratio_to_floor']:.2f} x the floor "
                          f"({m['floor_steps_per_s']:,.0f} steps/s per core on as many threads, measured in that map's run); per "
                          f"CPU second " + (f"{m['cpu_ratio_to_floor']:.2f} x" if m["cpu_ratio_to_floor"] else "n/a")
                          + _split_text(m.get("time_split")))
                if a.drake:
                    _print_drake_map(res["drake_map"])
        if a.big_map:
            small, big = big_map(100, tmp, engine=a.big_map_engine), big_map(a.big_map, tmp, engine=a.big_map_engine)
            res["big_map"] = {"small": small, "big": big}
            slope = big["rss_mib_per_point_second_half"]
            # extrapolated only where the running peak's growth per point over the second half is flat (< 10 KiB a
            # point, 98 MiB over 10,000 points), and then linearly with that growth
            flat = slope is not None and slope < 10 / 1024
            rss10k = big["peak_rss_mib"] + (max(slope, 0.0) * (10_000 - big["points"]) if flat else math.nan)
            res["big_map"]["rss_10000_extrapolated_mib"] = rss10k if flat else None
            if big["points"] <= 1000:
                targets[f"map_{big['points']}_points_le_300s"] = big["sweep_s"] <= 300.0
            if big["points"] >= 10_000:     # measured, not extrapolated
                targets[f"rss_{big['points']}_full_length_le_2x_100"] = \
                    big["peak_rss_mib"] <= 2.0 * small["peak_rss_mib"]
            elif flat:
                targets["rss_10000_full_length_le_2x_100"] = rss10k <= 2.0 * small["peak_rss_mib"]
            if not a.json:
                for m in (small, big):
                    tp = m["throughput"]
                    print(f"big map: {m['points']} full-length fig9 points (mu x U_0, diffbot sweep, "
                          f"{tp['workers']} {'Ray workers' if m['engine'] == 'ray' else 'threads'}): sweep {m['sweep_s']:.1f} s, process wall {m['wall_s']:.1f} s, "
                          f"CPU {m['cpu_s']:.1f} s; {tp['ratio_to_floor']:.2f} x the floor "
                          f"({tp['floor_steps_per_s']:,.0f} steps/s per core, this run), per CPU second "
                          + (f"{tp['cpu_ratio_to_floor']:.2f} x" if tp.get("cpu_ratio_to_floor") else "n/a")
                          + f"{_split_text(tp.get('time_split'))}; peak RSS "
                          f"{m['peak_rss_mib']:.0f} MiB" + (f" (the process tree's PSS; the driver's RSS "
                          f"{m['driver_peak_rss_mib']:.0f} MiB)" if m["engine"] == "ray" else "") + f"; load average {m['loadavg_start']:.1f} -> {m['loadavg_end']:.1f}")
                sl = "n/a" if slope is None else f"{slope * 1024:.2f} KiB"
                if big["points"] >= 10_000:
                    print(f"big map memory, measured: {big['points']} points peaked at {big['peak_rss_mib']:.0f} MiB = "
                          f"{big['peak_rss_mib'] / small['peak_rss_mib']:.2f} x the {small['points']}-point map's "
                          f"{small['peak_rss_mib']:.0f} MiB")
                print(f"big map memory: running peak RSS {big['peak_rss_mib_half']:.0f} MiB at half the points, "
                      f"{big['peak_rss_mib_before_report']:.0f} MiB before the report: {sl} a point over the second half; "
                      + (f"10,000 points extrapolated {rss10k:.0f} MiB = {rss10k / small['peak_rss_mib']:.2f} x the "
                         f"100-point map's {small['peak_rss_mib']:.0f} MiB" if flat else "not flat: not extrapolated"))
    res["targets_met"] = targets
    res["loadavg_1min_end"] = os.getloadavg()[0]
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"load average {res['loadavg_1min_start']:.2f} -> {res['loadavg_1min_end']:.2f}")
        print("targets met: " + ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in targets.items()))
    missed = [k for k, v in targets.items() if not v]
    if missed:
        print("bench_sweep: target missed: " + ", ".join(missed), file=sys.stderr)
        return 1
    return 0


def _engines_and_memory(a, res: dict, targets: dict) -> None:
    """Sections 1-3 (the engines side by side, memory against the sweep's size), printed unless --json."""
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
    res["chunk"] = sweep_driver.default_chunk(spec.n_points, w)
    res["ratio_ray_vs_threads"] = res["ray_points_per_s"] / res["threads_points_per_s"]
    res["ratio_threads_vs_1_thread"] = res["threads_points_per_s"] / res["threads1_points_per_s"]
    res["driver_s_per_chunk_csv"] = driver_chunk_cost(spec, res["chunk"])
    res["make_spec_s_per_point"] = spec_cost(a.points)
    targets["ray_ge_0.8x_threads"] = res["ratio_ray_vs_threads"] >= 0.8
    if not a.skip_memory:
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
            res["memory_small"] = peak_rss(100, 0.01, Path(tmp))
            res["memory_large"] = peak_rss(10_000, 0.01, Path(tmp))
        res["ratio_rss_10000_vs_100"] = res["memory_large"]["peak_rss_mib"] / res["memory_small"]["peak_rss_mib"]
        targets["rss_10000_le_2x_100"] = res["ratio_rss_10000_vs_100"] <= 2.0
    if a.json:
        return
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


if __name__ == "__main__":
    raise SystemExit(main())
