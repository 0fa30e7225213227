"""Random-signal fault injection at scale: SIGINT, SIGTERM or SIGKILL at a uniformly random time over the whole
life of compare, run-all --only fig9 and a sweep (the Ray engine too, unless --no-ray), checked after every
trial (tests/fault_harness.py says what is checked).

    .venv/bin/python benchmarks/bench_faults.py [--trials 500] [--seed 1] [--no-ray] [--json]

The trials are split over the chains in proportion to --share; the chains run side by side. Prints the
outcomes of each chain and every failure; exit 1 if any trial found an orphaned or mixed output, a stray
process, a wrong exit code, a traceback or a hang. The load average is recorded (a loaded machine stretches
every run, not the outcomes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import fault_harness as fh  # noqa: E402


def chains(ray: bool) -> list[tuple[fh.Chain, float]]:
    out = [
        (fh.Chain("compare", ["compare", "--scenario", "fig9", "--dt", "0.01"]), 0.4),
        (fh.Chain("sweep", ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1", "--dt", "0.01", "--t-end", "0.1",
                            "--threads", "1", "--chunk", "1"], manifest="sweep.manifest.json"), 0.35),
        (fh.Chain("run-all", ["run-all", "--only", "fig9", "--fast"]), 0.15),
    ]
    if ray:
        out.append((fh.Chain("sweep-ray", ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1", "--dt", "0.01",
                                           "--t-end", "0.1", "--engine", "ray", "--workers", "1"],
                             manifest="sweep.manifest.json"), 0.1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=500, help="trials in all (default 500)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-ray", action="store_true", help="leave out the Ray sweep chain")
    ap.add_argument("--remeasure-every", type=int, default=10, metavar="N",
                    help="measure each command's clean running time again before every N trials (default 10; 0: "
                         "only at the start): the signals are spread over the life as it is now, not at the start")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if args.remeasure_every < 0:
        print(f"bench_faults: --remeasure-every {args.remeasure_every}: must be >= 0 (0: measure the life once)",
              file=sys.stderr)
        return 2
    todo = chains(not args.no_ray)
    total_share = sum(s for _, s in todo)
    counts = [max(1, round(args.trials * s / total_share)) for _, s in todo]
    counts[0] += args.trials - sum(counts)
    t0 = time.monotonic()
    errors: list[str] = []
    with tempfile.TemporaryDirectory(prefix="bench-faults-") as tmp:
        def one(ch, n, seed):
            try:
                work = Path(tmp) / ch.name
                work.mkdir()
                fh.run_chain(ch, work, n, seed, remeasure_every=args.remeasure_every)
            except Exception as e:   # noqa: BLE001 - reported with the chain's name
                errors.append(f"{ch.name}: {e!r}")

        threads = [threading.Thread(target=one, args=(ch, n, args.seed + i))
                   for i, ((ch, _), n) in enumerate(zip(todo, counts))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    res = {"trials": sum(sum(ch.outcomes.values()) for ch, _ in todo), "seconds": time.monotonic() - t0,
           "load_average": os.getloadavg(), "errors": errors,
           "chains": {ch.name: {"clean_run_s": ch.life_s, "clean_exit": ch.rc_clean, "outcomes": dict(ch.outcomes),
                                "failures": ch.failures} for ch, _ in todo}}
    res["failures"] = sum(len(c["failures"]) for c in res["chains"].values()) + len(errors)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for name, c in res["chains"].items():
            print(f"{name}: clean run {c['clean_run_s']:.1f} s (exit {c['clean_exit']}); outcomes {c['outcomes']}")
            for f in c["failures"]:
                print(f"  FAIL {f}")
        for e in errors:
            print(f"  ERROR {e}")
        print(f"{res['trials']} trials in {res['seconds']:.0f} s (load average {res['load_average'][0]:.1f}): "
              f"{res['failures']} failure(s)")
    return 1 if res["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
