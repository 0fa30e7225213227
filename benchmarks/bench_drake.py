"""Drake beside MuJoCo: the paper world's order and extrapolated error, and the cost per simulated second.

    .venv/bin/python benchmarks/bench_drake.py [--study fig9,fig8,fig10,A,B,C,D,mu] [--levels 2|3] [--t-end S]
                                               [--solver sap|tamsi] [--no-cost] [--json]
    .venv/bin/python benchmarks/bench_drake.py --cost-only

Needs the optional extra diffbot-mj[drake] (exit 2 without it).

*Study* (docs/limits.md "Drake in the paper world"): each scenario on the Drake robot at dt, dt/2
(and dt/4 with ``--levels 3``; dt = 1 ms) against the rigid model over the whole run: the raw error
of each signal relative to its peak (a signal zero by symmetry against what the wheel speeds give
it, as the MuJoCo comparison does; contact points in m), the ratio of successive errors (2 for a
first-order method), the two-level Richardson extrapolation 2 y(dt/2) - y(dt) and the three-level
one. The steady-state cases A-D run from rest for their settle time (56 s on the paper's numbers)
the same way. A run in which SAP stalls (drake._sim.sap_stall) is named with its stall time, and the
errors are also given over the time before the first stall. Its cost is (1 + 2 + 4) times Drake's
cost per simulated second at dt (the cost line) per simulated second of study; ``--levels 2`` is
(1 + 2) times.

``--solver tamsi`` runs the study on Drake's TAMSI solver instead of SAP (the paper world only): SAP keeps a
step's previous velocities when they would change by less than its relative tolerance (1e-6; pydrake does not
expose it), so a slow approach to a steady speed stalls it (fig8 from 16.75 s at dt/4, case A from 22.3 s at
dt); TAMSI always takes its Newton step and does not stall, the same robot, plant and drive otherwise.

*Slip boundary* (``--study mu``): fig9 at mu = 5.5 and 5.7 (paper world, 20 s, dt = 1 ms) on MuJoCo and on
Drake: the first event and the peak friction demand on a loaded wheel, beside the prediction's.

*Cost*: the same robot (fig9, paper world), the same dt = 1 ms, 5 simulated seconds, on MuJoCo
(native plugin, rollout recorder) and on Drake (SAP), wall time per simulated second, best of 3;
printed as the ratio Drake / MuJoCo measured in the same run (skipped with ``--no-cost``).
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
    from diffbot_mj.drake import DrakeMissing, require_drake

    try:
        require_drake()
    except DrakeMissing as e:
        print(f"bench_drake: {e}", file=sys.stderr)
        sys.exit(2)
    from diffbot_mj import drake as drake_sim

    return drake_sim


def _errors_before(runs, ref, t_stop: float, dt: float) -> dict:
    """The same errors over [0, t_stop): the part of a study before a SAP stall."""
    from analytic.integration_error import richardson

    n = int(t_stop / dt)
    if n < 2:
        return {}
    cut = [_head(tr, (n - 1) * f + 1) for tr, f in zip(runs, (1, 2, 4))]
    return richardson(cut[0], cut[1], _head(ref, n), finest=cut[2] if len(cut) > 2 else None)


def _rescale(errs: dict, tr, ref, p) -> dict:
    """A signal zero by symmetry (omega_B on a straight run) has no peak of its own: measure it, as the
    MuJoCo comparison does, against what the wheel speeds would give it (comparison.signal_errors)."""
    from diffbot_mj.comparison import signal_errors

    n = min(len(tr.t), len(ref.t))
    se = signal_errors(_head(tr, n), _head(ref, n), p)
    for s, e in se.items():
        if s in errs and e["peak"] and e["scale"] != e["peak"]:
            errs[s] = {k: v * e["peak"] / e["scale"] for k, v in errs[s].items()}
    return errs


def _head(tr, n: int):
    return analytic.Trajectory(tr.data[:n], tr.columns, dict(tr.meta))


def study_scenario(name, t_end: float | None, dt: float = 1e-3, levels: int = 3, solver: str = "sap") -> dict:
    """Drake at dt, dt/2 (and dt/4 with ``levels`` = 3) against the rigid model over the whole run.

    ``name`` is a scenario's name or a :class:`analytic.Scenario` (a steady-state case from rest).
    If SAP stalls in any run, the errors are also given over the time before the earliest stall
    (``errors_before_stall``), where the dt -> 0 study still means something.
    """
    from analytic.integration_error import richardson

    ds = _drake()
    sc = analytic.get_scenario(name) if isinstance(name, str) else name
    T = sc.t_end if t_end is None else t_end
    runs, wall = [], []
    for h in (dt, dt / 2, dt / 4)[:levels]:
        t0 = time.perf_counter()
        runs.append(ds.simulate_drake(sc, PAPER, dt=h, t_end=T, solver=solver))
        wall.append(time.perf_counter() - t0)
        print(f"  {sc.name} dt = {h * 1e3:g} ms: {wall[-1]:.0f} s wall, stalled_at {runs[-1].meta['stalled_at']}",
              file=sys.stderr, flush=True)
    p = sc.params(PAPER)
    ref = analytic.simulate(p, sc.u_L, sc.u_P, T, dt=dt, model="rigid", alpha0=sc.alpha0)
    r = _rescale(richardson(runs[0], runs[1], ref, finest=runs[2] if levels > 2 else None), runs[0], ref, p)
    stalls = [tr.meta["stalled_at"] for tr in runs]
    out = {"scenario": sc.name, "t_end": T, "dt": dt, "levels": levels, "solver": solver, "wall_s": wall, "errors": r,
           "stalled_at": stalls}
    if any(x is not None for x in stalls):
        t_stop = min(x for x in stalls if x is not None)
        out["errors_before_stall"] = {"t_stop": t_stop,
                                      "errors": _rescale(_errors_before(runs, ref, t_stop, dt), runs[0], ref, p)}
    return out


def study_case(name: str, dt: float = 1e-3, levels: int = 3, t_end: float | None = None, solver: str = "sap") -> dict:
    """A steady-state case from rest (its settle time, 56 s on the paper's numbers): the whole run
    against the rigid model's run from rest, as :func:`study_scenario`."""
    from diffbot_mj.comparison import case_scenario

    case = analytic.get_case(name)
    sc = case_scenario(case, PAPER)
    out = study_scenario(sc, t_end, dt, levels, solver)
    out["case"] = name
    return out


def slip_boundary(mus: tuple = (5.5, 5.7), dt: float = 1e-3) -> dict:
    """fig9 (paper world, 20 s) on Drake at each friction coefficient: its first event (the emergent events of
    MuJoCo's definition, diffbot_mj.events) and the peak friction demand on a loaded wheel, beside the
    prediction's (analytic.limits) and MuJoCo's; the boundary mu = peak / 0.999 lies in the grid interval
    where the verdict turns from slip to valid."""
    import diffbot_mj
    from analytic.limits import LIFT_FRACTION, SATURATION_FRACTION
    from diffbot_mj.events import emergent, predict_for

    ds = _drake()
    sc = analytic.get_scenario("fig9")
    rows = []
    for mu in mus:
        base = PAPER.replace(mu=mu)
        p = sc.params(base)
        pr = predict_for(sc, base, "paper")
        row = {"mu": mu, "predicted": pr.verdict(), "predicted_t": pr.first.t if pr.first else None}
        for name, tr in (("mujoco", diffbot_mj.simulate_scenario(sc, base, dt=dt)),
                         ("drake", ds.simulate_drake(sc, base, dt=dt))):
            em = emergent(tr, p)
            peak = max(float(np.max(np.where(np.asarray(tr[f"N_{k}"]) >= LIFT_FRACTION * p.m * p.g,
                                             np.asarray(tr[f"fd_{k}"]), 0.0))) for k in ("L", "P"))
            row[name] = em[0].kind if em else "valid"
            row[f"{name}_t"] = em[0].t if em else None
            row[f"{name}_contact"] = em[0].contact if em else None
            row[f"{name}_peak_demand"] = peak
            row[f"{name}_mu_boundary"] = peak / SATURATION_FRACTION
        rows.append(row)
        print(f"  mu = {mu:g}: predicted {row['predicted']} {row['predicted_t']}, MuJoCo {row['mujoco']} "
              f"{row['mujoco_t']} (peak demand {row['mujoco_peak_demand']:.4f}), Drake {row['drake']} {row['drake_t']} "
              f"(peak demand {row['drake_peak_demand']:.4f})", file=sys.stderr, flush=True)
    return {"scenario": "fig9", "dt": dt, "rows": rows}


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
    lines = [f"{res.get('scenario', res.get('case'))} ({res['t_end']:g} s, dt = {res['dt'] * 1e3:g} ms, "
             f"{res.get('solver', 'sap').upper()})"
             + (f"; SAP stalled at dt, dt/2[, dt/4] from t = {stall} s" if stall and any(x is not None for x in stall)
                else "")]
    blocks = [("whole run", res["errors"])]
    if "errors_before_stall" in res:
        blocks.append((f"before the first stall (t < {res['errors_before_stall']['t_stop']:g} s)",
                       res["errors_before_stall"]["errors"]))
    for title, errs in blocks:
        lines += [title, "| signal | dt | dt/2 | dt/4 | ratio dt/(dt/2) | ratio dt/2/(dt/4) | 2 y(dt/2) - y(dt) "
                         "| three-level |", "|---|---|---|---|---|---|---|---|"]
        for s, v in errs.items():
            ratio = v["coarse"] / v["fine"] if v["fine"] else math.inf
            q = v.get("finest")
            ratio2 = v["fine"] / q if q else math.nan
            lines.append(f"| {s} | {v['coarse']:.3g} | {v['fine']:.3g} | {q if q is None else format(q, '.3g')} | "
                         f"{ratio:.3f} | {ratio2:.3f} | {v['extrapolated']:.3g} | "
                         f"{v.get('extrapolated2', math.nan):.3g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default="fig9,fig8,fig10,A,B,C,D",
                    help="scenarios and cases (comma list), or mu: fig9's slip boundary in mu (5.5, 5.7) on "
                         "MuJoCo and Drake")
    ap.add_argument("--t-end", type=float, default=None, help="scenario duration [s] (default: each scenario's)")
    ap.add_argument("--cost-only", action="store_true")
    ap.add_argument("--no-cost", action="store_true", help="skip the cost measurement (study only)")
    ap.add_argument("--levels", type=int, default=3, choices=(2, 3),
                    help="dt, dt/2 (2) or dt, dt/2, dt/4 (3, the default)")
    ap.add_argument("--solver", default="sap", choices=("sap", "tamsi"),
                    help="Drake's discrete solver for the study: sap (what every command runs) or tamsi (the "
                         "reference that does not stall where SAP does: its Newton step is always taken)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = {}
    if not a.no_cost:
        out["cost"] = c = cost()
        print(f"cost per simulated second, fig9, dt = 1 ms: paper world MuJoCo {c['paper']['mujoco_s_per_s'] * 1e3:.1f} ms, "
          f"Drake {c['paper']['drake_s_per_s'] * 1e3:.1f} ms (x{c['paper']['ratio']:.1f}); real world, contact law: "
          f"MuJoCo {c['real_law']['mujoco_s_per_s'] * 1e3:.1f} ms, Drake {c['real_law']['drake_s_per_s'] * 1e3:.1f} ms "
              f"(x{c['real_law']['ratio']:.1f})", flush=True)
    if not a.cost_only:
        out["study"] = []
        for name in a.study.split(","):
            if name == "mu":
                out["study"].append(res := slip_boundary())
                print("| mu | predicted | MuJoCo | Drake | peak demand MuJoCo / Drake |\n|---|---|---|---|---|\n" + "\n".join(
                    f"| {r['mu']:g} | {r['predicted']} {r['predicted_t']} | {r['mujoco']} {r['mujoco_t']} | "
                    f"{r['drake']} {r['drake_t']} | {r['mujoco_peak_demand']:.4f} / {r['drake_peak_demand']:.4f} |"
                    for r in res["rows"]), flush=True)
                continue
            res = (study_case(name, levels=a.levels, t_end=a.t_end, solver=a.solver) if name in analytic.CASES
                   else study_scenario(name, a.t_end, levels=a.levels, solver=a.solver))
            out["study"].append(res)
            print(_table(res), flush=True)
    if a.json:
        print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
