"""run-all end to end, each phase as a ratio to a fixed MuJoCo workload measured in the same run.

    .venv/bin/python benchmarks/bench_run_all.py [--json] [--fast] [--repeat N]

The workload unit W is one 20 s fig9 run of the plugin robot (RK4, 1 ms: 20,000
steps) through ``mujoco.rollout``, no recording, the median of ``--repeat`` runs
timed right before and after the main job. A phase of ``k W`` costs k such runs,
on this machine or any other; that is the figure to compare across machines.
The targets are stated for this 2-core machine (30 s for today's outputs,
40 s with the videos and the limits section) and converted to W with the W
measured here.

The full-length run also checks the main job's output budget: every file it
writes together at most OUTPUT_BUDGET_MB, and every file with the mode of any
file (0666 less the umask); exit 1 if either is missed (named). tests/test_run_all.py
checks the same of the --fast run against its own budget.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import diffbot_mj  # noqa: F401  (chooses MuJoCo's OpenGL backend, OSMesa without a display, before mujoco loads)
import mujoco
import numpy as np
from mujoco import rollout

import analytic
from diffbot_mj import build_model
from diffbot_mj.simulation import scenario_controls, settle
from diffbot_mj.mainjob import run_all

TARGET_S = 40.0
#: The main job's output budget, in MB of 10^6 bytes. Measured (full `diffbot run-all`, default parameters):
#: 34.9 MB = MCAP 16.4 (fig10 11.6, fig9 2.8, fig8 2.0), CSV 13.7, PNG 2.1, SVG 1.5, MP4 1.0, the rest 0.14;
#: 73.4 MB before the lean outputs (MCAP 41.8 with one topic per numeric group, CSV 26.8 with the reference CSVs).
OUTPUT_BUDGET_MB = 40.0


def workload_seconds(repeat: int) -> float:
    """Median wall time of the fixed MuJoCo workload [s]."""
    sc = analytic.get_scenario("fig9")
    p = sc.params(analytic.PAPER)
    bm = build_model(p, dt=1e-3, integrator="rk4", motor="plugin")
    d = mujoco.MjData(bm.model)
    settle(bm, d, sc.alpha0, 0.5)
    s0 = np.empty(mujoco.mj_stateSize(bm.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(bm.model, d, s0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    U, _ = scenario_controls(sc, 20000, 1e-3)
    ctrl = np.zeros((1, 20000, bm.model.nu))
    ctrl[0, :, bm.ids["act_L"]], ctrl[0, :, bm.ids["act_P"]] = U[:20000, 0], U[:20000, 1]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        rollout.rollout(bm.model, d, s0[None], ctrl)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    w_before = workload_seconds(args.repeat)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with open(os.devnull, "w") as null:
            old, sys.stdout = sys.stdout, null
            try:
                rc = run_all(d, fast=args.fast)
            finally:
                sys.stdout = old
        total = time.perf_counter() - t0
        phases = json.load(open(os.path.join(d, "summary.json")))["timings_s"]
        files = [os.path.join(r, f) for r, _, fs in os.walk(d) for f in fs]
        size = sum(os.path.getsize(f) for f in files)
        by_type: dict[str, float] = {}
        for f in files:
            ext = os.path.splitext(f)[1]
            by_type[ext] = by_type.get(ext, 0.0) + os.path.getsize(f) / 1e6
        umask = os.umask(0)
        os.umask(umask)
        wrong_mode = sorted(os.path.relpath(f, d) for f in files if os.stat(f).st_mode & 0o777 != 0o666 & ~umask)
    w_after = workload_seconds(args.repeat)
    w = statistics.median([w_before, w_after])
    res = {"workload_s": w, "workload_before_s": w_before, "workload_after_s": w_after,
           "total_s": total, "total_W": total / w, "target_s": TARGET_S, "target_W": TARGET_S / w,
           "total_over_target": total / TARGET_S, "phases_s": phases,
           "phases_W": {k: v / w for k, v in phases.items()}, "output_bytes": size, "exit_status": rc,
           "output_MB_by_type": dict(sorted(by_type.items(), key=lambda kv: -kv[1])),
           "output_budget_MB": OUTPUT_BUDGET_MB, "output_over_budget": size / 1e6 / OUTPUT_BUDGET_MB,
           "files_with_another_mode": wrong_mode}
    missed = []
    if not args.fast and size > OUTPUT_BUDGET_MB * 1e6:
        missed.append(f"output {size / 1e6:.1f} MB > the {OUTPUT_BUDGET_MB:g} MB budget")
    if wrong_mode:
        missed.append(f"files without mode {oct(0o666 & ~umask)}: {wrong_mode[:10]}")
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"workload W (fig9 20 s, plugin, RK4, rollout): {w * 1e3:.0f} ms (before {w_before * 1e3:.0f}, "
              f"after {w_after * 1e3:.0f})")
        print(f"run-all{' --fast' if args.fast else ''}: {total:.1f} s = {total / w:.1f} W "
              f"({total / TARGET_S:.2f} x the {TARGET_S:g} s target = {TARGET_S / w:.1f} W here); exit {rc}; "
              f"output {size / 1e6:.1f} MB")
        print("  " + ", ".join(f"{k} {v:.1f} s = {v / w:.1f} W" for k, v in phases.items() if k != "total"))
        print(f"output {size / 1e6:.1f} MB = {size / 1e6 / OUTPUT_BUDGET_MB:.2f} x the {OUTPUT_BUDGET_MB:g} MB budget"
              f"{' (full length only)' if args.fast else ''}: "
              + ", ".join(f"{k or '(none)'} {v:.2f}" for k, v in res["output_MB_by_type"].items()))
        for m in missed:
            print(f"MISSED: {m}")
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
