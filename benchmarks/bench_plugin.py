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
* ``callback``: motor and drag as Python callbacks (diffbot_mj.motors).

Configurations are timed in alternating rounds and the best round counts (the
least disturbed by other load on this 2-core machine); ratios are of numbers
measured in the same run. Then ``mujoco.rollout`` runs ``--rollouts`` fig9
rollouts (20 s each) of the plugin model with 1 and with 2 threads, in
alternating rounds; the JSON also gives each run's CPU use (process CPU seconds
per wall second: ~2 when the 2-thread run had both cores, ~1 when another
process held one, which then explains a low speedup) and the load average.

Then the floor (``--floor``, on by default): what ANY motor model must at least
cost. The same robot, RK4, 1 ms, fig9, same contacts, its two wheel actuators
plain MuJoCo motors (gear 1, no dynamics, no activation) fed, step by step, the
wheel torques p_G K i recorded from a plugin run, and the chassis drag as
qfrc_applied recorded from the same run. Plugin and floor run the same number
of steps through ``mujoco.rollout`` (no Python in the loop), in interleaved
pairs (A/B/A/B); the reported ratio is the median of the per-pair ratios, so a
burst of load from other processes hits both halves of a pair alike.
``--callgrind`` cross-checks with instructions per step counted by valgrind
(inside mj_step only), which other load does not change.

Targets: plugin >= 0.95 x builtin, plugin >= 1.5 x callback, rollout 2 threads
>= 1.7 x 1 thread, plugin >= 0.95 x floor.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from analytic import PAPER, get_scenario
from diffbot_mj import robot, motors, native
from diffbot_mj.simulation import settle

SCENARIO = "fig9"
DT = 1e-3


def setup(kind: str, integrator: str):
    sc = get_scenario(SCENARIO)
    p = sc.params(PAPER)
    if kind.startswith("plugin"):
        bm = robot.build_model(p, DT, integrator, "plugin", plugin_drag=(kind == "plugin"))
        handler = None
    else:
        motor = "builtin" if kind.startswith("builtin") else "callback"
        bm = robot.build_model(p, DT, integrator, motor)
        handler = None
        if kind != "builtin":
            handler = motors.MotorHandler(bm.model, p, bm.ids, motor_dyn=(motor == "callback"))
    d = mujoco.MjData(bm.model)
    if handler is None:
        settle(bm, d, sc.alpha0, 0.05)
    else:
        with motors.motor_callbacks(bm.model, handler):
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
    with motors.motor_callbacks(m, handler):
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
    bm = robot.build_model(p, DT, "rk4", "plugin")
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


# --------------------------------------------------------------------------- the floor

def floor_model(p, dt: float = DT, integrator: str = "rk4"):
    """The plugin robot with its wheel actuators as plain motors (gear 1, no dynamics): a BuiltModel.

    Built as :func:`diffbot_mj.robot.build_model` (``motor="plugin"``) builds the plugin robot
    (same spec, outrigger decision, contact solref), then each wheel actuator
    becomes ``set_to_motor`` with gear 1 and no control range: its ctrl IS the
    wheel torque [N m].
    """
    ref = robot.build_model(p, dt, integrator, "callback")
    s = robot.build_spec(p, "callback", ref.outrigger)
    s.option.timestep = dt
    s.option.integrator = robot.INTEGRATORS[integrator]
    for g in s.geoms:
        if g.name.endswith("_collision") and g.name != "chassis_collision":
            g.solref = [ref.contact_timeconst, 1.0]
    for name in native.ACTUATORS:
        a = s.actuator(name)
        a.set_to_motor()
        a.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        a.ctrllimited = 0
        a.actdim = 0
    ref.model = s.compile()
    ref.motor = "floor"
    return ref


