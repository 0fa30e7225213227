"""Do the fit's 95 % intervals cover the truth 95 % of the time? The long seeded studies.

    .venv/bin/python benchmarks/study_interval_coverage.py [--json] [--only paper|mujoco]

* ``paper``: 200 seeded fits of the paper model's own fig9 log (first 8 s, 100 Hz, 1 %
  Gaussian noise of each signal's peak), R, L, K, R_z, k_omega free. If the intervals are
  right, each parameter's hit count is Binomial(200, 0.95): mean 190, sd 3.1. Accepted:
  180..198 hits (90-99 %), -3.2 .. +2.6 sd: a correct method fails a given parameter with
  probability 0.0016, <= 0.8 % for the five (union bound). At a true coverage of 90 % the
  count reaches 180 about half the time only, and at 99 % it exceeds 198 two times in
  three. Pooled over the five (correlated) parameters the count must lie within 90-99 %
  of 1000.
* ``mujoco``: 80 seeds of the MuJoCo robot's fig9 log (plugin motor, RK4 at 1 ms, 200 Hz,
  first 8 s) with perturbed parameters, fitted with the rigid model. The pooled hit count
  over 80 x 5 = 400 checks has mean 380; were the checks independent, sd 4.4 and
  P(count < 360) + P(count > 396) = 1.6e-5. The five parameters of a seed are correlated,
  which widens the spread, so the accepted 90-99 % is wide on purpose. Measured: 372 (93 %).

tests/test_identify.py and tests/test_identify_mujoco.py run the first seeds of each as a
short version (intervals far too narrow fail there); this is the full study. A fit that is not
ok (its checks flag it) still counts its intervals; at least 90 % of the fits must be ok. Exit 0
if every count is in its range, 1 if one is not (named).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from scipy import stats

import analytic
from analytic import identify as I

FREE = ["R", "L", "K", "R_z", "k_omega"]

# the paper model's study: the truth of tests/test_identify.py
PAPER_START = analytic.get_scenario("fig10").params()
PAPER_TRUTH = PAPER_START.replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11)
PAPER_SEEDS = 200

# the MuJoCo study: the truth of tests/test_identify_mujoco.py
MJ_BASE = analytic.PAPER
MJ_TRUTH = MJ_BASE.replace(R=MJ_BASE.R * 1.2, L=MJ_BASE.L * 0.8, R_z=0.35, k_v=MJ_BASE.k_v * 1.5,
                           k_omega=MJ_BASE.k_omega * 0.7)
MJ_SEEDS = 80


def noisy(log: I.LogData, seed: int, level: float = 0.01) -> I.LogData:
    """Gaussian noise of ``level`` times each signal's peak on the six signals."""
    rng = np.random.default_rng(seed)
    peak = np.max(np.abs(log.y), axis=0)
    return I.LogData(log.t, log.u, log.y + level * peak * rng.standard_normal(log.y.shape), log.source)


def paper_hits(n_seeds: int = PAPER_SEEDS, first_seed: int = 1000) -> np.ndarray:
    """(len(FREE) + 1,) hit counts of the paper-model study over ``n_seeds`` seeds, then the fits that were ok."""
    sc = analytic.get_scenario("fig9")
    tr = analytic.simulate(PAPER_TRUTH, sc.u_L, sc.u_P, 8.0, dt=1e-2, model="paper", alpha0=sc.alpha0)
    log = I.LogData.from_trajectory(tr, source="fig9 paper")
    start = PAPER_TRUTH.replace(**{n: 0.8 * getattr(PAPER_TRUTH, n) for n in FREE})
    hits = np.zeros(len(FREE) + 1, dtype=int)
    for seed in range(first_seed, first_seed + n_seeds):
        res = I.fit(noisy(log, seed), start, FREE, "paper")
        hits[len(FREE)] += bool(res.ok)
        for j, n in enumerate(FREE):
            lo, hi = res.interval95[n]
            hits[j] += lo <= getattr(PAPER_TRUTH, n) <= hi
    return hits


