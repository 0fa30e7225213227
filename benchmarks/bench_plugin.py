"""The native diffbot.dcmotor plugin vs MuJoCo's builtin dcmotor and the Python callbacks, side by side.

    .venv/bin/python benchmarks/bench_plugin.py [--json] [--steps 5000] [--rounds 5] [--rollouts 64]

All on the fig9 scenario (u_L = 0, u_P = 1, its Params, heading alpha0), the
robot settled on the floor, RK4, dt = 1 ms, bare mj_step (no recording):

* ``plugin``: both motors + chassis drag in the plugin (no Python in the step);
* ``plugin_motor_only``: the plugin without its drag (apples to apples with ``builtin``);
* ``builtin``: MuJoCo's own DC motor (mjDYN/mjGAIN/mjBIAS_DCMOTOR; no R_z
  coupling), no callback at all: the plain native baseline;
* ``builtin_drag_callback``: the builtin motor with the chassis drag as the
  Python mjcb_passive (how the runner drives ``--motor builtin``);
* ``callback``: motor and drag as Python callbacks (diffbot_mj._motor).

Configurations are timed in alternating rounds and the best round counts (the
least disturbed by other load on this 2-core machine); ratios are of numbers
measured in the same run. Then ``mujoco.rollout`` runs ``--rollouts`` fig9
rollouts (20 s each) of the plugin model with 1 and with 2 threads, in
alternating rounds; the JSON also gives each run's CPU use (process CPU seconds
per wall second: ~2 when the 2-thread run had both cores, ~1 when another
process held one, which then explains a low speedup) and the load average.

Targets (issue 4): plugin >= 0.95 x builtin, plugin >= 1.5 x callback, rollout
2 threads >= 1.7 x 1 thread.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from analytic import PAPER, get_scenario
from diffbot_mj import _model, _motor, _plugin
from diffbot_mj._runner import settle

SCENARIO = "fig9"
DT = 1e-3


def setup(kind: str, integrator: str):
    sc = get_scenario(SCENARIO)
    p = sc.params(PAPER)
    if kind.startswith("plugin"):
        bm = _plugin.build_model(p, DT, integrator, drag=(kind == "plugin"))
        handler = None
    else:
        motor = "builtin" if kind.startswith("builtin") else "callback"
        bm = _model.build_model(p, DT, integrator, motor)
        handler = None
        if kind != "builtin":
            handler = _motor.MotorHandler(bm.model, p, bm.ids, motor_dyn=(motor == "callback"))
    d = mujoco.MjData(bm.model)
    if handler is None:
        settle(bm, d, sc.alpha0, 0.05)
    else:
        with _motor.motor_callbacks(bm.model, handler):
            settle(bm, d, sc.alpha0, 0.05)
    u = np.array([sc.u_L(0.0), sc.u_P(0.0)], float)
    # the builtin dcmotor's control is the terminal voltage u U_0
    d.ctrl[:] = u * p.U_0 if kind.startswith("builtin") else u
    return bm, d, handler


def time_steps(bm, d, handler, steps: int) -> float:
    m = bm.model

    def run():
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return steps / (time.perf_counter() - t0)

    if handler is None:
        return run()
    with _motor.motor_callbacks(m, handler):
        return run()


def bench_steps(integrator: str, steps: int, rounds: int) -> dict[str, float]:
    kinds = ("plugin", "plugin_motor_only", "builtin", "builtin_drag_callback", "callback")
    built = {k: setup(k, integrator) for k in kinds}
    best = dict.fromkeys(kinds, 0.0)
    for _ in range(rounds):
        for k in kinds:
            best[k] = max(best[k], time_steps(*built[k], steps))
    return best


def bench_rollout(nroll: int, seconds: float, rounds: int) -> dict[str, float]:
    sc = get_scenario(SCENARIO)
    p = sc.params(PAPER)
    bm = _plugin.build_model(p, DT, "rk4")
    m = bm.model
    d = mujoco.MjData(m)
    settle(bm, d, sc.alpha0, 0.05)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    nstep = int(round(seconds / DT))
    init = np.tile(s0, (nroll, 1))
    ctrl = np.tile(np.array([sc.u_L(0.0), sc.u_P(0.0)], float), (nroll, nstep, 1))
    state = np.empty((nroll, nstep, s0.size))
    out = {}
    final = {}
    best = {1: float("inf"), 2: float("inf")}
    util = {1: 0.0, 2: 0.0}
    pools = {n: rollout.Rollout(nthread=n) for n in (1, 2)}
    datas = {n: [mujoco.MjData(m) for _ in range(n)] for n in (1, 2)}
    try:
        for _ in range(rounds):          # alternate 1 and 2 threads: both see the same background load
            for n in (1, 2):
                c0, t0 = time.process_time(), time.perf_counter()
                pools[n].rollout(m, datas[n], init, ctrl, state=state)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                if wall < best[n]:
                    best[n], util[n] = wall, cpu / wall
                final[n] = state[:, -1].copy()
    finally:
        for r in pools.values():
            r.close()
    out["identical_final_states"] = bool(np.array_equal(final[1], final[2]))
    for n in (1, 2):
        out[f"seconds_{n}_thread"] = best[n]
        # CPU seconds per wall second of that run: ~n if the process had n cores to itself
        out[f"cpu_utilization_{n}_thread"] = util[n]
    out["speedup_2_threads"] = out["seconds_1_thread"] / out["seconds_2_thread"]
    out["rollouts"] = nroll
    out["steps_per_rollout"] = nstep
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--steps", type=int, default=5000, help="steps per timed round (default %(default)s)")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds, best counts (default %(default)s)")
    ap.add_argument("--rollouts", type=int, default=64, help="rollouts for the thread benchmark (default %(default)s)")
    ap.add_argument("--rollout-seconds", type=float, default=20.0, help="length of each rollout (default fig9's 20 s)")
    ap.add_argument("--rollout-rounds", type=int, default=2, help="alternating 1/2-thread rounds, best counts")
    ap.add_argument("--implicitfast", action="store_true", help="also time implicitfast")
    ap.add_argument("--no-steps", action="store_true", help="skip the steps/s part (rollout only)")
    a = ap.parse_args(argv)
    _plugin.load()
    load_before = os.getloadavg()[0]
    rk4 = bench_steps("rk4", a.steps, a.rounds) if not a.no_steps else dict.fromkeys(
        ("plugin", "plugin_motor_only", "builtin", "builtin_drag_callback", "callback"), float("nan"))
    res = {
        "mujoco": mujoco.mj_versionString(),
        "cpus": os.cpu_count(),
        "scenario": SCENARIO, "integrator": "rk4", "dt": DT,
        "plugin_steps_per_s": rk4["plugin"],
        "plugin_motor_only_steps_per_s": rk4["plugin_motor_only"],
        "builtin_steps_per_s": rk4["builtin"],
        "builtin_drag_callback_steps_per_s": rk4["builtin_drag_callback"],
        "callback_steps_per_s": rk4["callback"],
        "ratio_plugin_vs_builtin": rk4["plugin"] / rk4["builtin"],
        "ratio_plugin_motor_only_vs_builtin": rk4["plugin_motor_only"] / rk4["builtin"],
        "ratio_plugin_vs_builtin_drag_callback": rk4["plugin"] / rk4["builtin_drag_callback"],
        "ratio_plugin_vs_callback": rk4["plugin"] / rk4["callback"],
    }
    if a.implicitfast:
        imp = bench_steps("implicitfast", a.steps, a.rounds)
        res["implicitfast"] = {k: v for k, v in imp.items()}
        res["implicitfast"]["ratio_plugin_vs_builtin"] = imp["plugin"] / imp["builtin"]
        res["implicitfast"]["ratio_plugin_vs_callback"] = imp["plugin"] / imp["callback"]
    ro = bench_rollout(a.rollouts, a.rollout_seconds, a.rollout_rounds)
    res["rollout_speedup_2_threads"] = ro["speedup_2_threads"]
    # other processes on this 2-core machine distort the thread scaling most: say how busy it was
    res["loadavg_1min_before_after"] = [load_before, os.getloadavg()[0]]
    res["rollout"] = ro
    res["targets_met"] = {
        "plugin_vs_builtin_ge_0.95": res["ratio_plugin_vs_builtin"] >= 0.95,
        "plugin_vs_callback_ge_1.5": res["ratio_plugin_vs_callback"] >= 1.5,
        "rollout_2_threads_ge_1.7": res["rollout_speedup_2_threads"] >= 1.7,
    }
    if a.json:
        print(json.dumps(res))
        return res
    print(f"mujoco {res['mujoco']}, {res['cpus']} CPUs, {SCENARIO}, RK4, dt = 1 ms, "
          f"best of {a.rounds} x {a.steps} steps")
    for k, label in (("plugin", "plugin (motor + drag native)"), ("plugin_motor_only", "plugin, motor only"),
                     ("builtin", "builtin dcmotor, no callback"),
                     ("builtin_drag_callback", "builtin dcmotor + Python drag"),
                     ("callback", "Python callback motor + drag")):
        print(f"  {label:<34}{rk4[k]:>10.0f} steps/s")
    print(f"  plugin / builtin               {res['ratio_plugin_vs_builtin']:.3f}   (target >= 0.95)")
    print(f"  plugin motor only / builtin    {res['ratio_plugin_motor_only_vs_builtin']:.3f}")
    print(f"  plugin / builtin + Python drag {res['ratio_plugin_vs_builtin_drag_callback']:.3f}")
    print(f"  plugin / callback              {res['ratio_plugin_vs_callback']:.3f}   (target >= 1.5)")
    print(f"rollout: {ro['rollouts']} x {ro['steps_per_rollout']} steps: 1 thread {ro['seconds_1_thread']:.2f} s, "
          f"2 threads {ro['seconds_2_thread']:.2f} s, speedup {ro['speedup_2_threads']:.2f} (target >= 1.7), "
          f"identical results: {ro['identical_final_states']}; CPU use 1 thread {ro['cpu_utilization_1_thread']:.2f}, "
          f"2 threads {ro['cpu_utilization_2_thread']:.2f} cores")
    print(f"load average (1 min) before/after: {res['loadavg_1min_before_after'][0]:.2f} / "
          f"{res['loadavg_1min_before_after'][1]:.2f} (> ~0.5 before: other processes compete for the 2 cores)")
    return res


if __name__ == "__main__":
    main()
