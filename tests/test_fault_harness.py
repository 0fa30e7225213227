"""Seeded random SIGINT / SIGTERM / SIGKILL over the whole life of compare (real processes: what is tested is
what a process does on a signal). See tests/fault_harness.py for the checks; benchmarks/bench_faults.py runs
500 trials (see TRIALS for what this short version can still find); tests/test_fault_harness_batch.py runs the sweep's and run-all's chains (a file of its own, so
that the two halves run on two test workers).

The command is the shortest compare whose output transaction is the same as a full run's: fig9 at dt
0.01 s (its log, CSV and metrics; its agreement check fails at that dt, so a finished run is a committed
'failed' result, exit 1).
"""

from __future__ import annotations

import pytest

import fault_harness as fh

#: The short version of benchmarks/bench_faults.py (500 trials over compare, a sweep, run-all and a Ray sweep):
#: 15 trials, the first 15 of the same seeded sequence the 30 of the earlier version drew. A fault that a
#: fraction p of the signal times triggers is missed with probability (1 - p)^15: found with 0.965 at p = 0.2,
#: 0.79 at p = 0.1, 0.54 at p = 0.05. What is rarer (the swallowed signal of tests/test_signal_swallowed.py:
#: 1 of 500) is the benchmark's to find; the 15 more trials bought 0.035 at p = 0.2 for about 30 s of a worker.
TRIALS = 15
CHAINS = [(fh.Chain("compare", ["compare", "--scenario", "fig9", "--dt", "0.01"]), TRIALS, 11)]


def test_random_signals_never_orphan_or_mix_a_result(tmp_path):
    fh.check_side_by_side(CHAINS, tmp_path, least=TRIALS)


def test_a_ray_sweep_interrupted_leaves_no_process_and_no_folder(tmp_path):
    """SIGINT once the local Ray instance is up: exit 130, every Ray process of it gone (its agents ignore
    SIGTERM), its temporary folder removed, and the message names only what exists."""
    import os
    import signal
    import subprocess
    import time
    import uuid
    from pathlib import Path

    marker = uuid.uuid4().hex
    env = dict(os.environ, **{fh.MARKER: marker})
    p = subprocess.Popen([fh.DIFFBOT, "sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1,0.2,0.3", "--dt", "0.01",
                          "--engine", "ray", "--workers", "1", "--out", str(tmp_path / "S")], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
    t0 = time.monotonic()
    mine = None
    while mine is None and time.monotonic() - t0 < 240 and p.poll() is None:
        for d in Path("/tmp").glob("ray-*"):
            try:
                if (d / "diffbot-driver.pid").read_text().split()[0] == str(p.pid):
                    mine = d
            except (OSError, IndexError):
                pass
        time.sleep(0.1)
    assert mine is not None, "the local Ray instance did not start"
    while time.monotonic() - t0 < 240 and p.poll() is None and len(fh.marked_processes(marker)) < 4:
        time.sleep(0.1)                   # the instance's daemons are up
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err.decode()
    assert b"Traceback" not in err
    if not (tmp_path / "S" / "sweep.csv").exists():
        assert b"sweep.csv" not in err, err.decode()
    assert not fh.wait_gone(marker, 10.0, cwd=tmp_path), "Ray processes outlived their driver"
    assert not mine.exists()


def test_a_ray_sweep_sigkilled_takes_its_local_instance_with_it(tmp_path):
    """SIGKILL once the instance's agents run (they rename themselves ``ray::DashboardAgent``, ignore SIGTERM
    and, the raylet gone, are init's children: they outlived a killed driver by minutes): with no further
    run, every process of the instance is gone and its folder removed within 20 s (the driver's watchdog).
    About 6 s of CPU (one local Ray instance)."""
    import os
    import subprocess
    import time
    import uuid
    from pathlib import Path

    marker = uuid.uuid4().hex
    env = dict(os.environ, **{fh.MARKER: marker})
    grid = "R_z=" + ",".join(f"{0.05 * k:g}" for k in range(12))     # long enough to be killed mid-sweep
    p = subprocess.Popen([fh.DIFFBOT, "sweep", "--scenario", "fig9", "--grid", grid, "--dt", "0.01", "--engine", "ray",
                          "--workers", "1", "--out", str(tmp_path / "S")], cwd=tmp_path, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)

    def agents():
        n = 0
        for pid in set(fh.marked_processes(marker)) | set(fh.processes_in_dir(tmp_path)):
            try:
                # "ray::DashboardAgent", "ray::RuntimeEnvAgent" once renamed, their scripts' paths before
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                n += b"Agent" in cmd or b"/agent" in cmd
            except OSError:
                pass
        return n

    t0 = time.monotonic()
    while time.monotonic() - t0 < 240 and p.poll() is None and agents() < 2:
        time.sleep(0.1)
    mine = [d for d in Path("/tmp").glob("ray-*") if (d / "diffbot-driver.pid").is_file() and
            (d / "diffbot-driver.pid").read_text().split()[:1] == [str(p.pid)]]
    assert p.poll() is None and agents() >= 2 and len(mine) == 1, "the local Ray instance's agents did not start"
    p.kill()
    p.communicate()
    left = fh.wait_gone(marker, 20.0, cwd=tmp_path)      # the agents' environment shows blank: their cwd
    assert not left, [Path(f"/proc/{x}/cmdline").read_bytes()[:60] for x in left if Path(f"/proc/{x}").exists()]
    assert not mine[0].exists()
