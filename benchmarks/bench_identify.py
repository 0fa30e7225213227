"""How long ``diffbot identify`` takes on the 80 s fig10 log, as multiples of one forward simulation.

    .venv/bin/python benchmarks/bench_identify.py [--json] [--rate 200]

Fits R, L, K, R_z, k_v, k_omega from the paper's values to fig10 run with
R x1.2, L x0.8, R_z = 0.35, k_v x1.5, k_omega x0.7, sampled at ``--rate`` Hz
(200: the MCAP log's rate):

* ``paper`` model on the paper model's own log (exact ZOH): target < 10 s;
* ``rigid`` model on the MuJoCo robot's log (plugin motor, RK4, 1 ms): target < 60 s.

The baseline, measured in the same run, is one forward simulation of the same
model over the same log (the fit's unit of work, ``analytic.fitmodels``), and
``analytic.simulate`` of the scenario; the fit is printed as a ratio to them, so
the numbers mean the same on a faster machine. Exit 0 if both targets are met,
1 if one is missed (named).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import analytic
from analytic import fitmodels, identify
from bench_analytic import best_of    # benchmarks/ is this script's sys.path[0]

FREE = ["R", "L", "K", "R_z", "k_v", "k_omega"]
TARGET_S = {"paper": 10.0, "rigid": 60.0}


def decimate(tr, rate: float) -> identify.LogData:
    log = identify.LogData.from_trajectory(tr)
    step = int(round(1.0 / (rate * log.dt)))
    if step < 1 or abs(step * log.dt * rate - 1.0) > 1e-9:
        raise SystemExit(f"--rate {rate!r} Hz: must divide the 1000 Hz simulation rate (e.g. 100, 200, 1000)")
    k = slice(None, None, step)
    return identify.LogData(log.t[k], log.u[k], log.y[k])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rate", type=float, default=200.0, help="log sample rate [Hz], a divisor of 1000")
    args = ap.parse_args()
    sc = analytic.get_scenario("fig10")
    base = sc.params()
    truth = base.replace(R=base.R * 1.2, L=base.L * 0.8, R_z=0.35, k_v=base.k_v * 1.5, k_omega=base.k_omega * 0.7)
    logs = {"paper": decimate(analytic.simulate_scenario(sc, truth, model="paper"), args.rate)}
    import diffbot_mj

    t0 = time.perf_counter()
    logs["rigid"] = decimate(diffbot_mj.simulate_scenario(sc, truth), args.rate)
    t_mujoco = time.perf_counter() - t0

    out: dict = {"rate_hz": args.rate, "samples": int(logs["paper"].t.size), "free": FREE,
                 "mujoco_simulation_s": t_mujoco}
    failed = []
    for model in ("paper", "rigid"):
        log = logs[model]
        t_sim = best_of(lambda: fitmodels.signals(model, [base], log.dt, log.u), 3)
        t_sim_batch = best_of(lambda: fitmodels.signals(model, [base] * (len(FREE) + 1), log.dt, log.u), 2)
        t_simulate = best_of(lambda: analytic.simulate_scenario(sc, base, model=model, dt=log.dt), 1)
        t0 = time.perf_counter()
        res = identify.fit(log, base, FREE, model)
        t_fit = time.perf_counter() - t0
        err = {n: abs(res.estimates[n] / getattr(truth, n) - 1) for n in FREE}
        ok = t_fit < TARGET_S[model]
        if not ok:
            failed.append(f"{model}: fit took {t_fit:.1f} s, target < {TARGET_S[model]:g} s")
        out[model] = {
            "fit_s": t_fit, "target_s": TARGET_S[model], "meets_target": ok,
            "one_simulation_s": t_sim, "batch_of_7_simulations_s": t_sim_batch,
            "analytic_simulate_s": t_simulate, "fit_over_one_simulation": t_fit / t_sim,
            "fit_over_analytic_simulate": t_fit / t_simulate, "model_evaluations": res.nfev,
            "reweights": res.reweights, "status": res.status, "max_relative_error": max(err.values()),
            "relative_error": err,
        }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"fig10, 80 s at {args.rate:g} Hz ({out['samples']} samples), free {', '.join(FREE)}; "
              f"MuJoCo log made in {t_mujoco:.1f} s")
        for model in ("paper", "rigid"):
            r = out[model]
            print(f"{model:5s}: fit {r['fit_s']:.2f} s (target < {r['target_s']:g} s: "
                  f"{'yes' if r['meets_target'] else 'NO'}) = {r['fit_over_one_simulation']:.0f} x one forward "
                  f"simulation ({r['one_simulation_s'] * 1e3:.0f} ms; a batch of 7: "
                  f"{r['batch_of_7_simulations_s'] * 1e3:.0f} ms) = {r['fit_over_analytic_simulate']:.1f} x "
                  f"analytic.simulate ({r['analytic_simulate_s']:.2f} s); {r['model_evaluations']} model "
                  f"evaluations, {r['reweights']} weightings, status {r['status']}, worst relative error "
                  f"{r['max_relative_error']:.1e}")
    for f in failed:
        print(f"FAIL: {f}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
