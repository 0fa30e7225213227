"""How long ``diffbot identify`` takes on the 80 s fig10 log, as multiples of one forward simulation.

    .venv/bin/python benchmarks/bench_identify.py [--json] [--rate 200] [--uncertainty] [--models paper,rigid]

Fits R, L, K, R_z, k_v, k_omega from the paper's values to fig10 run with
R x1.2, L x0.8, R_z = 0.35, k_v x1.5, k_omega x0.7, sampled at ``--rate`` Hz
(200: the MCAP log's rate):

* ``paper`` model on the paper model's own log (exact ZOH): target < 10 s;
* ``rigid`` model on the MuJoCo robot's log (plugin motor, RK4, 1 ms): target < 60 s.

The baseline, measured in the same run, is one forward simulation of the same
model over the same log (the fit's unit of work, ``analytic.fitmodels``), and
``analytic.simulate`` of the scenario; the fit is printed as a ratio to them, so
the numbers mean the same on a faster machine. The targets are judged on CPU seconds (a shared
machine's wall time measures the other processes too); both are printed. Exit 0 if both targets
are met, 1 if one is missed (named).

``--uncertainty``: also the whole uncertainty report of ``diffbot identify --bootstrap 100``
(``analytic.uncertainty``: 11-point profiles of the five parameters R, L, K, R_z, k_omega and 100
moving-block bootstrap refits, on ``--workers`` processes) of a fit of those five to the same log
with 1 % white noise (seed 0): targets 2 min (paper) and 10 min (rigid). Printed with the CPU
seconds of this process and its workers (on a busy machine the wall time measures the others too).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

# one BLAS thread per process (as the coverage benchmark and analytic.uncertainty's workers): set before numpy
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import analytic
from analytic import fitmodels, identify
from bench_analytic import best_of    # benchmarks/ is this script's sys.path[0]

FREE = ["R", "L", "K", "R_z", "k_v", "k_omega"]
TARGET_S = {"paper": 10.0, "rigid": 60.0}
UNC_FREE = ["R", "L", "K", "R_z", "k_omega"]
UNC_TARGET_S = {"paper": 120.0, "rigid": 600.0}


def cpu_s() -> float:
    """CPU seconds of this process and its finished children (user + system)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def decimate(tr, rate: float) -> identify.LogData:
    log = identify.LogData.from_trajectory(tr)
    step = int(round(1.0 / (rate * log.dt)))
    if step < 1 or abs(step * log.dt * rate - 1.0) > 1e-9:
        raise SystemExit(f"--rate {rate!r} Hz: must divide the 1000 Hz simulation rate (e.g. 100, 200, 1000)")
    k = slice(None, None, step)
    return identify.LogData(log.t[k], log.u[k], log.y[k])


