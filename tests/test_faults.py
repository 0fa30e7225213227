"""Faults a run must survive: two runs on one --out, signals early in a run, read-only and full filesystems.

Each leaves --out holding the previous complete result or the new complete one,
never a mix, and nothing beside it but ``OUT.lock`` (while running) and
``OUT.interrupted/``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

DIFFBOT = str(Path(sys.executable).with_name("diffbot"))
LONG = ["simulate", "--scenario", "fig10", "--model", "mujoco"]          # ~10 s of wall time
QUICK = ["simulate", "--scenario", "fig9", "--dt", "0.01"]                # analytic, < 1 s


def _start(argv, cwd):
    return subprocess.Popen([DIFFBOT, *argv], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)


def _wait_for(path: Path, proc, timeout=60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists():
            return
        if proc.poll() is not None:
            pytest.fail(f"ended before {path} appeared: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.01)
    pytest.fail(f"{path} did not appear")


def test_two_runs_on_one_out_the_second_is_refused_naming_the_pid(tmp_path):
    first = _start(LONG + ["--out", "C"], tmp_path)
    try:
        _wait_for(tmp_path / "C.lock", first)
        second = subprocess.run([DIFFBOT, "simulate", "--scenario", "fig8", "--model", "mujoco", "--out", "C"],
                                cwd=tmp_path, capture_output=True, text=True)
        assert second.returncode == 2
        assert f"another run (PID {first.pid}) is writing it" in second.stderr
        assert "Traceback" not in second.stderr
    finally:
        first.send_signal(signal.SIGTERM)
        first.wait(timeout=60)
    assert first.returncode == 128 + signal.SIGTERM
    assert sorted(p.name for p in tmp_path.iterdir()) == ["C.interrupted"]


@pytest.fixture(scope="module")
def previous(tmp_path_factory) -> Path:
    """One complete result of QUICK, made once; each test copies it as the previous result of its --out."""
    work = tmp_path_factory.mktemp("previous")
    r = subprocess.run([DIFFBOT, *QUICK, "--out", "R"], cwd=work, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return work / "R"


def test_a_second_run_does_not_touch_the_first_runs_complete_result(tmp_path, previous):
    shutil.copytree(previous, tmp_path / "R")
    before = (tmp_path / "R" / "trajectory.csv").read_bytes()
    r = subprocess.run([DIFFBOT, *QUICK, "--set", "R_z=0", "--out", "R"], cwd=tmp_path, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "holds earlier results" in r.stderr
    assert (tmp_path / "R" / "trajectory.csv").read_bytes() == before
    r = subprocess.run([DIFFBOT, *QUICK, "--set", "R_z=0", "--out", "R", "--overwrite"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "R" / "trajectory.csv").read_bytes() != before
    man = json.loads((tmp_path / "R" / "manifest.json").read_text())
    assert man["status"] == "complete" and man["params"]["R_z"] == 0.0
    assert man["command"][1:] == [*QUICK, "--set", "R_z=0", "--out", "R", "--overwrite"]
    assert {"mujoco", "numpy", "diffbot-mj"} <= set(man["versions"]) and man["start"] <= man["end"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_early_in_the_run_keeps_the_previous_result(tmp_path, sig, previous):
    """The signal lands while the analytic references are computed, before MuJoCo steps."""
    shutil.copytree(previous, tmp_path / "R")
    before = (tmp_path / "R" / "trajectory.csv").read_bytes()
    proc = _start(LONG + ["--out", "R", "--overwrite"], tmp_path)
    _wait_for(tmp_path / "R.lock", proc)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    assert proc.returncode == 128 + sig, proc.stderr.read().decode()
    assert (tmp_path / "R" / "trajectory.csv").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R", "R.interrupted"]
    man = json.loads((tmp_path / "R.interrupted" / "manifest.json").read_text())
    assert man["status"] == "interrupted"


@contextmanager
def _tmpfs(path: Path, size: str, readonly: bool = False):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                       text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode}): needs root and CAP_SYS_ADMIN")
    try:
        if readonly:
            subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True)
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_read_only_filesystem_is_a_named_error(tmp_path):
    with _tmpfs(tmp_path / "ro", "1m", readonly=True) as ro:
        r = subprocess.run([DIFFBOT, *QUICK, "--out", str(ro / "x")], cwd=tmp_path, capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "Read-only file system" in r.stderr and "Traceback" not in r.stderr
        assert list(ro.iterdir()) == []


def test_full_filesystem_is_a_named_error_and_leaves_no_half_result(tmp_path):
    # fig9 at 1 ms: trajectory.csv is ~7 MB, the disk 512 kB
    with _tmpfs(tmp_path / "full", "512k") as full:
        r = subprocess.run([DIFFBOT, "simulate", "--scenario", "fig9", "--out", str(full / "x")], cwd=tmp_path,
                           capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "No space left on device" in r.stderr and "Traceback" not in r.stderr
        names = sorted(p.name for p in full.iterdir())
        assert "x" not in names                      # never a half-written --out
        assert set(names) <= {"x.interrupted"}       # what it wrote, for inspection; no lock, no temporaries


def test_a_signal_while_the_transaction_opens_still_ends_in_out_interrupted(tmp_path, monkeypatch):
    """The window between taking OUT.lock and making the temporary folder (where a subprocess test
    once landed its SIGTERM): the signal is held until both exist, then ends the run as any other."""
    from diffbot_mj import errors, outdir

    real = outdir.OutputLock.acquire

    def acquire_then_signal(self):
        got = real(self)
        errors.deliver_signal(signal.SIGTERM)      # arrives right after the lock file exists
        return got

    monkeypatch.setattr(outdir.OutputLock, "acquire", acquire_then_signal)
    ran = []
    with pytest.raises(errors.Interrupted):
        with outdir.OutputDir(tmp_path / "R", overwrite=True):
            ran.append(True)
    assert not ran                                   # the run itself never started
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R.interrupted"]     # lock released, nothing else
    man = json.loads((tmp_path / "R.interrupted" / "manifest.json").read_text())
    assert man["status"] == "interrupted"
