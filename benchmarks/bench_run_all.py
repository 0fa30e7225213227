"""run-all end to end, with the time of each phase (issue 6's target: <= 120 s on 2 cores).

    .venv/bin/python benchmarks/bench_run_all.py [--json] [--fast]

The result is a time, not a ratio: the target is stated for this machine. Phases:
simulation (MuJoCo runs + analytic references), rendering (OSMesa), plotting
(matplotlib), logging (MCAP), report.
"""

import argparse
import json
import os
import sys
import tempfile
import time

from diffbot_mj.run_all import run_all


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with open(os.devnull, "w") as null:
            old, sys.stdout = sys.stdout, null
            try:
                rc = run_all(d, fast=args.fast)
            finally:
                sys.stdout = old
        total = time.perf_counter() - t0
        phases = json.load(open(os.path.join(d, "summary.json")))["timings_s"]
    res = {"total_s": total, "target_s": 120.0, "total_over_target": total / 120.0, "phases_s": phases,
           "exit_status": rc}
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"run-all{' --fast' if args.fast else ''}: {total:.1f} s = {total / 120:.2f} x the 120 s target "
              f"(exit {rc}); " + ", ".join(f"{k} {v:.1f} s" for k, v in phases.items() if k != "total"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
