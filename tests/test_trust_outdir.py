"""The output transaction against data loss: nested and symlinked --out, inputs inside OUT, a signal or a
failed manifest at the moment of commit, stdout that cannot be written, recover onto non-files.

In-process (``diffbot_mj.cli.main``) with the analytic fig9 at dt 0.01 s (a fraction of a second); a real
process only where the behaviour is the process's own (a closed pipe, an early signal).
"""

from __future__ import annotations

import errno
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from diffbot_mj import errors, outdir
from diffbot_mj.outdir import _transaction as outdir_transaction
from diffbot_mj.cli import main

QUICK = ["simulate", "--scenario", "fig9", "--dt", "0.01"]
DIFFBOT = str(Path(sys.executable).with_name("diffbot"))


def _run(argv, capsys=None):
    rc = main(list(argv))
    err = capsys.readouterr().err if capsys is not None else ""
    return rc, err


def _tree(p: Path) -> dict:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


@pytest.fixture
def result(tmp_path):
    """A complete earlier result R (simulate's trajectory.csv, run.mcap, manifest.json)."""
    assert main([*QUICK, "--out", str(tmp_path / "R")]) == 0
    return tmp_path / "R"


# ---------------------------------------------------------------------------- nested outputs


def test_an_out_inside_another_runs_output_is_refused(result, capsys):
    before = _tree(result)
    rc, err = _run([*QUICK, "--out", str(result / "sub")], capsys)
    assert rc == 2 and f"is inside {result}" in err and "manifest.json" in err
    assert _tree(result) == before


def test_an_out_inside_a_running_output_is_refused(tmp_path, capsys):
    outer = outdir.OutputLock(tmp_path / "R").acquire()       # a live run (this process) writing R
    try:
        rc, err = _run([*QUICK, "--out", str(tmp_path / "R" / "sub")], capsys)
    finally:
        outer.release()
    assert rc == 2 and "R.lock" in err
    assert not (tmp_path / "R").exists()


def test_replacing_a_folder_around_a_running_output_is_refused(result, capsys):
    before = _tree(result)
    inner = outdir.OutputLock(result / "sub").acquire()        # a live run writing R/sub
    try:
        rc, err = _run([*QUICK, "--overwrite", "--out", str(result)], capsys)
    finally:
        inner.release()
    assert rc == 2 and "sub.lock" in err
    assert _tree(result) == before


def test_replacing_a_folder_around_another_output_is_refused(result, tmp_path, capsys):
    assert main([*QUICK, "--out", str(tmp_path / "S")]) == 0
    os.rename(tmp_path / "S", result / "S")                   # another complete result moved inside R
    before = _tree(result)
    rc, err = _run([*QUICK, "--overwrite", "--out", str(result)], capsys)
    assert rc == 2 and str(result / "S") in err
    assert _tree(result) == before


# ---------------------------------------------------------------------------- symlinks


def test_a_symlinked_out_is_refused_naming_its_target(result, tmp_path, capsys):
    link = tmp_path / "O"
    link.symlink_to(result)
    before = _tree(result)
    rc, err = _run([*QUICK, "--overwrite", "--out", str(link)], capsys)
    assert rc == 2 and "symbolic link" in err and os.path.realpath(result) in err
    assert link.is_symlink() and _tree(result) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["O", "R"]           # no .O.tmp-*, no lock


def test_a_dangling_symlinked_out_is_refused(tmp_path, capsys):
    (tmp_path / "O").symlink_to(tmp_path / "nowhere")
    rc, err = _run([*QUICK, "--out", str(tmp_path / "O")], capsys)
    assert rc == 2 and "symbolic link" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["O"]


def test_a_temporary_name_that_is_a_symlink_is_removed_never_followed(result, tmp_path):
    # a stray .O.tmp-PID link (of a dead PID) beside O: the next run removes the link, not its target
    before = _tree(result)
    (tmp_path / ".O.tmp-999999").symlink_to(result)
    assert main([*QUICK, "--out", str(tmp_path / "O")]) == 0
    assert _tree(result) == before
    assert not (tmp_path / "O.interrupted").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["O", "R"]


def test_an_out_interrupted_that_is_not_a_folder_is_refused_up_front(tmp_path, capsys):
    (tmp_path / "O.interrupted").write_text("mine")
    rc, err = _run([*QUICK, "--out", str(tmp_path / "O")], capsys)
    assert rc == 2 and "O.interrupted" in err
    assert (tmp_path / "O.interrupted").read_text() == "mine"


# ---------------------------------------------------------------------------- inputs inside OUT


def test_params_inside_out_is_refused_before_anything_moves(result, capsys):
    (result / "my.toml").write_text("R = 2.5\n")
    before = _tree(result)
    rc, err = _run([*QUICK, "--params", str(result / "my.toml"), "--overwrite", "--out", str(result)], capsys)
    assert rc == 2 and "my.toml" in err and "inside" in err
    assert _tree(result) == before


def test_identify_log_inside_out_is_refused_before_anything_moves(result, capsys):
    before = _tree(result)
    rc, err = _run(["identify", "--log", str(result / "trajectory.csv"), "--free", "R", "--overwrite", "--out", str(result)],
                   capsys)
    assert rc == 2 and "trajectory.csv" in err and "inside" in err
    assert _tree(result) == before


