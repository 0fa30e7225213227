"""Does ``identify`` say ok when, and only when, its 95 % intervals can be trusted? Replicates by case.

    .venv/bin/python benchmarks/bench_identify_coverage.py [--n-paper 200] [--n-rigid 200] [--n-sysid 50] [--workers 2]
        [--json]
        [--engines identify,sysid] [--cases white,ar1,...] [--linear 2000] [--resume FILE ...] [--rows FILE ...]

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
Replicates run in ``--workers`` processes; ``--cases`` runs a subset. Each writes a progress line (JSON) to
stderr as it finishes; ``--resume FILE ...`` keeps the replicates saved there and runs the rest, ``--rows FILE ...``
prints the table of saved lines and runs nothing.

Beside each coverage count: its two-sided binomial probability for a correct 95 % interval (``p``), and how many
of the same noise draws the fit linearised at the truth covers (``lin``: :func:`linear_z`, the noise model known,
exact Gaussian least squares); per case the largest difference between a replicate's fitted and linearised z, and
the linearisation's coverage over ``--linear`` fresh draws. They tell the draw from the method.

``--engines``: ``identify`` (the targets above) and ``sysid``: the same rigid-part replicates (the same
noisy MuJoCo logs, seed for seed) through ``mujoco.sysid`` (:mod:`diffbot_mj.identify._mjsysid`: the MuJoCo robot
itself rolled out, its plugin's R, L, K, R_z, k_omega free, with sysid's ``apply_bias`` on every signal
in ``offset+nuisance``), reported beside ours as ``sysid/<case>`` with the coverage of sysid's 95 %
intervals over all its replicates (it has no status). Its model is the log's own, so ``model_error``
has no counterpart there and is not run; nor is the paper part (sysid fits an MjModel, not the paper's
equations). No target is set on sysid's rows. ``--n-sysid`` (default 50, at most ``--n-rigid``) runs sysid on the
first N of the rigid part's seeds: a sysid fit costs about ten of ours.

Why 200 a part: the target band 90-98 % is sharp only with enough replicates. For a correct 95 % interval a
count falls outside it with probability 11.5 % at 50 replicates (so one of the rigid part's fifteen counts
would with 84 %) and 1.0-1.4 % at 193-200 (one of fifteen with 14-19 %, one of all thirty with 27-34 %).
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


RHO = 0.95


def noisy(log: I.LogData, case: str, seed: int) -> np.ndarray:
    """The replicate's measured signals: ``log`` plus the case's noise (and offsets) drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    peak = np.max(np.abs(log.y), axis=0)
    e = rng.standard_normal(log.y.shape)
    if case == "ar1":
        e *= np.sqrt(1 - RHO**2)
        e[0] /= np.sqrt(1 - RHO**2)
        e = lfilter([1.0], [1.0, -RHO], e, axis=0)
    y = log.y + 0.01 * peak * e
    if case.startswith("offset"):
        y[:, :2] += 0.003 * peak[:2]
    return y


def model_of(part: str, case: str) -> str:
    return "paper" if (part == "paper" or case == "model_error") else "rigid"


def nuisance_of(case: str) -> tuple[str, ...]:
    return ("offsets",) if case == "offset+nuisance" else ()


_LIN: dict = {}


