"""All of diffbot-mj's speed measurements in one command, as ratios measured side by side.

    .venv/bin/python benchmarks/run.py [--json] [--callgrind STEPS]

Prints one JSON object (with --json) holding at least ``plugin_steps_per_s``,
``builtin_steps_per_s``, ``callback_steps_per_s`` (RK4, 1 ms, fig9),
``rollout_speedup_2_threads`` (64 rollouts of fig9), ``floor_steps_per_s``
and ``plugin_vs_floor`` (the plugin against the same robot with recorded wheel
torques as plain motors: what any motor model must at least cost; median of
interleaved pairs), from bench_plugin.py; ``--callgrind STEPS`` adds
instructions per step of both (valgrind; ~2 min for 200 steps); and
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

    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--callgrind", type=int, default=0, metavar="STEPS",
                    help="also count instructions per step of plugin and floor over STEPS steps (0: no)")
    a = ap.parse_args()
    want_json = a.json
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        res = bench_plugin.main(["--json"] + (["--callgrind", str(a.callgrind)] if a.callgrind else []))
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
        fl = res["floor"]
        print(f"plugin / floor (recorded torques as plain motors) = {res['plugin_vs_floor']:.3f}, median of "
              f"{fl['pairs']} interleaved pairs [{fl['plugin_vs_floor_min_max'][0]:.3f}, "
              f"{fl['plugin_vs_floor_min_max'][1]:.3f}]; floor {res['floor_steps_per_s']:.0f} steps/s")
        if "callgrind" in fl:
            cg = fl["callgrind"]
            print(f"  instructions per step: plugin {cg['plugin_instructions_per_step']:.0f}, floor "
                  f"{cg['floor_instructions_per_step']:.0f}, floor / plugin = {cg['plugin_vs_floor_instructions']:.3f}")
        print("targets met: " + ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in res["targets_met"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
