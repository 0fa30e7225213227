"""Cost of the MCAP log of fig10 (80 s simulated, 1 ms grid, robots mujoco + paper + rigid), before and after.

    .venv/bin/python benchmarks/bench_mcap.py [--before 05fbdad] [--repeat 3] [--json out.json]

Two writers side by side, in the same process, on the same runs:

* ``before``: the package as it was at ``--before``, taken from git (``git archive``) into a
  temporary directory and imported as ``diffbot_mj.mcaplog_before`` (the default, 05fbdad, is the
  last one that reached into ``mcap.writer.Writer``'s private chunk builder and statistics);
* ``after``: this package (``mcap.records`` written by ``RunWriter``, public APIs only).

Each is timed two or three ways in: ``log_trajectories`` (a finished run, vectorised: write_run),
``chunks`` (``log_arrays`` per 2000 samples, the runner's chunk: how ``diffbot simulate`` and
``compare`` stream, diffbot_mj.outputs) and ``step`` (one sample at a time, the per-sample API). Every time is
CPU time of this process (``time.process_time``: a busy machine stretches wall times more than CPU times;
the writers take turns within each repeat), printed
as a ratio to the simulation it records, measured in the same run: the real MuJoCo run
of fig10 (``diffbot_mj.simulate_scenario("fig10")``, default options), and, for the
stand-in runs, ``analytic.simulate_scenario("fig10", model="rigid")``. The target is
logging <= 0.25 x the MuJoCo simulation time. Best of ``--repeat`` for every number. The
message count of both files is printed (read by mcap's reader) and whether their bytes are equal.
"""

from __future__ import annotations