def linear_reference(part: str, case: str):
    """The fit linearised at the truth, with the noise model the case has (known, not estimated).

    Returns (log, P, se, prob): for measured signals y, the linearised estimate's z of the free parameters is
    ``(P @ prob.whiten((y - model at the truth) / sigma).ravel())[:5] / se[:5]``, where sigma is 1 % of each
    signal's peak (the noise level drawn). Exact Gaussian least squares: over draws of the noise its
    intervals cover in 95 %, so it separates what the draw does from what the fit, its noise model and its
    optimiser add. It includes what the log differs from the fitted model at the truth (MuJoCo's log against
    the rigid model; the rigid model's against the paper model in ``model_error``) as a bias.
    """
    key = (part, case)
    if key not in _LIN:
        own, other = _logs(part)
        log = other if case == "model_error" else own
        truth = truth_of(part, case)
        prob = I.FitProblem(log, truth, FREE, model_of(part, case), I.check_nuisance(nuisance_of(case)))
        peak = np.max(np.abs(log.y), axis=0)
        prob.sigma = 0.01 * peak
        if case == "ar1":
            # whitened, the AR(1) noise of level 1 % is innovations of sqrt(1 - rho^2) of it
            prob.ar = [np.array([RHO]) for _ in I.SIGNALS]
            prob.sigma = prob.sigma * np.sqrt(1 - RHO**2)
        theta = np.concatenate([[getattr(truth, n) for n in FREE], np.zeros(len(prob.nuisance))]) / prob.scale
        J = prob.jac(theta, step=I.COV_STEP, central=True)
        U, S, Vt = np.linalg.svd(J, full_matrices=False)
        P = (Vt.T / S) @ U.T
        se = np.sqrt(np.sum((Vt.T / S) ** 2, axis=1))
        y0 = fitmodels.signals(model_of(part, case), [truth], log.dt, log.u)[0]
        _LIN[key] = (log, P, se, prob, y0)
    return _LIN[key]


def linear_z(part: str, case: str, y: np.ndarray) -> np.ndarray:
    """The linearised estimate's z (estimate - truth over its standard error) of FREE for measured signals y."""
    log, P, se, prob, y0 = linear_reference(part, case)
    d = prob.whiten(y - y0) / prob.sigma
    return (P @ d.reshape(-1))[:len(FREE)] / se[:len(FREE)]


def linear_coverage(part: str, case: str, n: int, seed0: int = 1_000_000) -> dict[str, float]:
    """Share of ``n`` fresh draws (seeds seed0...) whose linearised 95 % interval covers the truth, per parameter."""
    log = linear_reference(part, case)[0]
    z = np.array([linear_z(part, case, noisy(log, case, seed0 + k)) for k in range(n)])
    return {p: float(np.mean(np.abs(z[:, j]) <= I.Z95)) for j, p in enumerate(FREE)}


def replicate(part: str, case: str, seed: int, engine: str = "identify") -> dict:
    own, other = _logs(part)
    log = other if case == "model_error" else own
    y = noisy(log, case, seed)
    model = model_of(part, case)
    truth = truth_of(part, case)
    if engine == "sysid":
        return _replicate_sysid(I.LogData(log.t, log.u, y), case, seed, truth)
    t0, c0 = time.perf_counter(), time.process_time()
    res = I.fit(I.LogData(log.t, log.u, y), start_of(part, case), FREE, model, nuisance=nuisance_of(case))
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    cover = {n: (None if res.interval95[n] is None else
                 bool(res.interval95[n][0] <= getattr(truth, n) <= res.interval95[n][1])) for n in FREE}
    om = res.omitted
    half = {n: (None if res.interval95[n] is None else 0.5 * (res.interval95[n][1] - res.interval95[n][0]))
            for n in FREE}
    z = {n: (None if res.stderr[n] in (None, 0.0) else (res.estimates[n] - getattr(truth, n)) / res.stderr[n])
         for n in FREE}
    return {"part": part, "case": case, "seed": seed, "status": res.status, "cover": cover, "seconds": dt,
            "cpu_seconds": cpu, "max_rss_mb": _rss_mb(),
            "estimates": {n: float(res.estimates[n]) for n in FREE}, "half_width": half, "z": z,
            "z_linear": dict(zip(FREE, map(float, linear_z(part, case, y)))),
            "residual_checks_failed": any(c.failed(residuals.FAMILY_ALPHA / (3 * len(I.SIGNALS))) for c in res.checks)
            or bool(res.holdout.get("failed")),
            "cog_shift_se": max((abs(v) for v in om.get("shift_se", {}).values()), default=None),
            "cog_detect_power": om.get("detect_power")}


def _replicate_sysid(log: I.LogData, case: str, seed: int, truth) -> dict:
    from diffbot_mj.identify import _mjsysid as mjsysid

    t0 = time.process_time()
    f = mjsysid.fit(log, SC, start_of("rigid", case), FREE, offsets=case == "offset+nuisance")
    cover = {n: bool(f.interval95[n][0] <= getattr(truth, n) <= f.interval95[n][1]) for n in FREE}
    return {"part": "sysid", "case": case, "seed": seed, "status": "n/a", "cover": cover, "seconds": f.seconds,
            "cpu_seconds": time.process_time() - t0, "max_rss_mb": _rss_mb(), "residual_calls": f.residual_calls,
            "estimates": f.estimates, "half_width": {n: 0.5 * (f.interval95[n][1] - f.interval95[n][0]) for n in FREE},
            "residual_checks_failed": None, "cog_shift_se": None, "cog_detect_power": None}


