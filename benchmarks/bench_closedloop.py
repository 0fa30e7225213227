"""The designed controller in the loop on MuJoCo against the open-loop run, side by side.

    .venv/bin/python benchmarks/bench_closedloop.py [--json] [--seconds 10] [--rounds 5]

Both on the same robot (native plugin, RK4, dt = 1 ms, the recording sensors, settled),
``--seconds`` simulated seconds of the square's first side (the closed loop at T_s = 10 ms:
one ``mujoco.rollout`` call of 10 steps per sample, the controller in Python in between, the
recording filled from the buffers every 2000 steps) and an open-loop run of the same length
(``diffbot_mj.simulate_scenario``: chunked rollouts of 2000 steps, the same recording) with
the constant duty the closed loop settles at. Rounds alternate, the best round of each counts
(the least disturbed by other load); the ratio is of numbers measured in the same run.

Target: closed loop <= 1.3 x the open-loop step time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)

    import analytic
    from analytic.inputs import Constant
    from analytic.scenarios import CLOSED_LOOP_SCENARIOS, Scenario

    from diffbot_mj.closedloop import simulate_closed_loop
    from diffbot_mj.simulation import simulate_scenario

    sc = CLOSED_LOOP_SCENARIOS["square"]
    ol = Scenario("open", Constant(0.59), Constant(0.59), a.seconds, alpha0=0.0)
    n = int(round(a.seconds / 1e-3))
    best = {"closed_loop": float("inf"), "open_loop": float("inf")}
    for _ in range(a.rounds):
        t0 = time.perf_counter()
        simulate_closed_loop(sc, analytic.PAPER, t_end=a.seconds)
        best["closed_loop"] = min(best["closed_loop"], time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate_scenario(ol, analytic.PAPER)
        best["open_loop"] = min(best["open_loop"], time.perf_counter() - t0)
    per = {k: v / n * 1e6 for k, v in best.items()}
    ratio = best["closed_loop"] / best["open_loop"]
    out = {"steps": n, "us_per_step": per, "ratio": ratio, "target": 1.3, "ok": ratio <= 1.3}
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{n} steps: closed loop {per['closed_loop']:.1f} us/step, open loop {per['open_loop']:.1f} us/step, "
              f"ratio {ratio:.3f} (target <= 1.3: {'ok' if out['ok'] else 'MISSED'})")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
