"""run-all end to end, each phase as a ratio to a fixed MuJoCo workload measured in the same run.

    .venv/bin/python benchmarks/bench_run_all.py [--json] [--fast] [--repeat N]

The workload unit W is one 20 s fig9 run of the plugin robot (RK4, 1 ms: 20,000
steps) through ``mujoco.rollout``, no recording, the median of ``--repeat`` runs
timed right before and after the main job. A phase of ``k W`` costs k such runs,
on this machine or any other; that is the figure to compare across machines.
The targets are stated for this 2-core machine (30 s for today's outputs,
40 s with the videos and the limits section) and converted to W with the W
measured here.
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
from diffbot_mj.runner import scenario_controls, settle
from diffbot_mj.run_all import run_all

TARGET_S = 40.0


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
        size = sum(os.path.getsize(os.path.join(r, f)) for r, _, fs in os.walk(d) for f in fs)
    w_after = workload_seconds(args.repeat)
    w = statistics.median([w_before, w_after])
    res = {"workload_s": w, "workload_before_s": w_before, "workload_after_s": w_after,
           "total_s": total, "total_W": total / w, "target_s": TARGET_S, "target_W": TARGET_S / w,
           "total_over_target": total / TARGET_S, "phases_s": phases,
           "phases_W": {k: v / w for k, v in phases.items()}, "output_bytes": size, "exit_status": rc}
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"workload W (fig9 20 s, plugin, RK4, rollout): {w * 1e3:.0f} ms (before {w_before * 1e3:.0f}, "
              f"after {w_after * 1e3:.0f})")
        print(f"run-all{' --fast' if args.fast else ''}: {total:.1f} s = {total / w:.1f} W "
              f"({total / TARGET_S:.2f} x the {TARGET_S:g} s target = {TARGET_S / w:.1f} W here); exit {rc}; "
              f"output {size / 1e6:.1f} MB")
        print("  " + ", ".join(f"{k} {v:.1f} s = {v / w:.1f} W" for k, v in phases.items() if k != "total"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
