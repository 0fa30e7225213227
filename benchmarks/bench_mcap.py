"""Cost of the MCAP log of fig10 (80 s simulated, 1 ms grid, robots mujoco + paper + rigid), before and after.

    .venv/bin/python benchmarks/bench_mcap.py [--before ad883fc] [--repeat 3] [--json out.json]

Three writers side by side, in the same process, on the same runs:

* ``before``: the package as it was at ``--before`` (hand-written MCAP records), taken
  from git (``git archive``) into a temporary directory and imported as ``mcaplog_before``;
* ``after``: this package (``mcap.writer.Writer``; numeric rows into its chunk in bulk);
* ``after, no batch``: this package with ``batch_rows=False``: one ``Writer.add_message``
  per message (what the batch path saves).

Each is timed three ways in: ``log_trajectories`` (a finished run, vectorised: write_run),
``chunks`` (``log_arrays`` per 2000 samples, the runner's chunk: how ``diffbot simulate`` and
``compare`` stream, diffbot_mj.runlog) and ``step`` (one sample at a time, the per-sample API). Every time is printed
as a ratio to the simulation it records, measured in the same run: the real MuJoCo run
of fig10 (``diffbot_mj.simulate_scenario("fig10")``, default options), and, for the
stand-in runs, ``analytic.simulate_scenario("fig10", model="rigid")``. The target is
logging <= 0.25 x the MuJoCo simulation time. Best of ``--repeat`` for every number.
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))  # the runs to log: tests/test_mcap_demo.py

import analytic  # noqa: E402

VERSIONS = {"diffbot-mj": "bench", "mujoco": "bench", "git_commit": "bench"}


def load_before(rev: str, tmp: Path):
    """The mcaplog package at git revision ``rev``, imported as ``mcaplog_before``."""
    data = subprocess.run(["git", "-C", str(REPO), "archive", rev, "diffbot_mj/mcaplog"], capture_output=True,
                          check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(tmp, filter="data")
    (tmp / "diffbot_mj" / "mcaplog").rename(tmp / "mcaplog_before")
    sys.path.insert(0, str(tmp))
    return importlib.import_module("mcaplog_before")


def _logger(pkg, path, p, rates, trajs, **kw):
    
    log = pkg.RunLogger(path, params=p, scenario="fig10", dt=1e-3, rates=rates,
                        versions=VERSIONS, handle_signals=False, **kw)
    for n in ("mujoco", "paper", "rigid"):
        log.add_robot(n, solid=n == "mujoco",
                      columns=tuple(c for c in trajs[n].columns if c != "t"))
    return log


def bench_batch(pkg, trajs, p, rates, path, kw) -> float:
    t0 = time.perf_counter()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        log.log_trajectories(trajs)
    return time.perf_counter() - t0


def bench_stream(pkg, trajs, p, rates, path, kw) -> float:
    names = list(trajs)
    # the row a runner has: its values in column order (diffbot_mj.runlog streams so)
    data = {n: trajs[n].data[:, [j for j, c in enumerate(trajs[n].columns) if c != "t"]] for n in names}
    t = trajs["mujoco"].t.tolist()
    t0 = time.perf_counter()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        for k in range(len(t)):
            log.step(t[k], {n: data[n][k] for n in names})
    return time.perf_counter() - t0


def bench_chunks(pkg, trajs, p, rates, path, kw) -> float:
    from diffbot_mj.recording import CHUNK_STEPS

    names = list(trajs)
    n = len(trajs["mujoco"].t)
    cols = {m: [c for c in trajs[m].columns if c != "t"] for m in names}
    t0 = time.perf_counter()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        for k0 in range(0, n, CHUNK_STEPS):
            k1 = min(n, k0 + CHUNK_STEPS)
            log.log_arrays(trajs["mujoco"].t[k0:k1], {m: {c: trajs[m][c][k0:k1] for c in cols[m]} for m in names})
    return time.perf_counter() - t0


def _best(fn, n):
    return min(fn() for _ in range(n))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="ad883fc", help="git revision of the 'before' package (default ad883fc)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    ap.add_argument("--no-stream", action="store_true", help="skip the one-sample-at-a-time runs")
    ap.add_argument("--no-unbatched", action="store_true", help="skip 'after, no batch' (Writer.add_message each)")
    a = ap.parse_args()
    if a.repeat < 1:
        print(f"bench_mcap: error: --repeat {a.repeat}: must be >= 1", file=sys.stderr)
        return 2

    import diffbot_mj
    from test_mcap_demo import demo_trajectories, mujoco_trajectories

    import diffbot_mj.mcaplog as after
    from diffbot_mj.mcaplog.mcapfile import RunWriter

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before = load_before(a.before, tmp / "src")
        sim_mj = _best(lambda: _timed(lambda: diffbot_mj.simulate_scenario("fig10")), a.repeat)
        sim_rigid = _best(lambda: _timed(lambda: analytic.simulate_scenario("fig10", model="rigid")), a.repeat)
        runs = {"MuJoCo fig10": mujoco_trajectories("fig10")[:2], "stand-in fig10": demo_trajectories("fig10")}
        writers = [("before", before, {}), ("after", after, {})]
        if not a.no_unbatched:
            writers.append(("after, no batch", after, {"batch_rows": False}))
        probe = RunWriter(tmp / "probe.mcap")
        batch_ok = probe.batch
        probe.abandon()
        results = {"before": a.before, "simulation_s": {"mujoco fig10": round(sim_mj, 3),
                                                        "rigid fig10 (analytic)": round(sim_rigid, 3)},
                   "batch_path_available": batch_ok, "target": "log_s / mujoco simulation_s <= 0.25", "cases": []}
        r_new, r_old = after.Rates(), before.Rates()
        print(f"fig10, 80 s simulated at 1 ms, robots mujoco + paper + rigid, each writer's default rates "
              f"(after: plots {r_new.plot_hz:g} Hz, tf {r_new.tf_hz:g} Hz; before: plots {r_old.plot_hz:g} Hz, "
              f"tf {r_old.tf_hz:g} Hz)")
        print(f"simulation (same run, best of {a.repeat}): MuJoCo {sim_mj:.3f} s; analytic rigid {sim_rigid:.3f} s")
        print(f"{'run':15s} {'writer':16s} {'way':7s} {'log s':>7s} {'/ MuJoCo sim':>12s} {'/ before':>8s} "
              f"{'MB':>6s} {'messages':>9s}")
        ways = [("batch", bench_batch), ("chunks", bench_chunks)] + ([] if a.no_stream else [("stream", bench_stream)])
        for run_name, (trajs, p) in runs.items():
            sim_ref = sim_mj
            for way, fn in ways:
                base = None
                for label, pkg, kw in writers:
                    path = tmp / f"{label.replace(' ', '_').replace(',', '')}.mcap"
                    dt = _best(lambda: fn(pkg, trajs, p, pkg.Rates(), path, kw), a.repeat)
                    base = dt if base is None else base
                    from mcap.reader import make_reader
                    with open(path, "rb") as fh:
                        n = make_reader(fh).get_summary().statistics.message_count
                    size = path.stat().st_size
                    row = {"run": run_name, "writer": label, "way": way, "log_s": round(dt, 3),
                           "ratio_to_mujoco_sim": round(dt / sim_ref, 3), "ratio_to_before": round(dt / base, 3),
                           "ratio_to_rigid_sim": round(dt / sim_rigid, 3), "bytes": size, "messages": n}
                    results["cases"].append(row)
                    print(f"{run_name:15s} {label:16s} {way:7s} {dt:7.3f} {dt / sim_ref:12.3f} {dt / base:8.2f} "
                          f"{size / 1e6:6.2f} {n:9d}")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.exit(main())
