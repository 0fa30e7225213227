"""Drake beside MuJoCo: the paper world's order and extrapolated error, and the cost per simulated second.

    .venv/bin/python benchmarks/bench_drake.py [--study fig9,fig8,fig10,A,B,C,D] [--t-end S] [--json]
    .venv/bin/python benchmarks/bench_drake.py --cost-only

Needs the optional extra diffbot-mj[drake] (exit 2 without it).

*Study* (docs/limits.md "Drake in the paper world"): each scenario on the Drake robot at dt, dt/2 and
dt/4 (dt = 1 ms) against the rigid model: the raw error of each signal relative to its peak (contact
points in m), the ratio of successive errors (2 for a first-order method), the two-level Richardson
extrapolation 2 y(dt/2) - y(dt) and the three-level one. Steady-state cases: the final sample of
each run against analytic.steady_state(model="rigid"), relative to its magnitude.

*Cost*: the same robot (fig9, paper world), the same dt = 1 ms, 5 simulated seconds, on MuJoCo
(native plugin, rollout recorder) and on Drake (SAP), wall time per simulated second, best of 3;
printed as the ratio Drake / MuJoCo measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

import analytic
import analytic.limits
from analytic import PAPER

SIGNALS = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")
POINTS = ("x_L", "y_L", "x_P", "y_P", "x_K", "y_K")


def _drake():
    from diffbot_mj.drake_sim import DrakeMissing, require_drake

    try:
        require_drake()
    except DrakeMissing as e:
        print(f"bench_drake: {e}", file=sys.stderr)
        sys.exit(2)
    from diffbot_mj import drake_sim

    return drake_sim


def study_scenario(name: str, t_end: float | None, dt: float = 1e-3) -> dict:
    from diffbot_mj.events import richardson

    ds = _drake()
    sc = analytic.get_scenario(name)
    T = sc.t_end if t_end is None else t_end
    runs, wall = [], []
    for h in (dt, dt / 2, dt / 4):
        t0 = time.perf_counter()
        runs.append(ds.simulate_drake(sc, PAPER, dt=h, t_end=T))
        wall.append(time.perf_counter() - t0)
    p = sc.params(PAPER)
    ref = analytic.simulate(p, sc.u_L, sc.u_P, T, dt=dt, model="rigid", alpha0=sc.alpha0)
    r = richardson(runs[0], runs[1], ref, finest=runs[2])
    return {"scenario": name, "t_end": T, "dt": dt, "wall_s": wall, "errors": r,
            "stalled_at": [tr.meta["stalled_at"] for tr in runs]}


def study_case(name: str, dt: float = 1e-3) -> dict:
    from diffbot_mj.comparison import case_scenario

    ds = _drake()
    case = analytic.get_case(name)
    sc = case_scenario(case, PAPER)
    p = sc.params(PAPER)
    ss = analytic.steady_state(p, case.u_L, case.u_P, model="rigid")
    finals = []
    for h in (dt, dt / 2, dt / 4):
        tr = ds.simulate_drake(sc, PAPER, dt=h)
        finals.append({s: float(tr[s][-1]) for s in SIGNALS})
    out = {}
    for s in SIGNALS:
        scale = max(abs(ss[s]), 1e-300)
        c, f, q = (fin[s] for fin in finals)
        out[s] = {"coarse": abs(c - ss[s]) / scale, "fine": abs(f - ss[s]) / scale, "finest": abs(q - ss[s]) / scale,
                  "extrapolated": abs(2 * f - c - ss[s]) / scale,
                  "extrapolated2": abs((c - 6 * f + 8 * q) / 3 - ss[s]) / scale}
    return {"case": name, "t_end": sc.t_end, "dt": dt, "errors": out}


def cost(t_end: float = 5.0, dt: float = 1e-3, repeat: int = 3) -> dict:
    import diffbot_mj

    ds = _drake()

    def best(fn):
        b = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            b = min(b, time.perf_counter() - t0)
        return b

    mj = best(lambda: diffbot_mj.simulate_scenario("fig9", PAPER, dt=dt, t_end=t_end))
    dk = best(lambda: ds.simulate_drake("fig9", PAPER, dt=dt, t_end=t_end))
    real_mj = best(lambda: diffbot_mj.simulate_scenario("fig9", analytic.limits.base_params("real"), dt=dt,
                                                       t_end=t_end, model_kwargs={"physics": "real",
                                                                                  "contact": "law"}))
    real_dk = best(lambda: ds.simulate_drake("fig9", analytic.limits.base_params("real"), dt=dt, t_end=t_end,
                                             physics="real", contact="law"))
    return {"t_end": t_end, "dt": dt, "paper": {"mujoco_s_per_s": mj / t_end, "drake_s_per_s": dk / t_end,
                                                "ratio": dk / mj},
            "real_law": {"mujoco_s_per_s": real_mj / t_end, "drake_s_per_s": real_dk / t_end,
                         "ratio": real_dk / real_mj}}


def _table(res: dict) -> str:
    stall = res.get("stalled_at")
    lines = [f"{res.get('scenario', res.get('case'))} ({res['t_end']:g} s, dt = {res['dt'] * 1e3:g} ms)"
             + (f"; SAP stalled at dt, dt/2, dt/4 from t = {stall} s" if stall and any(x is not None for x in stall)
                else ""),
             "| signal | dt | dt/2 | dt/4 | ratio dt/(dt/2) | 2 y(dt/2) - y(dt) | three-level |",
             "|---|---|---|---|---|---|---|"]
    for s, v in res["errors"].items():
        ratio = v["coarse"] / v["fine"] if v["fine"] else math.inf
        lines.append(f"| {s} | {v['coarse']:.3g} | {v['fine']:.3g} | {v['finest']:.3g} | {ratio:.3f} | "
                     f"{v['extrapolated']:.3g} | {v['extrapolated2']:.3g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="fig9,fig8,fig10,A,B,C,D")
    ap.add_argument("--t-end", type=float, default=None, help="scenario duration [s] (default: each scenario's)")
    ap.add_argument("--cost-only", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = {"cost": cost()}
    c = out["cost"]
    print(f"cost per simulated second, fig9, dt = 1 ms: paper world MuJoCo {c['paper']['mujoco_s_per_s'] * 1e3:.1f} ms, "
          f"Drake {c['paper']['drake_s_per_s'] * 1e3:.1f} ms (x{c['paper']['ratio']:.1f}); real world, contact law: "
          f"MuJoCo {c['real_law']['mujoco_s_per_s'] * 1e3:.1f} ms, Drake {c['real_law']['drake_s_per_s'] * 1e3:.1f} ms "
          f"(x{c['real_law']['ratio']:.1f})", flush=True)
    if not a.cost_only:
        out["study"] = []
        for name in a.study.split(","):
            res = study_case(name) if name in analytic.CASES else study_scenario(name, a.t_end)
            out["study"].append(res)
            print(_table(res), flush=True)
    if a.json:
        print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