def same_robot(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    """What differs between two robots in everything but the actuators (empty: the same robot)."""
    diffs = []
    for f in ("nq", "nv", "nbody", "ngeom", "njnt"):
        if getattr(a, f) != getattr(b, f):
            diffs.append(f)
    for f in ("body_mass", "body_inertia", "body_pos", "dof_armature", "dof_damping", "geom_size", "geom_friction",
              "geom_solref", "geom_solimp", "jnt_type", "qpos0"):
        if not np.array_equal(getattr(a, f), getattr(b, f)):
            diffs.append(f)
    for f in ("timestep", "integrator", "cone", "solver", "iterations", "tolerance", "gravity"):
        if not np.array_equal(getattr(a.opt, f), getattr(b.opt, f)):
            diffs.append(f"opt.{f}")
    return diffs


def floor_models():
    """(plugin BuiltModel, floor BuiltModel) of fig9, RK4, 1 ms; checked to be the same robot."""
    p = get_scenario(SCENARIO).params(PAPER)
    bp = robot.build_model(p, DT, "rk4", "plugin")
    bf = floor_model(p)
    diffs = same_robot(bp.model, bf.model)
    if diffs:
        raise RuntimeError(f"the floor robot differs from the plugin robot in {diffs}")
    return bp, bf


def floor_setup(steps: int):
    """Plugin model + its recorded run, and the floor model fed from that record.

    Returns (plugin (model, data, s0, ctrl), floor (model, data, s0, control), info).
    """
    sc = get_scenario(SCENARIO)
    p = sc.params(PAPER)
    bp, bf = floor_models()
    bn = robot.build_model(p, DT, "rk4", "plugin", plugin_drag=False)   # the same plugin without drag: isolates the drag force
    mp, mn, mf = bp.model, bn.model, bf.model
    dp = mujoco.MjData(mp)
    settle(bp, dp, sc.alpha0, 0.05)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(mp, full))
    mujoco.mj_getState(mp, dp, s0, full)
    u = np.array([sc.u_L(0.0), sc.u_P(0.0)], float)
    ctrl = np.tile(u, (1, steps, 1))
    states = rollout.rollout(mp, mujoco.MjData(mp), s0[None], ctrl)[0][0]     # (steps, nstate) after each step
    start = np.vstack([s0, states[:-1]])                                       # state at the start of each step

    # per step, at its start: wheel torques p_G K i and the drag's generalized force
    dn = mujoco.MjData(mn)
    wheel_dofs = [mp.jnt_dofadr[mp.actuator_trnid[i, 0]] for i in range(2)]
    torque = np.empty((steps, 2))
    drag = np.empty((steps, mp.nv))
    for k in range(steps):
        mujoco.mj_setState(mp, dp, start[k], full)
        mujoco.mj_setState(mn, dn, start[k], full)
        mujoco.mj_forward(mp, dp)
        mujoco.mj_forward(mn, dn)
        torque[k] = dp.qfrc_actuator[wheel_dofs]
        drag[k] = dp.qfrc_passive - dn.qfrc_passive
    np.testing.assert_allclose(torque, p.p_G * p.K * start[:, _act_slice(mp)], rtol=1e-12, atol=1e-15)

    # the floor's state: the plugin's without the currents (the floor has no activation)
    df = mujoco.MjData(mf)
    mujoco.mj_setState(mp, dp, s0, full)
    df.time = dp.time
    df.qpos[:] = dp.qpos
    df.qvel[:] = dp.qvel
    df.qacc_warmstart[:] = dp.qacc_warmstart
    s0f = np.empty(mujoco.mj_stateSize(mf, full))
    mujoco.mj_getState(mf, df, s0f, full)
    cspec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    control = np.concatenate([torque, drag], axis=1)[None]                      # (1, steps, 2 + nv)
    fstates = rollout.rollout(mf, mujoco.MjData(mf), s0f[None], control, control_spec=cspec)[0][0]
    qpos_p = _qpos(mp, states)
    qpos_f = _qpos(mf, fstates)
    info = {
        "steps": steps,
        # the floor drives the same path: its torques are held over each step where the plugin's vary in RK4's stages
        "floor_path_deviation_m": float(np.max(np.linalg.norm(qpos_f[:, :2] - qpos_p[:, :2], axis=1))),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(qpos_p[:, :2], axis=0), axis=1))),
    }
    return (mp, mujoco.MjData(mp), s0, ctrl), (mf, mujoco.MjData(mf), s0f, control, cspec), info


def _act_slice(m):
    # FULLPHYSICS = time, qpos, qvel, act, ... in mjtState order
    off = 1 + m.nq + m.nv
    return slice(off, off + m.na)


def _qpos(m, states):
    return states[:, 1:1 + m.nq]


def bench_floor(steps: int, pairs: int) -> dict:
    """Plugin vs floor, ``pairs`` interleaved rollouts of ``steps`` steps each; median per-pair ratio."""
    (mp, dp, s0p, ctrl), (mf, df, s0f, control, cspec), info = floor_setup(steps)
    sp = np.empty((1, steps, s0p.size))
    sf = np.empty((1, steps, s0f.size))

    def run_plugin():
        t0 = time.perf_counter()
        rollout.rollout(mp, dp, s0p[None], ctrl, state=sp)
        return steps / (time.perf_counter() - t0)

    def run_floor():
        t0 = time.perf_counter()
        rollout.rollout(mf, df, s0f[None], control, control_spec=cspec, state=sf)
        return steps / (time.perf_counter() - t0)

    run_plugin(), run_floor()   # warm caches and the page tables of both
    plugin, floor, ratios = [], [], []
    for k in range(pairs):
        # alternate which goes first: A/B then B/A
        if k % 2 == 0:
            a, b = run_plugin(), run_floor()
        else:
            b, a = run_floor(), run_plugin()
        plugin.append(a)
        floor.append(b)
        ratios.append(a / b)
    return {
        **info,
        "pairs": pairs,
        "plugin_steps_per_s_median": statistics.median(plugin),
        "floor_steps_per_s_median": statistics.median(floor),
        "plugin_vs_floor_median": statistics.median(ratios),
        "plugin_vs_floor_min_max": [min(ratios), max(ratios)],
    }