def test_an_input_inside_out_interrupted_is_refused(tmp_path, capsys):
    (tmp_path / "O.interrupted").mkdir()
    (tmp_path / "O.interrupted" / "p.toml").write_text("R = 2.5\n")
    rc, err = _run([*QUICK, "--params", str(tmp_path / "O.interrupted" / "p.toml"), "--out", str(tmp_path / "O")],
                   capsys)
    assert rc == 2 and "O.interrupted" in err
    assert (tmp_path / "O.interrupted" / "p.toml").exists()


# ---------------------------------------------------------------------------- the moment of commit


def test_a_signal_while_committing_is_held_until_the_result_is_in_place(tmp_path, monkeypatch):
    real = outdir.write_atomic

    def manifest_then_signal(path, data, mode=None):
        real(path, data, mode)
        if Path(path).name == "manifest.json":
            errors.deliver_signal(signal.SIGTERM)      # between the manifest and the rename
    # the transaction writes its manifest through its own module's name
    monkeypatch.setattr(outdir_transaction, "write_atomic", manifest_then_signal)
    with pytest.raises(errors.Interrupted):
        with outdir.OutputDir(tmp_path / "R") as od:
            (od.path / "x.txt").write_text("done")
    assert (tmp_path / "R" / "x.txt").read_text() == "done"
    assert json.loads((tmp_path / "R" / "manifest.json").read_text())["status"] == "complete"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


def test_a_manifest_that_cannot_be_written_does_not_orphan_the_result(tmp_path, monkeypatch):
    def full(path, data, mode=None):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))
    monkeypatch.setattr(outdir_transaction, "write_atomic", full)
    with pytest.raises(errors.UsageError, match="No space left on device"):
        with outdir.OutputDir(tmp_path / "R") as od:
            (od.path / "x.txt").write_text("done")
    assert (tmp_path / "R" / "x.txt").read_text() == "done"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R"]


class _Full(io.StringIO):
    def write(self, s):
        raise OSError(errno.ENOSPC, "No space left on device")


def test_stdout_on_a_full_device_commits_the_run_then_reports(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", _Full())
    rc = main([*QUICK, "--out", str(tmp_path / "R")])
    err = capsys.readouterr().err
    assert rc == 2 and "could not write to stdout (No space left on device)" in err
    assert json.loads((tmp_path / "R" / "manifest.json").read_text())["status"] == "complete"
    assert not (tmp_path / "R.interrupted").exists()


def test_an_unencodable_path_on_an_ascii_stdout_prints_escaped(tmp_path, monkeypatch):
    buf = io.BytesIO()
    monkeypatch.setattr(sys, "stdout", io.TextIOWrapper(buf, encoding="ascii"))
    rc = main([*QUICK, "--out", str(tmp_path / "Rés")])
    sys.stdout.flush()
    assert rc == 0 and b"R\\xe9s" in buf.getvalue()
    assert json.loads((tmp_path / "Rés" / "manifest.json").read_text())["status"] == "complete"


def test_a_closed_pipe_is_not_an_error():
    r = subprocess.run(f"'{DIFFBOT}' params | head -1", shell=True, capture_output=True, text=True,
                       executable="/bin/bash")
    assert r.stdout.startswith("R ") and r.stderr == ""
    r = subprocess.run(f"'{DIFFBOT}' params | head -1; exit ${{PIPESTATUS[0]}}", shell=True, capture_output=True,
                       text=True, executable="/bin/bash")
    assert r.returncode == 0


def test_a_long_out_name_is_refused_naming_the_limit(tmp_path, capsys):
    rc, err = _run([*QUICK, "--out", str(tmp_path / ("x" * 246))], capsys)
    assert rc == 2 and "255-byte" in err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- recover onto non-files


@pytest.fixture
def mcap(result):
    return result / "run.mcap"


@pytest.mark.parametrize("kind", ["fifo", "symlink", "device", "proc-fd"])
def test_recover_refuses_a_destination_that_is_not_a_regular_file(mcap, tmp_path, kind, capsys):
    dst = tmp_path / "N"
    target = tmp_path / "target"
    if kind == "fifo":
        os.mkfifo(dst)
    elif kind == "symlink":
        target.write_bytes(b"keep")
        dst.symlink_to(target)
    elif kind == "device":
        dst = Path("/dev/null")
    else:
        dst = Path("/proc/self/fd/1")
    rc, err = _run(["recover", str(mcap), str(dst)], capsys)
    assert rc == 2 and "DST" in err
    if kind == "symlink":
        assert dst.is_symlink() and target.read_bytes() == b"keep"
    if kind == "fifo":
        assert dst.is_fifo()
    if kind == "device":
        assert Path("/dev/null").is_char_device()


def test_recover_refuses_a_fifo_source(tmp_path, capsys):
    os.mkfifo(tmp_path / "F")
    rc, err = _run(["recover", str(tmp_path / "F"), str(tmp_path / "out.mcap")], capsys)
    assert rc == 2 and "FIFO" in err
    assert not (tmp_path / "out.mcap").exists()


def test_params_from_a_fifo_is_refused(tmp_path, capsys):
    os.mkfifo(tmp_path / "F")
    rc, err = _run(["params", "--params", str(tmp_path / "F")], capsys)
    assert rc == 2 and "FIFO" in err


def test_a_run_may_write_parts_inside_its_own_temporary_folder(tmp_path):
    # run-all writes its validity-map sweep inside its own .OUT.tmp-PID; another run's is refused
    with outdir.OutputDir(tmp_path / "default") as od:
        outdir.check_not_nested(od.path / "holds" / "map")
        (tmp_path / ".other.tmp-1").mkdir()
        with pytest.raises(errors.UsageError, match="temporary folder"):
            outdir.check_not_nested(tmp_path / ".other.tmp-1" / "x")
