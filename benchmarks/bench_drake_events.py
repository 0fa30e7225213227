"""Event verdicts on real physics at the contact law: both simulators converged in dt, a stiffness sweep.

    .venv/bin/python benchmarks/bench_drake_events.py [--json] [--t-end 0.1]

For fig9 (gear_sense +1 and -1) under physics="real" with the contact law: the prediction's first
event, each simulator's first event converged in dt (1 ms halved up to three times) at the law and
at the stiffness scales x1, 3, 10, 30, 100 (k x s, c x sqrt(s): the damping ratio stays the law's),
and the label (diffbot_mj.experiment). Prints one table per scenario and the wall time. Needs the
optional extra diffbot-mj[drake] (without it: MuJoCo only, and the table says the second opinion is
missing).
"""

from __future__ import annotations

import argparse
import json
import sys

import analytic
from analytic.limits import base_params
from diffbot_mj.experiment import event_verdict


def _fmt(e):
    return "none" if e is None else f"{e['kind']} {e['contact']} {e['t'] * 1e3:.2f} ms"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = []
    for gs in (1.0, -1.0):
        v = event_verdict(analytic.get_scenario("fig9"), base_params("real").replace(gear_sense=gs), t_end=a.t_end,
                          curve_dt=5e-4)
        v["gear_sense"] = gs
        out.append(v)
        print(f"fig9 gear_sense {gs:+g}: prediction {_fmt(v['prediction'])}; label {v['label']} ({v['note']}); "
              f"{v['wall_s']:.1f} s")
        sims = list(v["law"])
        print("| scale | " + " | ".join(sims) + " |")
        print("|---|" + "---|" * len(sims))
        print("| law (converged at dt) | " + " | ".join(
            f"{_fmt(v['law'][s]['event'])} ({'converged' if v['law'][s]['converged'] else 'NOT converged'} at "
            f"{v['law'][s]['dt'] * 1e3:g} ms)" for s in sims) + " |")
        for i, pt in enumerate(next(iter(v["stiffness_curve"].values()), [])):
            print(f"| x{pt['scale']:g} | " + " | ".join(
                f"{_fmt(v['stiffness_curve'][s][i]['event'])} "
                f"({'' if v['stiffness_curve'][s][i]['converged'] else 'NOT '}converged at "
                f"{v['stiffness_curve'][s][i]['dt'] * 1e3:g} ms)" for s in sims) + " |", flush=True)
    if a.json:
        print(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
