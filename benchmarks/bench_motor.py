"""Steps per second: the callback DC motor (Python mjcb_act_dyn + mjcb_passive)
vs MuJoCo's builtin dcmotor, under RK4 and implicitfast, measured side by side.

The robot drives the fig9 input (u = (0, 1)) on the floor, bare mj_step (no
recording). Each configuration is timed in alternating rounds; the best round
counts (least disturbed). The builtin runs with the same chassis-drag
callback (mjcb_passive), so the ratio isolates the motor.

    .venv/bin/python benchmarks/bench_motor.py [--steps 5000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import mujoco

from analytic import PAPER, get_scenario
from diffbot_mj import MotorHandler, build_model, motor_callbacks
from diffbot_mj.simulation import settle


def setup(integrator: str, motor: str):
    p = get_scenario("fig9").params(PAPER)
    bm = build_model(p, dt=1e-3, integrator=integrator, motor=motor)
    d = mujoco.MjData(bm.model)
    return p, bm, d


def time_steps(p, bm, d, motor: str, steps: int) -> float:
    m = bm.model
    with motor_callbacks(m, MotorHandler(m, p, bm.ids, motor_dyn=(motor == "callback"))):
        settle(bm, d, get_scenario("fig9").alpha0, 0.05)
        d.ctrl[:] = [0.0, 1.0 if motor == "callback" else p.U_0]
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return steps / (time.perf_counter() - t0)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    configs = [(i, mo) for i in ("rk4", "implicitfast") for mo in ("callback", "builtin")]
    built = {c: setup(*c) for c in configs}
    best = {c: 0.0 for c in configs}
    for _ in range(a.rounds):
        for c in configs:
            p, bm, d = built[c]
            best[c] = max(best[c], time_steps(p, bm, d, c[1], a.steps))
    print(f"mujoco {mujoco.__version__}, {a.steps} steps x {a.rounds} rounds, dt = 1 ms, fig9 inputs")
    print(f"{'integrator':<14}{'callback [steps/s]':>20}{'builtin [steps/s]':>20}{'builtin/callback':>18}")
    out = {}
    for i in ("rk4", "implicitfast"):
        cb, bi = best[(i, "callback")], best[(i, "builtin")]
        out[i] = {"callback": cb, "builtin": bi, "ratio": bi / cb}
        print(f"{i:<14}{cb:>20.0f}{bi:>20.0f}{bi / cb:>18.2f}")
    r = best[("rk4", "callback")] / best[("implicitfast", "callback")]
    print(f"rk4/implicitfast (callback): {r:.2f}")
    return out


if __name__ == "__main__":
    main()
