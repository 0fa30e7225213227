"""Does ``identify`` say ok when, and only when, its 95 % intervals can be trusted? Replicates by case.

    .venv/bin/python benchmarks/bench_identify_coverage.py [--n-paper 200] [--n-rigid 50] [--workers 2] [--json]
        [--engines identify,sysid] [--cases white,ar1,...]

fig9 (20 s at 100 Hz) with R = 2.4, L = 0.04, K = 0.11, R_z = 0.35, k_omega = 0.945
(k_v = 0.15 fixed: fig9 hardly sees it); R, L, K, R_z, k_omega free from 0.8 x the
truth. Noise is 1 % of each signal's peak. The paper model's own logs are of the robot it
describes exactly, the centre of gravity on the axle (l_T = 0); every other log (the rigid
model's, MuJoCo's) has it 2 cm ahead (l_T = 0.02, the paper's). Cases:

* ``white``: white Gaussian noise;
* ``ar1``: AR(1) noise, rho = 0.95, same level;
* ``offset``: white plus 0.3 % of the peak on both currents (below the noise), no nuisance terms;
* ``offset+nuisance``: the same fitted with ``nuisance=("offsets",)``;
* ``model_error``: white noise on a log of another model: the rigid model's (paper part) or
  MuJoCo's (rigid part) log fitted with the paper model, which drops the CoG terms of l_T.

Paper part: ``--n-paper`` replicates of each case on the paper model's own (exact ZOH) log.
Rigid part: ``--n-rigid`` on the MuJoCo robot's log (plugin motor, RK4, 1 ms, decimated to
100 Hz) with the rigid model. Targets: ok in >= 90 % of white and AR(1); where ok, every
parameter's interval covers the truth in 90-98 %; offsets without nuisance not ok in >= 95 %;
with nuisance, coverage in 90-98 % again; model_error flagged (``model_error`` in the status)
in >= 95 %. Prints the table, the wall time and one fit's time as a multiple of one forward
run measured in the same run. Exit 0 if every target is met, 1 if one is missed (named).
Replicates run in ``--workers`` processes; ``--cases`` runs a subset.

``--engines``: ``identify`` (the targets above) and ``sysid``: the same rigid-part replicates (the same
noisy MuJoCo logs, seed for seed) through ``mujoco.sysid`` (:mod:`diffbot_mj.mjsysid`: the MuJoCo robot
itself rolled out, its plugin's R, L, K, R_z, k_omega free, with sysid's ``apply_bias`` on every signal
in ``offset+nuisance``), reported beside ours as ``sysid/<case>`` with the coverage of sysid's 95 %
intervals over all its replicates (it has no status). Its model is the log's own, so ``model_error``
has no counterpart there and is not run; nor is the paper part (sysid fits an MjModel, not the paper's
equations). No target is set on sysid's rows.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

# one BLAS thread per process: the fits' matrices are 6 x 6 to 12 x 12, and OpenBLAS's threads on a busy
# machine made one scipy.linalg.expm of 6 x 6 take 80 ms instead of ~0.1 ms (a paper-model fit 7.9 s
# instead of 0.67 s, measured at a load average of 15); set before numpy loads
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.signal import lfilter

import analytic
from analytic import fitmodels
from analytic import identify as I
from analytic import residuals

FREE = ["R", "L", "K", "R_z", "k_omega"]
SC = analytic.get_scenario("fig9")
TRUTH = SC.params().replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11)
PAPER_TRUTH = TRUTH.replace(l_T=0.0)


def truth_of(part: str, case: str):
    """The parameters of the log a replicate fits (and the truth its intervals should cover)."""
    return PAPER_TRUTH if part == "paper" and case != "model_error" else TRUTH


def start_of(part: str, case: str):
    t = truth_of(part, case)
    return t.replace(**{n: 0.8 * getattr(t, n) for n in FREE})
CASES = ("white", "ar1", "offset", "offset+nuisance", "model_error")
T_END, RATE = 20.0, 100.0

_LOGS: dict = {}


def _logs(part: str) -> tuple[I.LogData, I.LogData]:
    """(the log the fitted model should explain, the log of another model) for a part, made once per process."""
    if part not in _LOGS:
        if part == "paper":
            own = analytic.simulate(PAPER_TRUTH, SC.u_L, SC.u_P, T_END, dt=1 / RATE, model="paper",
                                    alpha0=SC.alpha0)
            other = analytic.simulate(TRUTH, SC.u_L, SC.u_P, T_END, dt=1 / RATE, model="rigid", alpha0=SC.alpha0)
            _LOGS[part] = (I.LogData.from_trajectory(own), I.LogData.from_trajectory(other))
        else:
            import diffbot_mj

            tr = diffbot_mj.simulate_scenario("fig9", TRUTH, dt=1e-3, t_end=T_END)
            log = I.LogData.from_trajectory(tr)
            k = slice(None, None, int(round(1 / (RATE * log.dt))))
            mj = I.LogData(log.t[k], log.u[k], log.y[k])
            _LOGS[part] = (mj, mj)
    return _LOGS[part]


def replicate(part: str, case: str, seed: int, engine: str = "identify") -> dict:
    own, other = _logs(part)
    log = other if case == "model_error" else own
    rng = np.random.default_rng(seed)
    peak = np.max(np.abs(log.y), axis=0)
    e = rng.standard_normal(log.y.shape)
    if case == "ar1":
        rho = 0.95
        e *= np.sqrt(1 - rho**2)
        e[0] /= np.sqrt(1 - rho**2)
        e = lfilter([1.0], [1.0, -rho], e, axis=0)
    y = log.y + 0.01 * peak * e
    if case.startswith("offset"):
        y[:, :2] += 0.003 * peak[:2]
    model = "paper" if (part == "paper" or case == "model_error") else "rigid"
    truth = truth_of(part, case)
    if engine == "sysid":
        return _replicate_sysid(I.LogData(log.t, log.u, y), case, seed, truth)
    t0 = time.perf_counter()
    res = I.fit(I.LogData(log.t, log.u, y), start_of(part, case), FREE, model,
                nuisance=("offsets",) if case == "offset+nuisance" else ())
    dt = time.perf_counter() - t0
    cover = {n: (None if res.interval95[n] is None else
                 bool(res.interval95[n][0] <= getattr(truth, n) <= res.interval95[n][1])) for n in FREE}
    om = res.omitted
    half = {n: (None if res.interval95[n] is None else 0.5 * (res.interval95[n][1] - res.interval95[n][0]))
            for n in FREE}
    return {"part": part, "case": case, "seed": seed, "status": res.status, "cover": cover, "seconds": dt,
            "estimates": {n: float(res.estimates[n]) for n in FREE}, "half_width": half,
            "residual_checks_failed": any(c.failed(residuals.FAMILY_ALPHA / (3 * len(I.SIGNALS))) for c in res.checks)
            or bool(res.holdout.get("failed")),
            "cog_shift_se": max((abs(v) for v in om.get("shift_se", {}).values()), default=None),
            "cog_detect_power": om.get("detect_power")}


def _replicate_sysid(log: I.LogData, case: str, seed: int, truth) -> dict:
    from diffbot_mj import mjsysid

    t0 = time.process_time()
    f = mjsysid.fit(log, SC, start_of("rigid", case), FREE, offsets=case == "offset+nuisance")
    cover = {n: bool(f.interval95[n][0] <= getattr(truth, n) <= f.interval95[n][1]) for n in FREE}
    return {"part": "sysid", "case": case, "seed": seed, "status": "n/a", "cover": cover, "seconds": f.seconds,
            "cpu_seconds": time.process_time() - t0, "residual_calls": f.residual_calls,
            "estimates": f.estimates, "half_width": {n: 0.5 * (f.interval95[n][1] - f.interval95[n][0]) for n in FREE},
            "residual_checks_failed": None, "cog_shift_se": None, "cog_detect_power": None}


def _median(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.median(xs)) if xs else None


def summarise(rows: list[dict]) -> dict:
    out: dict = {}
    for part in ("paper", "rigid", "sysid"):
        for case in CASES:
            rs = [r for r in rows if r["part"] == part and r["case"] == case]
            if not rs:
                continue
            ok = [r for r in rs if r["status"] == "ok"]
            statuses: dict[str, int] = {}
            for r in rs:
                statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            out[f"{part}/{case}"] = {
                "n": len(rs), "ok": len(ok), "ok_fraction": len(ok) / len(rs),
                "model_error": sum("model_error" in r["status"].split("+") for r in rs),
                "coverage_among_ok": {n: (sum(bool(r["cover"][n]) for r in ok) / len(ok) if ok else None)
                                      for n in FREE},
                "coverage_all": {n: sum(bool(r["cover"][n]) for r in rs) / len(rs) for n in FREE},
                "statuses": statuses, "seconds_per_fit": float(np.mean([r["seconds"] for r in rs])),
                "residual_checks_failed": sum(bool(r.get("residual_checks_failed")) for r in rs),
                "cog_shift_se_median": _median([r.get("cog_shift_se") for r in rs]),
                "cog_detect_power_median": _median([r.get("cog_detect_power") for r in rs]),
                "half_width_median": {n: _median([(r.get("half_width") or {}).get(n) for r in rs]) for n in FREE}}
    return out


def targets(summary: dict) -> list[str]:
    """The missed targets, each named."""
    miss = []
    for key, s in summary.items():
        part, case = key.split("/")
        if part == "sysid":
            continue
        if case in ("white", "ar1"):
            if s["ok_fraction"] < 0.90:
                miss.append(f"{key}: ok in {s['ok_fraction']:.0%} (target >= 90 %)")
        if case in ("white", "ar1", "offset+nuisance") and s["ok"]:
            bad = {n: v for n, v in s["coverage_among_ok"].items() if v is not None and not 0.90 <= v <= 0.98}
            if bad:
                miss.append(f"{key}: coverage among ok " + ", ".join(f"{n} {v:.0%}" for n, v in bad.items())
                            + " (target 90-98 %)")
        if case == "offset+nuisance" and s["ok_fraction"] < 0.90:
            miss.append(f"{key}: ok in {s['ok_fraction']:.0%} (target >= 90 %)")
        if case == "offset" and 1 - s["ok_fraction"] < 0.95:
            miss.append(f"{key}: not ok in {1 - s['ok_fraction']:.0%} (target >= 95 %)")
        if case == "model_error" and s["model_error"] / s["n"] < 0.95:
            miss.append(f"{key}: model_error in {s['model_error'] / s['n']:.0%} (target >= 95 %)")
    return miss


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-paper", type=int, default=200)
    ap.add_argument("--n-rigid", type=int, default=50)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--engines", default="identify,sysid", help="comma-separated subset of identify, sysid")
    ap.add_argument("--rows", nargs="+", metavar="FILE",
                    help="run nothing: summarise the progress lines (stderr) that earlier runs saved in FILE ...")
    args = ap.parse_args()
    engines = tuple(e.strip() for e in args.engines.split(","))
    if not engines or any(e not in ("identify", "sysid") for e in engines) or len(set(engines)) != len(engines):
        ap.error(f"--engines {args.engines!r}: a comma-separated subset of identify, sysid, each once")
    if "sysid" in engines:
        from diffbot_mj import mjsysid

        why = mjsysid.available()
        if why:
            print(f"--engines sysid: {why}", file=sys.stderr)
            return 2
    cases = tuple(c.strip() for c in args.cases.split(","))
    if not cases or any(c not in CASES for c in cases) or len(set(cases)) != len(cases):
        raise SystemExit(f"--cases {args.cases!r}: a comma-separated subset of {', '.join(CASES)}, each once")
    for name in ("n_paper", "n_rigid", "workers"):
        v = getattr(args, name)
        if v < 0 or (name == "workers" and v < 1):
            raise SystemExit(f"--{name.replace('_', '-')} {v}: must be >= {1 if name == 'workers' else 0}")
    if args.rows:
        return report(_read_rows(args.rows), None, None, args)
    t0 = time.perf_counter()
    own = _logs("paper")[0]
    t1 = time.perf_counter()
    for _ in range(5):
        fitmodels.signals("paper", [TRUTH], own.dt, own.u)
    forward_paper = (time.perf_counter() - t1) / 5
    # interleaved, so an interrupted run still has every case (its progress lines on stderr)
    # sysid: the rigid part's replicates (seeds) again, on the same noisy logs
    runs = [("rigid", "identify", args.n_rigid), ("rigid", "sysid", args.n_rigid), ("paper", "identify", args.n_paper)]
    jobs = [(part, c, s + (10_000 if part == "rigid" else 0), e) for s in range(max(args.n_paper, args.n_rigid))
            for part, e, n in runs if e in engines and s < n for c in cases
            if not (e == "sysid" and c == "model_error")]
    rows = []
    with ProcessPoolExecutor(args.workers) as ex:
        for row in (ex.map(replicate, *zip(*jobs), chunksize=1) if jobs else []):
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)     # progress, one replicate a line
    return report(rows, time.perf_counter() - t0, forward_paper, args)


def _read_rows(files) -> list[dict]:
    rows = []
    for f in files:
        try:
            lines = open(f, encoding="utf-8").read().splitlines()
        except OSError as e:
            print(f"--rows {f}: cannot read it ({e.strerror})", file=sys.stderr)
            raise SystemExit(2)
        for k, line in enumerate(lines):
            if line.startswith("{"):
                try:
                    rows.append(json.loads(line))
                except ValueError:
                    print(f"--rows {f}: line {k + 1} is not a progress line (JSON)", file=sys.stderr)
                    raise SystemExit(2)
    return rows


def report(rows: list[dict], wall: float | None, forward_paper: float | None, args) -> int:
    """Print the summary of ``rows`` (a table, or JSON with ``--json``); 1 if a target is missed."""
    summary = summarise(rows)
    miss = targets(summary)
    if args.json:
        print(json.dumps({"summary": summary, "wall_s": wall, "forward_paper_s": forward_paper,
                          "missed": miss}, indent=2))
    else:
        if wall is None:
            print(f"# identify coverage: the {len(rows)} replicates saved in {', '.join(args.rows)}")
        else:
            print(f"# identify coverage: {args.n_paper} paper-model and {args.n_rigid} rigid-model (MuJoCo log) "
                  f"replicates per case, engines {args.engines}, {args.workers} workers, wall {wall:.0f} s")
        print()
        print("| part/case | n | ok | model_error | " + " | ".join(f"cov {n} (ok)" for n in FREE)
              + " | s/fit | fit / forward run |")
        print("|---|---|---|---|" + "---|" * len(FREE) + "---|---|")
        for key, s in summary.items():
            # sysid has no status: its coverage is over all its replicates
            cv = s["coverage_all"] if key.startswith("sysid/") else s["coverage_among_ok"]
            cov = " | ".join("—" if v is None else f"{v:.1%}" for v in cv.values())
            ratio = (f"{s['seconds_per_fit'] / forward_paper:.0f}" if key.startswith("paper/") and forward_paper
                     else "—")
            ok, me = ("—", "—") if key.startswith("sysid/") else (s["ok"], s["model_error"])
            print(f"| {key} | {s['n']} | {ok} | {me} | {cov} | {s['seconds_per_fit']:.2f} | {ratio} |")
        print()
        print("| part/case | residual checks failed | median max CoG shift [se] | median power of the best "
              "residual test against it |")
        print("|---|---|---|---|")
        for key, s in summary.items():
            sh, pw = s["cog_shift_se_median"], s["cog_detect_power_median"]
            print(f"| {key} | {s['residual_checks_failed']} | {'—' if sh is None else f'{sh:.3g}'} | "
                  f"{'—' if pw is None else f'{pw:.2g}'} |")
        print()
        print("| part/case | " + " | ".join(f"median 95 % half-width {n}" for n in FREE) + " |")
        print("|---|" + "---|" * len(FREE))
        for key, s in summary.items():
            hw = s["half_width_median"]
            print(f"| {key} | " + " | ".join("—" if hw[n] is None else f"{hw[n]:.3g}" for n in FREE) + " |")
        print()
        print("statuses: " + "; ".join(f"{k}: {s['statuses']}" for k, s in summary.items()))
        if all(k.startswith("sysid/") for k in summary):
            print("targets: none apply (sysid's rows only)")
        else:
            print("targets: " + ("all met" if not miss else "MISSED: " + "; ".join(miss)))
    return 1 if miss else 0


if __name__ == "__main__":
    sys.exit(main())