def time_uncertainty(log: identify.LogData, truth, model: str, workers: int) -> dict:
    """Fit the five of UNC_FREE to ``log`` plus 1 % white noise, then the whole uncertainty report; its times."""
    from analytic import uncertainty

    rng = np.random.default_rng(0)
    y = log.y + 0.01 * np.max(np.abs(log.y), axis=0) * rng.standard_normal(log.y.shape)
    noisy = identify.LogData(log.t, log.u, y)
    start = truth.replace(**{n: 0.9 * getattr(truth, n) for n in UNC_FREE})
    t0, c0 = time.perf_counter(), cpu_s()
    res = identify.fit(noisy, start, UNC_FREE, model)
    t1, c1 = time.perf_counter(), cpu_s()
    unc = uncertainty.uncertainty(noisy, res, workers=workers)
    return {"status": res.status, "fit_s": t1 - t0, "fit_cpu_s": c1 - c0, "wall_s": time.perf_counter() - t0,
            "cpu_s": cpu_s() - c0, "refits": unc.refits, "block": unc.block, "disagree": unc.disagree,
            "report_wall_s": time.perf_counter() - t1}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--rate", type=float, default=200.0, help="log sample rate [Hz], a divisor of 1000")
    ap.add_argument("--uncertainty", action="store_true", help="also time the whole uncertainty report")
    ap.add_argument("--workers", type=int, default=2, help="processes of the uncertainty report")
    ap.add_argument("--models", default="paper,rigid", help="comma-separated subset of paper, rigid")
    args = ap.parse_args()
    models = tuple(m.strip() for m in args.models.split(","))
    if not models or any(m not in TARGET_S for m in models) or len(set(models)) != len(models):
        ap.error(f"--models {args.models!r}: a comma-separated subset of paper, rigid, each once")
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: must be >= 1")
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
    for model in models:
        log = logs[model]
        t_sim = best_of(lambda: fitmodels.signals(model, [base], log.dt, log.u), 3)
        t_sim_batch = best_of(lambda: fitmodels.signals(model, [base] * (len(FREE) + 1), log.dt, log.u), 2)
        t_simulate = best_of(lambda: analytic.simulate_scenario(sc, base, model=model, dt=log.dt), 1)
        t0, c0 = time.perf_counter(), cpu_s()
        res = identify.fit(log, base, FREE, model)
        t_fit, c_fit = time.perf_counter() - t0, cpu_s() - c0
        err = {n: abs(res.estimates[n] / getattr(truth, n) - 1) for n in FREE}
        # judged on CPU seconds: the fit is one process, and on a shared machine its wall time counts the others too
        ok = c_fit < TARGET_S[model]
        if not ok:
            failed.append(f"{model}: fit took {c_fit:.1f} CPU s ({t_fit:.1f} s wall), target < {TARGET_S[model]:g} s")
        out[model] = {
            "fit_s": t_fit, "fit_cpu_s": c_fit, "target_s": TARGET_S[model], "meets_target": ok,
            "one_simulation_s": t_sim, "batch_of_7_simulations_s": t_sim_batch,
            "analytic_simulate_s": t_simulate, "fit_over_one_simulation": t_fit / t_sim,
            "fit_over_analytic_simulate": t_fit / t_simulate, "model_evaluations": res.nfev,
            "reweights": res.reweights, "status": res.status, "max_relative_error": max(err.values()),
            "relative_error": err,
        }
        if args.uncertainty:
            out[model]["uncertainty"] = u = time_uncertainty(log, truth, model, args.workers)
            if not u["cpu_s"] / args.workers <= UNC_TARGET_S[model]:
                failed.append(f"{model}: the uncertainty report took {u['cpu_s']:.0f} CPU s on {args.workers} "
                              f"workers (target < {UNC_TARGET_S[model]:g} s of wall on them)")
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"fig10, 80 s at {args.rate:g} Hz ({out['samples']} samples), free {', '.join(FREE)}; "
              f"MuJoCo log made in {t_mujoco:.1f} s")
        for model in models:
            r = out[model]
            print(f"{model:5s}: fit {r['fit_s']:.2f} s wall, {r['fit_cpu_s']:.2f} CPU s (target < {r['target_s']:g} s: "
                  f"{'yes' if r['meets_target'] else 'NO'}) = {r['fit_over_one_simulation']:.0f} x one forward "
                  f"simulation ({r['one_simulation_s'] * 1e3:.0f} ms; a batch of 7: "
                  f"{r['batch_of_7_simulations_s'] * 1e3:.0f} ms) = {r['fit_over_analytic_simulate']:.1f} x "
                  f"analytic.simulate ({r['analytic_simulate_s']:.2f} s); {r['model_evaluations']} model "
                  f"evaluations, {r['reweights']} weightings, status {r['status']}, worst relative error "
                  f"{r['max_relative_error']:.1e}")
            if "uncertainty" in r:
                u = r["uncertainty"]
                print(f"{model:5s}: uncertainty report (fit {u['fit_s']:.1f} s, {u['refits']} refits on {args.workers} "
                      f"workers, block {u['block']}): wall {u['wall_s']:.1f} s, CPU {u['cpu_s']:.1f} s "
                      f"= {u['cpu_s'] / args.workers:.1f} s a worker (target < {UNC_TARGET_S[model]:g} s); "
                      f"{u['disagree'] or 'the three intervals agree'}")
    for f in failed:
        print(f"FAIL: {f}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
