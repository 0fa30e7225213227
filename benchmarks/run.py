"""All of diffbot-mj's speed measurements in one command, as ratios measured side by side.

    .venv/bin/python benchmarks/run.py [--json]

Prints one JSON object (with --json) holding at least ``plugin_steps_per_s``,
``builtin_steps_per_s``, ``callback_steps_per_s`` (RK4, 1 ms, fig9) and
``rollout_speedup_2_threads`` (64 rollouts of fig9), from bench_plugin.py; and
the analytic exact-ZOH vs solve_ivp ratio from bench_analytic.py. The
separate scripts give more detail: bench_motor.py (callback vs builtin,
RK4 and implicitfast), bench_mcap.py (logging overhead), bench_run_all.py
(the main job end to end). Run on a quiet machine: other processes on the
2 cores distort the thread scaling most (the load average is recorded).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main() -> int:
    import bench_plugin  # noqa: E402

    want_json = "--json" in sys.argv[1:]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        res = bench_plugin.main(["--json"])
    an = subprocess.run([sys.executable, str(HERE / "bench_analytic.py"), "--json"], capture_output=True, text=True,
                        check=True)
    res["analytic"] = json.loads(an.stdout)
    res["analytic_zoh_speedup_vs_solve_ivp"] = res["analytic"]["fig8"]["speedup"]
    res["loadavg_1min_end"] = os.getloadavg()[0]
    if want_json:
        print(json.dumps(res, indent=2))
    else:
        print(f"plugin {res['plugin_steps_per_s']:.0f} steps/s = {res['ratio_plugin_vs_builtin']:.3f} x builtin "
              f"dcmotor ({res['builtin_steps_per_s']:.0f}), {res['ratio_plugin_vs_callback']:.2f} x callback motor "
              f"({res['callback_steps_per_s']:.0f}); rollout 2 threads = {res['rollout_speedup_2_threads']:.2f} x 1 "
              f"thread; analytic exact ZOH = {res['analytic_zoh_speedup_vs_solve_ivp']:.1f} x solve_ivp")
        print("targets met: " + ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in res["targets_met"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
