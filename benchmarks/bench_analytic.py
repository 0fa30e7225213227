"""Exact zero-order-hold solution vs scipy's solve_ivp, measured side by side.

    .venv/bin/python benchmarks/bench_analytic.py [--json]

Target: a 20 s scenario at 1 ms output in under 20 ms with the exact
path on this 2-core machine. The baseline is solve_ivp(RK45, rtol=1e-9) on the
same model, output grid and pose integration, measured in the same run; the
result is printed as a ratio so that it means the same on a faster machine.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

import analytic


def best_of(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def baseline(sc, p):
    ss = analytic.reduced_state_space(p)
    u = np.array([sc.u_L(0.0), sc.u_P(0.0)])
    t = np.arange(int(round(sc.t_end / 1e-3)) + 1) * 1e-3

    def rhs(_, s):
        x = s[:4]
        v, w = ss.C @ x
        return np.concatenate([ss.A @ x + ss.B @ u, [w, v * math.cos(s[4]), v * math.sin(s[4])]])

    s0 = np.array([0, 0, 0, 0, sc.alpha0, 0, 0], dtype=float)
    return solve_ivp(rhs, (0, sc.t_end), s0, method="RK45", rtol=1e-9, atol=1e-12, t_eval=t)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    out = {}
    for name in ("fig8", "fig9"):
        sc = analytic.get_scenario(name)
        p = sc.params()
        analytic.simulate_scenario(sc)  # warm-up (imports, caches)
        t_zoh = best_of(lambda: analytic.simulate_scenario(sc), args.repeat)
        t_ivp = best_of(lambda: baseline(sc, p), max(2, args.repeat // 3))
        ref = analytic.simulate_scenario(sc)
        b = baseline(sc, p)
        err = float(np.max(np.abs(b.y[5] - ref["x_B"]) + np.abs(b.y[6] - ref["y_B"])))
        out[name] = {"zoh_ms": 1e3 * t_zoh, "solve_ivp_rk45_ms": 1e3 * t_ivp, "speedup": t_ivp / t_zoh,
                     "rk45_position_error_m": err, "target_ms": 20.0, "meets_target": t_zoh < 0.020}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name, r in out.items():
            print(f"{name}: exact ZOH {r['zoh_ms']:.1f} ms (target < 20 ms: {'yes' if r['meets_target'] else 'NO'}), "
                  f"solve_ivp RK45 rtol 1e-9 {r['solve_ivp_rk45_ms']:.0f} ms -> ZOH is {r['speedup']:.1f}x faster; "
                  f"RK45's position error {r['rk45_position_error_m']:.1e} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