def mujoco_log() -> I.LogData:
    """The MuJoCo robot's fig9 log with the perturbed parameters, first 8 s at 200 Hz."""
    import diffbot_mj

    tr = diffbot_mj.simulate_scenario("fig9", MJ_TRUTH, dt=1e-3, t_end=8.0)
    log = I.LogData.from_trajectory(tr, source="fig9 MuJoCo")
    keep = slice(None, None, 5)
    return I.LogData(log.t[keep], log.u[keep], log.y[keep], log.source)


def mujoco_hits(log: I.LogData, n_seeds: int = MJ_SEEDS, first_seed: int = 500) -> np.ndarray:
    """(len(FREE) + 1,) hit counts of the MuJoCo study over ``n_seeds`` seeds (warm start: the noiseless fit),
    then the fits that were ok."""
    sc = analytic.get_scenario("fig9")
    truth = sc.params(MJ_TRUTH)
    noiseless = I.fit(log, sc.params(MJ_BASE.replace(k_v=MJ_TRUTH.k_v)), FREE, "rigid")
    start = noiseless.params          # the estimator's spread does not depend on the start
    hits = np.zeros(len(FREE) + 1, dtype=int)
    for seed in range(first_seed, first_seed + n_seeds):
        res = I.fit(noisy(log, seed), start, FREE, "rigid")
        hits[len(FREE)] += bool(res.ok)
        for j, n in enumerate(FREE):
            lo, hi = res.interval95[n]
            hits[j] += lo <= getattr(truth, n) <= hi
    return hits


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--only", choices=("paper", "mujoco"), default=None, help="run one of the two studies")
    a = ap.parse_args(argv)
    out: dict = {}
    failed: list[str] = []
    if a.only in (None, "paper"):
        t0 = time.perf_counter()
        h, n_ok = np.split(paper_hits(), [len(FREE)])
        n = PAPER_SEEDS
        b = stats.binom(n, 0.95)
        out["paper"] = {"seeds": n, "ok_fits": int(n_ok[0]), "hits": dict(zip(FREE, h.tolist())), "accepted": [180, 198],
                        "false_alarm_per_parameter": b.cdf(179) + b.sf(198), "pooled": h.sum() / (n * len(FREE)),
                        "seconds": time.perf_counter() - t0}
        failed += [f"paper {name}: {k} of {n}" for name, k in zip(FREE, h) if not 180 <= k <= 198]
        if not 0.90 <= h.sum() / (n * len(FREE)) <= 0.99:
            failed.append(f"paper pooled: {h.sum()} of {n * len(FREE)}")
        if n_ok[0] < 0.9 * n:
            failed.append(f"paper: {n_ok[0]} of {n} fits ok")
    if a.only in (None, "mujoco"):
        t0 = time.perf_counter()
        h, n_ok = np.split(mujoco_hits(mujoco_log()), [len(FREE)])
        n = MJ_SEEDS
        m = MJ_SEEDS * len(FREE)
        b = stats.binom(m, 0.95)
        out["mujoco"] = {"seeds": MJ_SEEDS, "ok_fits": int(n_ok[0]), "hits": dict(zip(FREE, h.tolist())), "pooled": h.sum() / m,
                         "accepted_pooled": [0.90, 0.99], "false_alarm_if_independent": b.cdf(359) + b.sf(396),
                         "seconds": time.perf_counter() - t0}
        if not 0.90 <= h.sum() / m <= 0.99:
            failed.append(f"mujoco pooled: {h.sum()} of {m}")
        if n_ok[0] < 0.9 * n:
            failed.append(f"mujoco: {n_ok[0]} of {n} fits ok")
    out["failed"] = failed
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            if k != "failed":
                print(f"{k}: {v['seeds']} seeds, hits {v['hits']}, pooled {v['pooled']:.3f} ({v['seconds']:.0f} s)")
        print("every count in its range" if not failed else "OUT OF RANGE: " + "; ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