CALLGRIND_RUN = r"""
import sys
import mujoco
import numpy as np
sys.path.insert(0, sys.argv[1])
import bench_plugin as b
from diffbot_mj import native
native.load()
kind, rec = sys.argv[2], np.load(sys.argv[3])
bp, bf = b.floor_models()
full = mujoco.mjtState.mjSTATE_FULLPHYSICS
steps = rec["control"].shape[0]
# compiling calls no mj_step: every counted instruction is one of the measured steps
if kind == "plugin":
    m = bp.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, rec["s0p"], full)
    d.ctrl[:] = rec["ctrl"]
    for k in range(steps):
        mujoco.mj_step(m, d)
else:
    m = bf.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, rec["s0f"], full)
    for k in range(steps):
        d.ctrl[:] = rec["control"][k, :2]
        d.qfrc_applied[:] = rec["control"][k, 2:]
        mujoco.mj_step(m, d)
"""


def callgrind_instructions(steps: int) -> dict:
    """Instructions per mj_step (inclusive, valgrind callgrind) for the plugin and the floor."""
    vg = shutil.which("valgrind")
    if vg is None:
        return {"skipped": "no valgrind on PATH"}
    out = {}
    (_, _, s0p, ctrl), (_, _, s0f, control, _), _ = floor_setup(steps)
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "record.npz"
        np.savez(rec, s0p=s0p, ctrl=ctrl[0, 0], s0f=s0f, control=control[0])
        for kind in ("plugin", "floor"):
            f = Path(tmp) / f"{kind}.out"
            r = subprocess.run([vg, "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=mj_step",
                                f"--callgrind-out-file={f}", sys.executable, "-c", CALLGRIND_RUN,
                                str(Path(__file__).resolve().parent), kind, str(rec)],
                               capture_output=True, text=True, cwd=tmp)
            if r.returncode != 0:
                raise RuntimeError(f"callgrind {kind} failed: {r.stderr[-2000:]}")
            total = None
            for line in f.read_text().splitlines():
                if line.startswith("totals:") or line.startswith("summary:"):
                    total = int(line.split()[1])
            out[f"{kind}_instructions_per_step"] = total / steps
    out["plugin_vs_floor_instructions"] = out["floor_instructions_per_step"] / out["plugin_instructions_per_step"]
    out["steps"] = steps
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
    ap.add_argument("--floor-steps", type=int, default=5000, help="steps per floor/plugin rollout (default %(default)s)")
    ap.add_argument("--floor-pairs", type=int, default=9, help="interleaved plugin/floor pairs (default %(default)s)")
    ap.add_argument("--no-floor", action="store_true", help="skip the floor comparison")
    ap.add_argument("--callgrind", type=int, default=0, metavar="STEPS",
                    help="also count instructions per step with valgrind over STEPS steps (slow; 0: no)")
    a = ap.parse_args(argv)
    native.load()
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
    if not a.no_floor:
        fl = bench_floor(a.floor_steps, a.floor_pairs)
        res["floor_steps_per_s"] = fl["floor_steps_per_s_median"]
        res["plugin_vs_floor"] = fl["plugin_vs_floor_median"]
        if a.callgrind:
            fl["callgrind"] = callgrind_instructions(a.callgrind)
        res["floor"] = fl
    res["targets_met"] = {
        "plugin_vs_builtin_ge_0.95": res["ratio_plugin_vs_builtin"] >= 0.95,
        "plugin_vs_callback_ge_1.5": res["ratio_plugin_vs_callback"] >= 1.5,
        "rollout_2_threads_ge_1.7": res["rollout_speedup_2_threads"] >= 1.7,
    }
    if "plugin_vs_floor" in res:
        res["targets_met"]["plugin_vs_floor_ge_0.95"] = res["plugin_vs_floor"] >= 0.95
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
    if "floor" in res:
        fl = res["floor"]
        print(f"floor (wheel torques as plain motors, drag as qfrc_applied, recorded from the plugin): "
              f"{fl['floor_steps_per_s_median']:.0f} steps/s, plugin {fl['plugin_steps_per_s_median']:.0f}; "
              f"plugin / floor median of {fl['pairs']} pairs {fl['plugin_vs_floor_median']:.3f} "
              f"[{fl['plugin_vs_floor_min_max'][0]:.3f}, {fl['plugin_vs_floor_min_max'][1]:.3f}] (target >= 0.95); "
              f"floor path within {fl['floor_path_deviation_m'] * 1e3:.3f} mm of the plugin's over "
              f"{fl['path_length_m']:.2f} m")
        if "callgrind" in fl:
            cg = fl["callgrind"]
            print(f"  callgrind: {cg.get('plugin_instructions_per_step', float('nan')):.0f} (plugin) vs "
                  f"{cg.get('floor_instructions_per_step', float('nan')):.0f} (floor) instructions per step: "
                  f"floor / plugin = {cg.get('plugin_vs_floor_instructions', float('nan')):.3f}")
    print(f"load average (1 min) before/after: {res['loadavg_1min_before_after'][0]:.2f} / "
          f"{res['loadavg_1min_before_after'][1]:.2f} (> ~0.5 before: other processes compete for the 2 cores)")
    return res


if __name__ == "__main__":
    main()
