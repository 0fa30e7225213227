"""run.mcap from the real command line: killed, interrupted and terminated half-way.

A run writes into a private temporary directory beside --out (``.OUT.tmp-PID``)
and renames it into place only when it ends; an interrupted run's files go to
``OUT.interrupted/``; a killed run's log is moved there by the next run aimed at
the same --out.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from diffbot_mj import mcaplog
from diffbot_mj.mcaplog._reader import check_file

DIFFBOT = str(Path(sys.executable).with_name("diffbot"))


def start(out: Path):
    # fig10 on MuJoCo: 80000 RK4 steps, ~10 s of wall time: long enough to interrupt.
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([DIFFBOT, "simulate", "--scenario", "fig10", "--model", "mujoco", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=out.parent)


def wait_for_chunks(path: Path, proc, min_bytes=400_000, timeout=120.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > min_bytes:
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended before it could be interrupted: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.05)
    pytest.fail("no chunks written in time")


def test_sigkill_leaves_a_recoverable_file_that_the_next_run_keeps(tmp_path):
    out = tmp_path / "out"
    proc = start(out)
    log = tmp_path / f".out.tmp-{proc.pid}" / "run.mcap"
    wait_for_chunks(log, proc)
    assert (tmp_path / "out.lock").read_text().split()[0] == str(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert not out.exists()                       # never a half-written result in --out
    # the next run aimed at the same --out takes the stale lock over and keeps the killed run's log
    nxt = subprocess.run([DIFFBOT, "simulate", "--scenario", "fig8", "--dt", "0.01", "--out", str(out)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert nxt.returncode == 0, nxt.stderr
    kept = tmp_path / "out.interrupted" / "run.mcap"
    assert kept.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.interrupted"]
    notes = json.loads((out / "manifest.json").read_text())["notes"]
    assert any("stale lock" in n for n in notes) and any("killed" in n for n in notes)
    with pytest.raises(Exception):
        check_file(kept)           # cut short: no summary, no footer
    fixed = tmp_path / "fixed.mcap"
    rec = subprocess.run([DIFFBOT, "recover", str(kept), str(fixed)], capture_output=True, text=True)
    assert rec.returncode in (0, 1), rec.stderr
    assert "cut short" in rec.stdout
    summary = check_file(fixed)   # a valid file: every message decodes, counts match statistics
    data = mcaplog.read_run(fixed)
    assert data.metadata["diffbot.run"]["scenario"] == "fig10"
    assert "model.xml" in data.attachments
    assert summary["messages"] > 1000


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_leave_a_finished_file_in_out_interrupted(tmp_path, sig):
    out = tmp_path / "out"
    proc = start(out)
    wait_for_chunks(tmp_path / f".out.tmp-{proc.pid}" / "run.mcap", proc)
    proc.send_signal(sig)
    rc = proc.wait(timeout=60)
    assert rc == 128 + sig, proc.stderr.read().decode()[-2000:]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.interrupted"]     # lock and temporaries gone
    summary = check_file(tmp_path / "out.interrupted" / "run.mcap")
    assert summary["messages"] > 1000
    man = json.loads((tmp_path / "out.interrupted" / "manifest.json").read_text())
    assert man["status"] == "interrupted"
