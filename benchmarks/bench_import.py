"""What the ``mujoco.plugins`` entry point adds to ``import mujoco``, measured side by side.

    .venv/bin/python benchmarks/bench_import.py [--pairs 15] [--json]

Each pair starts two fresh interpreters that run ``import mujoco``: one with the
entry point on (it loads ``libdiffbot_dcmotor.so``, see diffbot_mj.native.register),
one with ``DIFFBOT_DCMOTOR_AUTOLOAD=0``; the order alternates. Prints the median
wall time of each and their ratio (on / off), and the median difference in ms.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

CODE = "import time; t = time.perf_counter(); import mujoco; print(time.perf_counter() - t)"


def once(autoload: bool) -> float:
    env = dict(os.environ, DIFFBOT_DCMOTOR_AUTOLOAD="1" if autoload else "0")
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, env=env, check=True)
    return float(out.stdout.strip())


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    once(True), once(False)                       # warm the page cache
    on, off = [], []
    for k in range(a.pairs):
        for flag in ((True, False) if k % 2 == 0 else (False, True)):
            (on if flag else off).append(once(flag))
    res = {"import_mujoco_s_autoload": statistics.median(on), "import_mujoco_s_plain": statistics.median(off),
           "entry_point_ratio": statistics.median(on) / statistics.median(off),
           "entry_point_added_ms": 1e3 * statistics.median([x - y for x, y in zip(on, off)]),
           "pairs": a.pairs, "loadavg": os.getloadavg()[0], "when": time.strftime("%Y-%m-%dT%H:%M:%S")}
    print(json.dumps(res, indent=None if a.json else 2))
    return res


if __name__ == "__main__":
    main()
