"""Cost of the MCAP log of fig10 (80 s simulated, 1 ms grid, robots mujoco + paper + rigid).

    .venv/bin/python benchmarks/bench_mcap.py [--json out.json] [--repeat 3]

Reports, for several rates, the logging time as a ratio to a simulation time measured in
the same process, and the file size per simulated second. Two ways in:
``log_trajectories`` (a finished run, vectorised) and ``step`` (one sample at a time, as a
runner streams).

* stand-in runs (paper, rigid, rigid perturbed as "mujoco"): ratio to the time of
  ``analytic.simulate_scenario("fig10", model="rigid")``;
* the real MuJoCo run (``diffbot_mj.simulate_scenario("fig10")``, default options) with
  the analytic models: ratio to that MuJoCo simulation's own time (``--no-mujoco`` skips).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import analytic  # noqa: E402
from diffbot_mj.mcaplog import Rates, RunLogger  # noqa: E402
from test_mcap_demo import MUJOCO_GROUPS, MUJOCO_UNITS, demo_trajectories  # noqa: E402

VERSIONS = {"diffbot-mj": "bench", "mujoco": "none", "git_commit": "bench"}


def _logger(path, p, rates):
    log = RunLogger(path, params=p, scenario="fig10", dt=1e-3, rates=rates, units=MUJOCO_UNITS, versions=VERSIONS,
                    handle_signals=False)
    log.add_robot("mujoco", solid=True, groups=MUJOCO_GROUPS)
    log.add_robot("paper")
    log.add_robot("rigid")
    return log


def bench_batch(trajs, p, rates, path) -> float:
    t0 = time.perf_counter()
    with _logger(path, p, rates) as log:
        log.log_trajectories(trajs)
    return time.perf_counter() - t0


def bench_stream(trajs, p, rates, path) -> float:
    names = list(trajs)
    cols = {n: trajs[n].columns for n in names}
    data = {n: trajs[n].data.tolist() for n in names}  # a runner has Python floats at hand
    t = trajs["mujoco"].t.tolist()
    t0 = time.perf_counter()
    with _logger(path, p, rates) as log:
        for k in range(len(t)):
            log.step(t[k], {n: dict(zip(cols[n], data[n][k])) for n in names})
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--repeat", type=int, default=3, help="best of N")
    ap.add_argument("--no-stream", action="store_true", help="skip the (slower) one-sample-at-a-time runs")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the real MuJoCo run (~20 s)")
    a = ap.parse_args()
    sim = min(_timed(lambda: analytic.simulate_scenario("fig10", model="rigid")) for _ in range(a.repeat))
    trajs, p = demo_trajectories("fig10")
    t_sim = float(trajs["mujoco"].t[-1])
    cases = [("200 Hz plots (default)", Rates()), ("every sample (1 kHz)", Rates(plot_hz=None)),
             ("100 Hz plots", Rates(plot_hz=100.0)), ("50 Hz plots, 50 Hz tf", Rates(plot_hz=50.0, tf_hz=50.0))]
    results = {"scenario": "fig10", "simulated_s": t_sim, "samples": len(trajs["mujoco"].t),
               "reference_sim_s (rigid fig10)": round(sim, 3), "cases": []}
    print(f"fig10: {t_sim:.0f} s simulated, {len(trajs['mujoco'].t)} samples x 3 robots; "
          f"reference simulation (rigid) {sim:.3f} s")
    print(f"{'case':28s} {'way':7s} {'log s':>7s} {'ratio':>6s} {'MB':>7s} {'MB/sim s':>8s} {'messages':>9s}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, rates in cases:
            ways = [("batch", bench_batch)] + ([] if a.no_stream else [("stream", bench_stream)])
            for way, fn in ways:
                path = Path(tmp) / "bench.mcap"
                dt = min(fn(trajs, p, rates, path) for _ in range(a.repeat if way == "batch" else 1))
                size = path.stat().st_size
                from mcap.reader import make_reader
                with open(path, "rb") as fh:
                    n = make_reader(fh).get_summary().statistics.message_count
                row = {"case": label, "way": way, "rates": rates.__dict__, "log_s": round(dt, 3),
                       "ratio_to_sim": round(dt / sim, 2), "bytes": size,
                       "MB_per_simulated_s": round(size / 1e6 / t_sim, 4), "messages": n}
                results["cases"].append(row)
                print(f"{label:28s} {way:7s} {dt:7.3f} {dt / sim:6.2f} {size / 1e6:7.2f} "
                      f"{size / 1e6 / t_sim:8.3f} {n:9d}")
    if not a.no_mujoco:
        from test_mcap_demo import mujoco_trajectories
        t0 = time.perf_counter()
        import diffbot_mj
        diffbot_mj.simulate_scenario("fig10")
        sim_mj = time.perf_counter() - t0
        trajs, p, _ = mujoco_trajectories("fig10")
        results["mujoco_sim_s"] = round(sim_mj, 3)
        print(f"real MuJoCo run of fig10: simulation {sim_mj:.3f} s")
        with tempfile.TemporaryDirectory() as tmp:
            for way, fn in [("batch", bench_batch)] + ([] if a.no_stream else [("stream", bench_stream)]):
                path = Path(tmp) / "bench.mcap"
                dt = fn(trajs, p, Rates(), path)
                size = path.stat().st_size
                row = {"case": "MuJoCo fig10, default rates", "way": way, "log_s": round(dt, 3),
                       "ratio_to_sim": round(dt / sim_mj, 3), "bytes": size,
                       "MB_per_simulated_s": round(size / 1e6 / t_sim, 4)}
                results["cases"].append(row)
                print(f"{'MuJoCo, 200 Hz (default)':28s} {way:7s} {dt:7.3f} {dt / sim_mj:6.3f} {size / 1e6:7.2f} "
                      f"{size / 1e6 / t_sim:8.3f}")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
