"""run.mcap from the real command line: killed, interrupted and terminated half-way."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from diffbot_mj import mcaplog

DIFFBOT = str(Path(sys.executable).with_name("diffbot"))


def start(tmp_path):
    # fig10 on MuJoCo: 80000 RK4 steps, ~10 s of wall time: long enough to interrupt.
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([DIFFBOT, "simulate", "--scenario", "fig10", "--model", "mujoco", "--out", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)


def wait_for_chunks(path: Path, proc, min_bytes=400_000, timeout=120.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > min_bytes:
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended before it could be interrupted: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.05)
    pytest.fail("no chunks written in time")


def test_sigkill_leaves_a_recoverable_file(tmp_path):
    proc = start(tmp_path)
    log = tmp_path / "run.mcap"
    wait_for_chunks(log, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    with pytest.raises(Exception):
        mcaplog.check_file(log)           # cut short: no summary, no footer
    fixed = tmp_path / "fixed.mcap"
    out = subprocess.run([DIFFBOT, "recover", str(log), str(fixed)], capture_output=True, text=True, check=True)
    assert "cut short" in out.stdout
    summary = mcaplog.check_file(fixed)   # a valid file: every message decodes, counts match statistics
    data = mcaplog.read_run(fixed)
    assert data.metadata["diffbot-mj/run"]["scenario"] == "fig10"
    assert "model.xml" in data.attachments
    assert summary["messages"] > 1000


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_leave_a_finished_file(tmp_path, sig):
    proc = start(tmp_path)
    log = tmp_path / "run.mcap"
    wait_for_chunks(log, proc)
    proc.send_signal(sig)
    rc = proc.wait(timeout=60)
    assert rc != 0
    summary = mcaplog.check_file(log)
    assert summary["messages"] > 1000