def _rss_mb() -> float:
    """The peak resident memory of this (worker) process so far [MB]."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _max_abs(xs) -> float | None:
    return float(max(abs(x) for x in xs)) if xs else None


def _mean(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def binom_p(k: int, n: int, p: float = 0.95) -> float:
    """Two-sided probability of a count as far from n p as k (or farther) for a correct 95 % interval."""
    from scipy.stats import binom

    lo, hi = binom.cdf(k, n, p), binom.sf(k - 1, n, p)
    return float(min(1.0, 2 * min(lo, hi)))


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
            failed = [r for r in rs if r["status"] == "worker-died" or r["status"].startswith("error")]
            rs = [r for r in rs if r not in failed]
            if not rs:
                out[f"{part}/{case}"] = {"n": 0, "failed": len(failed)}
                continue
            ok = [r for r in rs if r["status"] == "ok"]
            # sysid has no status: its coverage is over all its replicates
            judged = rs if part == "sysid" else ok
            statuses: dict[str, int] = {}
            for r in rs:
                statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            out[f"{part}/{case}"] = {
                "n": len(rs), "ok": len(ok), "ok_fraction": len(ok) / len(rs),
                "model_error": sum("model_error" in r["status"].split("+") for r in rs),
                "coverage_among_ok": {n: (sum(bool(r["cover"][n]) for r in ok) / len(ok) if ok else None)
                                      for n in FREE},
                "coverage_all": {n: sum(bool(r["cover"][n]) for r in rs) / len(rs) for n in FREE},
                "failed": len(failed), "judged": len(judged),
                "covered": {n: sum(bool(r["cover"][n]) for r in judged) for n in FREE},
                # the same replicates' noise through the linearised fit at the truth (identify rows)
                "covered_linear": ({n: sum(abs(r["z_linear"][n]) <= I.Z95 for r in judged) for n in FREE}
                                   if judged and all("z_linear" in r for r in judged) else None),
                "z_minus_linear_max": _max_abs([r["z"][n] - r["z_linear"][n] for r in judged if "z" in r
                                                for n in FREE if r["z"].get(n) is not None]),
                "cover_differs_from_linear": sum(any(bool(r["cover"][n]) != (abs(r["z_linear"][n]) <= I.Z95)
                                                     for n in FREE) for r in judged if "z_linear" in r),
                "cpu_seconds_per_fit": _mean([r.get("cpu_seconds") for r in rs]),
                "max_rss_mb": max((r.get("max_rss_mb") or 0.0 for r in rs), default=None),
                "statuses": statuses, "seconds_per_fit": _mean([r["seconds"] for r in rs]),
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
        if s.get("failed"):
            miss.append(f"{key}: {s['failed']} replicates did not finish (worker-died or error rows)")
        if part == "sysid" or not s["n"]:
            continue
        if case in ("white", "ar1"):
            if s["ok_fraction"] < 0.90:
                miss.append(f"{key}: ok in {s['ok_fraction']:.0%} (target >= 90 %)")
        if case in ("white", "ar1", "offset+nuisance") and s["ok"]:
            bad = {n: v for n, v in s["coverage_among_ok"].items() if v is not None and not 0.90 <= v <= 0.98}
            if bad:
                miss.append(f"{key}: coverage among ok " + ", ".join(f"{n} {_cell(s, n)}" for n in bad)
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
    ap.add_argument("--n-rigid", type=int, default=200)
    ap.add_argument("--n-sysid", type=int, default=50, metavar="N",
                    help="sysid's replicates per case: the first N seeds of the rigid part (default 50, at most "
                         "--n-rigid)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--engines", default="identify,sysid", help="comma-separated subset of identify, sysid")
    ap.add_argument("--rows", nargs="+", metavar="FILE",
                    help="run nothing: summarise the progress lines (stderr) that earlier runs saved in FILE ...")
    ap.add_argument("--resume", nargs="+", metavar="FILE",
                    help="take the replicates already in these saved progress lines (stderr of an earlier run) "
                         "and run only the rest")
    ap.add_argument("--linear", type=int, default=2000, metavar="N",
                    help="draws of the linearised reference's coverage per case (0: none)")
    args = ap.parse_args()
    engines = tuple(e.strip() for e in args.engines.split(","))
    if not engines or any(e not in ("identify", "sysid") for e in engines) or len(set(engines)) != len(engines):
        ap.error(f"--engines {args.engines!r}: a comma-separated subset of identify, sysid, each once")
    if "sysid" in engines:
        from diffbot_mj.identify import _mjsysid as mjsysid

        why = mjsysid.available()
        if why:
            print(f"--engines sysid: {why}", file=sys.stderr)
            return 2
    cases = tuple(c.strip() for c in args.cases.split(","))
    if not cases or any(c not in CASES for c in cases) or len(set(cases)) != len(cases):
        ap.error(f"--cases {args.cases!r}: a comma-separated subset of {', '.join(CASES)}, each once")
    if args.rows and args.resume:
        ap.error("--rows and --resume: one or the other (--rows runs nothing)")
    args.n_sysid = min(args.n_sysid, args.n_rigid)
    for name in ("n_paper", "n_rigid", "n_sysid", "workers", "linear"):
        v = getattr(args, name)
        if v < 0 or (name == "workers" and v < 1):
            ap.error(f"--{name.replace('_', '-')} {v}: must be >= {1 if name == 'workers' else 0}")
    if args.rows:
        rows = _read_rows(args.rows)
        return report(rows, None, None, args, linear=_linear_for(rows, args.linear))
    # a replicate that did not finish (worker-died, error) is run again
    resumed = [r for r in (_read_rows(args.resume, "--resume") if args.resume else [])
               if r["status"] != "worker-died" and not r["status"].startswith("error")]
    t0, c0 = time.perf_counter(), _cpu_s()
    own = _logs("paper")[0]
    t1 = time.perf_counter()
    for _ in range(5):
        fitmodels.signals("paper", [TRUTH], own.dt, own.u)
    forward_paper = (time.perf_counter() - t1) / 5
    # interleaved, so an interrupted run still has every case (its progress lines on stderr)
    # sysid: the rigid part's replicates (seeds) again, on the same noisy logs
    runs = [("rigid", "identify", args.n_rigid), ("rigid", "sysid", args.n_sysid), ("paper", "identify", args.n_paper)]
    jobs = [(part, c, s + (10_000 if part == "rigid" else 0), e) for s in range(max(n for _, _, n in runs))
            for part, e, n in runs if e in engines and s < n for c in cases
            if not (e == "sysid" and c == "model_error")]
    done = {_key(r) for r in resumed}
    todo = [j for j in jobs if (j[0] if j[3] == "identify" else "sysid", j[1], j[2]) not in done]
    rows = resumed + run_jobs(todo, args.workers)
    cpu = _cpu_s() - c0
    lin = _linear_for(rows, args.linear)
    return report(rows, time.perf_counter() - t0, forward_paper, args, cpu=cpu, linear=lin,
                  n_resumed=len(resumed))


def add_linear_z(rows: list[dict]) -> None:
    """Give every finished row without one (saved by an earlier version, or sysid's) its draw's linearised z.

    A row's noise is its seed's, so its linearised fit is recomputed exactly; sysid's rows get the rigid
    part's (the same noisy MuJoCo log): what the linearised weighted least squares does on the draws sysid had.
    """
    for r in rows:
        if "z_linear" in r or r["status"] == "worker-died" or r["status"].startswith("error"):
            continue
        part = "rigid" if r["part"] == "sysid" else r["part"]
        own, other = _logs(part)
        log = other if r["case"] == "model_error" else own
        r["z_linear"] = dict(zip(FREE, map(float, linear_z(part, r["case"], noisy(log, r["case"], r["seed"])))))


def _linear_for(rows: list[dict], n: int) -> dict:
    """The linearised coverage over n draws of each identify part/case among ``rows`` (n = 0: none)."""
    keys = sorted({(r["part"], r["case"]) for r in rows if r["part"] in ("paper", "rigid")},
                  key=lambda k: (("paper", "rigid").index(k[0]), CASES.index(k[1])))
    return {f"{p}/{c}": linear_coverage(p, c, n) for p, c in keys} if n else {}


def _key(row: dict) -> tuple:
    return row["part"], row["case"], row["seed"]


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


#: attempts of a replicate whose worker process died (killed from outside, out of memory) before it is
#: recorded as ``worker-died``
ATTEMPTS = 3


def run_jobs(jobs: list[tuple], workers: int, fn=None) -> list[dict]:
    """Run the replicates on ``workers`` processes, one progress line (JSON, stderr) each as it finishes.

    A worker that dies takes the pool with it (``BrokenProcessPool`` on every pending replicate): the pool is
    restarted and the unfinished replicates run again, each at most :data:`ATTEMPTS` times, then recorded with
    status ``worker-died``; a replicate that raises is recorded with status ``error: ...``. So no replicate is
    silently missing from the table. ``fn``: what runs a job (default :func:`replicate`).
    """
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    rows: list[dict] = []
    tries = {j: 0 for j in jobs}
    pending = list(jobs)

    def emit(row: dict) -> None:
        rows.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)

    while pending:
        lost = []
        with ProcessPoolExecutor(workers) as ex:
            futs = {ex.submit(fn or replicate, *j): j for j in pending}
            for f in as_completed(futs):
                j = futs[f]
                try:
                    emit(f.result())
                except BrokenProcessPool:
                    lost.append(j)
                except Exception as e:      # noqa: BLE001 - a replicate's failure is a row of the table
                    emit(_failed_row(j, f"error: {type(e).__name__}: {e}"))
        pending = []
        for j in sorted(lost, key=jobs.index):
            tries[j] += 1
            if tries[j] < ATTEMPTS:
                pending.append(j)
            else:
                emit(_failed_row(j, "worker-died"))
        if lost:
            print(f"# a worker process died: {len(lost)} unfinished replicates, {len(pending)} run again",
                  file=sys.stderr, flush=True)
    return rows


def _failed_row(job: tuple, status: str) -> dict:
    part, case, seed, engine = job
    return {"part": part if engine == "identify" else "sysid", "case": case, "seed": seed, "status": status,
            "cover": {n: None for n in FREE}, "seconds": None}


def _read_rows(files, option: str = "--rows") -> list[dict]:
    rows = []
    for f in files:
        try:
            lines = open(f, encoding="utf-8").read().splitlines()
        except OSError as e:
            print(f"{option} {f}: cannot read it ({e.strerror})", file=sys.stderr)
            raise SystemExit(2)
        for k, line in enumerate(lines):
            if line.startswith("{"):
                try:
                    rows.append(json.loads(line))
                except ValueError:
                    print(f"{option} {f}: line {k + 1} is not a progress line (JSON)", file=sys.stderr)
                    raise SystemExit(2)
    return rows


def _cell(s: dict, n: str) -> str:
    """``k/n (share, p = binomial probability, lin k')`` for parameter n of a summary row."""
    k, m = s["covered"][n], s["judged"]
    if not m:
        return "—"
    lin = s.get("covered_linear")
    return (f"{k}/{m} ({k / m:.1%}, p = {binom_p(k, m):.2g}" + (f", lin {lin[n]}" if lin else "") + ")")


def report(rows: list[dict], wall: float | None, forward_paper: float | None, args, *, cpu: float | None = None,
           linear: dict | None = None, n_resumed: int = 0) -> int:
    """Print the summary of ``rows`` (a table, or JSON with ``--json``); 1 if a target is missed."""
    add_linear_z(rows)
    summary = summarise(rows)
    miss = targets(summary)
    linear = linear or {}
    if args.json:
        print(json.dumps({"summary": summary, "wall_s": wall, "cpu_s": cpu, "forward_paper_s": forward_paper,
                          "linear_coverage": linear, "linear_draws": args.linear, "resumed_rows": n_resumed,
                          "missed": miss}, indent=2))
        return 1 if miss else 0
    if wall is None:
        print(f"# identify coverage: the {len(rows)} replicates saved in {', '.join(args.rows)}")
    else:
        print(f"# identify coverage: {args.n_paper} paper-model and {args.n_rigid} rigid-model (MuJoCo log) "
              f"replicates per case" + (f" ({args.n_sysid} through sysid)" if "sysid" in args.engines else "")
              + f", engines {args.engines}, {args.workers} workers, wall {wall:.0f} s, "
              f"CPU {cpu:.0f} s (this process and its workers)"
              + (f"; {n_resumed} replicates taken from {', '.join(args.resume)}" if n_resumed else ""))
    print()
    print("Coverage of the 95 % intervals: identify's among its ok replicates, sysid's over all (it has no "
          "status); p = two-sided binomial probability of a count this far from 95 % for a correct interval; "
          "lin = how many of the same noise draws the linearised fit at the truth (the noise model known) covers.")
    print()
    print("| part/case | n | ok | model_error | " + " | ".join(f"cov {n}" for n in FREE)
          + " | s/fit | CPU s/fit | fit / forward run |")
    print("|---|---|---|---|" + "---|" * len(FREE) + "---|---|---|")
    for key, s in summary.items():
        if not s["n"]:
            print(f"| {key} | 0 ({s['failed']} did not finish) |" + " — |" * (3 + len(FREE) + 3))
            continue
        cov = " | ".join(_cell(s, n) for n in FREE)
        ratio = (f"{s['seconds_per_fit'] / forward_paper:.0f}" if key.startswith("paper/") and forward_paper
                 and s["seconds_per_fit"] else "—")
        ok, me = ("—", "—") if key.startswith("sysid/") else (s["ok"], s["model_error"])
        cs = s["cpu_seconds_per_fit"]
        n = f"{s['n']}" + (f" (+{s['failed']} did not finish)" if s["failed"] else "")
        print(f"| {key} | {n} | {ok} | {me} | {cov} | {s['seconds_per_fit']:.2f} | "
              f"{'—' if cs is None else f'{cs:.2f}'} | {ratio} |")
    if linear:
        print()
        print(f"The linearised fit's coverage over {args.linear} fresh draws per case (seeds 1000000-): the "
              "interval construction's own coverage on this log, apart from which 50 or 200 draws were taken.")
        print()
        print("| part/case | " + " | ".join(f"lin cov {n}" for n in FREE) + " |")
        print("|---|" + "---|" * len(FREE))
        for key, c in linear.items():
            print(f"| {key} | " + " | ".join(f"{c[n]:.1%}" for n in FREE) + " |")
    print()
    print("| part/case | residual checks failed | median max CoG shift [se] | median power of the best "
          "residual test against it | max abs(z - z lin) | replicates covering otherwise than lin | "
          "peak memory a worker [MB] |")
    print("|---|---|---|---|---|---|---|")
    for key, s in summary.items():
        if not s["n"]:
            continue
        sh, pw, dz = s["cog_shift_se_median"], s["cog_detect_power_median"], s["z_minus_linear_max"]
        mem = s["max_rss_mb"]
        print(f"| {key} | {s['residual_checks_failed']} | {'—' if sh is None else f'{sh:.3g}'} | "
              f"{'—' if pw is None else f'{pw:.2g}'} | {'—' if dz is None else f'{dz:.3g}'} | "
              f"{s['cover_differs_from_linear'] if s['covered_linear'] else '—'} | "
              f"{'—' if not mem else f'{mem:.0f}'} |")
    print()
    print("| part/case | " + " | ".join(f"median 95 % half-width {n}" for n in FREE) + " |")
    print("|---|" + "---|" * len(FREE))
    for key, s in summary.items():
        if not s["n"]:
            continue
        hw = s["half_width_median"]
        print(f"| {key} | " + " | ".join("—" if hw[n] is None else f"{hw[n]:.3g}" for n in FREE) + " |")
    print()
    print("statuses: " + "; ".join(f"{k}: {s.get('statuses', {})}" for k, s in summary.items()))
    if all(k.startswith("sysid/") for k in summary) and not miss:
        print("targets: none apply (sysid's rows only)")
    else:
        print("targets: " + ("all met" if not miss else "MISSED: " + "; ".join(miss)))
    return 1 if miss else 0


if __name__ == "__main__":
    sys.exit(main())