import argparse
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
    """The mcaplog package at git revision ``rev``, imported as ``diffbot_mj.mcaplog_before`` (its relative
    imports of ``diffbot_mj``'s modules resolve to this tree's)."""
    import importlib.util

    data = subprocess.run(["git", "-C", str(REPO), "archive", rev, "diffbot_mj/mcaplog"], capture_output=True,
                          check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(tmp, filter="data")
    pkg = tmp / "diffbot_mj" / "mcaplog"
    name = "diffbot_mj.mcaplog_before"
    spec = importlib.util.spec_from_file_location(name, pkg / "__init__.py", submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _logger(pkg, path, p, rates, trajs, **kw):
    # a fixed creation time: the two writers' files can be compared byte for byte
    log = pkg.RunLogger(path, params=p, scenario="fig10", dt=1e-3, rates=rates, meta={"created_utc": "bench"},
                        versions=VERSIONS, handle_signals=False, **kw)
    for n in ("mujoco", "paper", "rigid"):
        log.add_robot(n, solid=n == "mujoco",
                      columns=tuple(c for c in trajs[n].columns if c != "t"))
    return log


def bench_batch(pkg, trajs, p, rates, path, kw) -> float:
    t0 = time.process_time()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        log.log_trajectories(trajs)
    return time.process_time() - t0


def bench_stream(pkg, trajs, p, rates, path, kw) -> float:
    names = list(trajs)
    # the row a runner has: its values in column order (diffbot_mj.outputs streams so)
    data = {n: trajs[n].data[:, [j for j, c in enumerate(trajs[n].columns) if c != "t"]] for n in names}
    t = trajs["mujoco"].t.tolist()
    t0 = time.process_time()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        for k in range(len(t)):
            log.step(t[k], {n: data[n][k] for n in names})
    return time.process_time() - t0


def bench_chunks(pkg, trajs, p, rates, path, kw) -> float:
    from diffbot_mj.simulation import CHUNK_STEPS

    names = list(trajs)
    n = len(trajs["mujoco"].t)
    cols = {m: [c for c in trajs[m].columns if c != "t"] for m in names}
    t0 = time.process_time()
    with _logger(pkg, path, p, rates, trajs, **kw) as log:
        for k0 in range(0, n, CHUNK_STEPS):
            k1 = min(n, k0 + CHUNK_STEPS)
            log.log_arrays(trajs["mujoco"].t[k0:k1], {m: {c: trajs[m][c][k0:k1] for c in cols[m]} for m in names})
    return time.process_time() - t0


def writer_add_message_s(path: Path) -> tuple[float, int]:
    """CPU time of ``mcap.writer.Writer.add_message`` for every message of ``path`` (read first, not timed)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(path, "rb") as fh:
        msgs = [(m.channel_id, m.log_time, m.data) for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    w = Writer(io.BytesIO(), chunk_size=1 << 62)
    w.start()
    sid = w.register_schema("bench", "protobuf", b"")
    for cid in sorted({c for c, _, _ in msgs}):
        while w.register_channel(f"/{cid}", "protobuf", sid) < cid:
            pass
    t0 = time.process_time()
    for cid, t, data in msgs:
        w.add_message(cid, t, data, t)
    return time.process_time() - t0, len(msgs)


def _best(fn, n):
    return min(fn() for _ in range(n))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="05fbdad", help="git revision of the 'before' package (default 05fbdad)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    ap.add_argument("--no-stream", action="store_true", help="skip the one-sample-at-a-time runs")
    a = ap.parse_args()
    if a.repeat < 1:
        print(f"bench_mcap: error: --repeat {a.repeat}: must be >= 1", file=sys.stderr)
        return 2

    import diffbot_mj
    from test_mcap_demo import demo_trajectories, mujoco_trajectories

    import diffbot_mj.mcaplog as after

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before = load_before(a.before, tmp / "src")
        sim_mj = _best(lambda: _timed(lambda: diffbot_mj.simulate_scenario("fig10")), a.repeat)
        sim_rigid = _best(lambda: _timed(lambda: analytic.simulate_scenario("fig10", model="rigid")), a.repeat)
        runs = {"MuJoCo fig10": mujoco_trajectories("fig10")[:2], "stand-in fig10": demo_trajectories("fig10")}
        writers = [("before", before, {}), ("after", after, {})]
        results = {"before": a.before, "simulation_s": {"mujoco fig10": round(sim_mj, 3),
                                                        "rigid fig10 (analytic)": round(sim_rigid, 3)},
                   "clock": "process_time", "target": "log_s / mujoco simulation_s <= 0.25", "cases": []}
        r_new, r_old = after.Rates(), before.Rates()
        print(f"fig10, 80 s simulated at 1 ms, robots mujoco + paper + rigid, each writer's default rates "
              f"(after: plots {r_new.plot_hz:g} Hz, tf {r_new.tf_hz:g} Hz; before: plots {r_old.plot_hz:g} Hz, "
              f"tf {r_old.tf_hz:g} Hz)")
        print(f"simulation (same run, best of {a.repeat}): MuJoCo {sim_mj:.3f} s; analytic rigid {sim_rigid:.3f} s")
        print(f"{'run':15s} {'writer':16s} {'way':7s} {'log s':>7s} {'/ MuJoCo sim':>12s} {'/ before':>8s} "
              f"{'MB':>6s} {'messages':>9s} {'= before':>8s}")
        ways = [("batch", bench_batch), ("chunks", bench_chunks)] + ([] if a.no_stream else [("stream", bench_stream)])
        for run_name, (trajs, p) in runs.items():
            sim_ref = sim_mj
            for way, fn in ways:
                base = first = None
                paths = {label: tmp / f"{label.replace(' ', '_').replace(',', '')}.mcap" for label, _, _ in writers}
                # the writers take turns, repeat after repeat: a change in the machine's load meets both
                best = {label: fn(pkg, trajs, p, pkg.Rates(), paths[label], kw) for label, pkg, kw in writers}
                for _ in range(a.repeat - 1):
                    for label, pkg, kw in writers:
                        best[label] = min(best[label], fn(pkg, trajs, p, pkg.Rates(), paths[label], kw))
                for label, pkg, kw in writers:
                    path = paths[label]
                    dt = best[label]
                    base = dt if base is None else base
                    from mcap.reader import make_reader
                    with open(path, "rb") as fh:
                        n = make_reader(fh).get_summary().statistics.message_count
                    size = path.stat().st_size
                    same = None if first is None else path.read_bytes() == first
                    first = path.read_bytes() if first is None else first
                    row = {"run": run_name, "writer": label, "way": way, "log_s": round(dt, 3),
                           "ratio_to_mujoco_sim": round(dt / sim_ref, 3), "ratio_to_before": round(dt / base, 3),
                           "ratio_to_rigid_sim": round(dt / sim_rigid, 3), "bytes": size, "messages": n,
                           "same_bytes_as_before": same}
                    results["cases"].append(row)
                    print(f"{run_name:15s} {label:16s} {way:7s} {dt:7.3f} {dt / sim_ref:12.3f} {dt / base:8.2f} "
                          f"{size / 1e6:6.2f} {n:9d} {'' if same is None else ('yes' if same else 'no'):>8s}")
        # what the public mcap.writer.Writer would cost: the last "after" file's messages through add_message
        w_s, n_w = writer_add_message_s(path)
        results["mcap_writer_add_message"] = {"messages": n_w, "s": round(w_s, 3), "us_per_message": round(w_s / n_w * 1e6, 2),
                                              "ratio_to_mujoco_sim": round(w_s / sim_mj, 3)}
        print(f"mcap.writer.Writer.add_message alone for the {n_w} messages of the last file: {w_s:.3f} s "
              f"({w_s / n_w * 1e6:.2f} us a message, {w_s / sim_mj:.3f} x the MuJoCo simulation)")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


def _timed(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


if __name__ == "__main__":
    sys.exit(main())
