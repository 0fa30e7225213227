"""A real `diffbot sweep` process killed with SIGKILL, then resumed: no gaps, no duplicates, equal rows."""

import json
import os
import signal
import subprocess
import sys
import time

from diffbot_mj.cli import main

# 16 points of ~0.1 s each on one thread: the kill lands after the third point, well before the end
ARGS = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1,0.2,0.4", "--grid", "l_T=0,0.01,0.02,0.03",
        "--t-end", "2", "--chunk", "1", "--threads", "1"]


def _rows(path):
    return path.read_text().splitlines() if path.exists() else []


def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path, capsys):
    out = tmp_path / "S"
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    proc = subprocess.Popen([sys.executable, "-m", "diffbot_mj", *ARGS, "--out", str(out)], cwd=tmp_path,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while len(_rows(out / "sweep.csv")) < 1 + 3 and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.005)
    assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read().decode()}"
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    proc.stderr.close()
    killed = _rows(out / "sweep.csv")
    assert 4 <= len(killed) < 17
    assert json.loads((out / "sweep.manifest.json").read_text())["status"] == "running"
    assert (tmp_path / "S.lock").read_text().split()[0] == str(proc.pid)     # stale: its owner is dead

    capsys.readouterr()
    assert main([*ARGS, "--out", str(out), "--resume"]) == 0
    cap = capsys.readouterr()
    assert f"took over the stale lock {tmp_path / 'S.lock'} of PID {proc.pid}" in cap.err
    resumed = _rows(out / "sweep.csv")
    assert resumed[:len(killed) - 1] == killed[:-1]        # rows already done are kept, not redone
    ref = tmp_path / "ref"
    assert main([*ARGS, "--out", str(ref)]) == 0
    assert resumed == _rows(ref / "sweep.csv")
    idx = [r.split(",")[0] for r in resumed[1:]]
    assert idx == [str(i) for i in range(16)]
    man = json.loads((out / "sweep.manifest.json").read_text())
    assert man["status"] == "complete" and man["verdict"] == "ok"
    assert man["resumed_from"] >= 2
    assert [h["resumed_from"] for h in man["history"]] == [0, man["resumed_from"]]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S", "ref"]


def test_sigterm_stops_cleanly_with_128_plus_n_and_resume_finishes(tmp_path, capsys):
    out = tmp_path / "S"
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    proc = subprocess.Popen([sys.executable, "-m", "diffbot_mj", *ARGS, "--out", str(out)], cwd=tmp_path,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while len(_rows(out / "sweep.csv")) < 1 + 2 and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.005)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "interrupted by SIGTERM" in err and "--resume" in err and "Traceback" not in err
    assert not (tmp_path / "S.lock").exists()
    assert main([*ARGS, "--out", str(out), "--resume"]) == 0
    idx = [r.split(",")[0] for r in _rows(out / "sweep.csv")[1:]]
    assert idx == [str(i) for i in range(16)]


def test_a_sweep_killed_before_its_manifest_leaves_no_interrupted_folder(tmp_path, capsys):
    """SIGKILL between the CSV's header and the first manifest (found by benchmarks/bench_faults.py): the next
    --overwrite run used to keep that folder as S.interrupted without sweep.manifest.json."""
    out = tmp_path / "S"
    short = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1", "--dt", "0.01", "--t-end", "0.1", "--threads", "1"]
    assert main([*short, "--out", str(out)]) == 0
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()                                                           # a PID that no longer runs
    killed = tmp_path / f".S.tmp-{dead.pid}"
    killed.mkdir()
    (killed / "sweep.csv").write_text((out / "sweep.csv").read_text().splitlines()[0] + "\n")
    capsys.readouterr()
    assert main([*short, "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S"]
    assert "was killed before it finished" not in capsys.readouterr().err


def test_a_killed_sweeps_rows_are_kept_as_interrupted_and_its_other_leftovers_removed(tmp_path, capsys):
    """The companion of the case above, which the fault harness reached only when a random SIGKILL landed
    mid-sweep: a dead sweep's folder with its manifest and rows becomes S.interrupted (the note names it), a stray
    file of the temporary name is removed, and a live process's folder is left alone."""
    out = tmp_path / "S"
    short = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1", "--dt", "0.01", "--t-end", "0.1", "--threads", "1"]
    assert main([*short, "--out", str(out)]) == 0
    dead = [subprocess.Popen([sys.executable, "-c", "pass"]) for _ in range(2)]
    for d in dead:
        d.wait()                                                          # PIDs that no longer run
    killed = tmp_path / f".S.tmp-{dead[0].pid}"
    killed.mkdir()
    for name in ("sweep.csv", "sweep.manifest.json"):
        (killed / name).write_bytes((out / name).read_bytes())
    stray = tmp_path / f".S.tmp-{dead[1].pid}"
    stray.write_text("not a folder")
    live = tmp_path / f".S.tmp-{os.getppid()}"                            # a running process's (this one's parent)
    live.mkdir()
    capsys.readouterr()
    assert main([*short, "--out", str(out), "--overwrite"]) == 0
    err = capsys.readouterr().err
    intr = tmp_path / "S.interrupted"
    assert f"a sweep (PID {dead[0].pid}) was killed before it finished; its rows are kept in {intr}" in err, err
    assert (intr / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()
    assert (intr / "sweep.manifest.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["S", "S.interrupted", live.name])
