"""A sweep's folder as a transaction, and --resume that checks the rows against their manifest.

In-process: three points of fig9 at dt 0.01 s over 0.2 s (a few hundredths of a second each); an interruption
is a signal delivered by the engine after its first chunk, exactly where a real SIGINT would land.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from diffbot_mj import errors, sweep as sw
from diffbot_mj.sweep import _engines as sweep_engines
from diffbot_mj.sweep import _ray_engine as ray_engine
from diffbot_mj.sweep import _files as sweep_files
from diffbot_mj.cli import main

ARGS = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1,0.2", "--dt", "0.01", "--t-end", "0.2",
        "--threads", "1", "--chunk", "1"]


def _sweep(out: Path, *extra) -> int:
    return main([*ARGS, "--out", str(out), *extra])


def _tree(p: Path) -> dict:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def _complete(tmp_path_factory):
    out = tmp_path_factory.mktemp("complete") / "S"
    assert _sweep(out) == 0
    return out


@pytest.fixture
def done(_complete, tmp_path):
    """A copy of one complete sweep (computed once for the module)."""
    import shutil

    shutil.copytree(_complete, tmp_path / "S")
    return tmp_path / "S"


class _StopAfterFirst(sweep_engines.ThreadsEngine):
    """The threads engine; a SIGINT arrives as its first chunk is handed over."""

    def map_ordered(self, fn, spec, bounds):
        for i, rows in enumerate(super().map_ordered(fn, spec, bounds)):
            yield rows
            errors.deliver_signal(signal.SIGINT)


def _spec():
    return sw.make_spec("fig9", {"R_z": [0.0, 0.1, 0.2]}, dt=0.01, t_end=0.2)


def test_overwrite_keeps_the_previous_sweep_until_the_new_one_is_complete(done, tmp_path):
    before = _tree(done)
    with pytest.raises(sw.SweepInterrupted) as e:
        sw.run_to_folder(_spec(), done, _StopAfterFirst(1), overwrite=True, chunk=1, progress=None)
    assert _tree(done) == before                                    # the previous complete sweep, untouched
    intr = tmp_path / "S.interrupted"
    assert e.value.kept == intr and e.value.exit_code == 130
    man = json.loads((intr / sweep_files.MANIFEST_NAME).read_text())
    assert man["status"] == "interrupted" and man["rows"] >= 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S", "S.interrupted"]
    # the interrupted rows continue where they stopped
    assert _sweep(intr, "--resume") == 0
    assert len(list(sweep_files.iter_rows(intr / sweep_files.CSV_NAME, _spec()))) == 3


def test_a_new_sweep_interrupted_keeps_its_rows_resumable_in_place(tmp_path):
    with pytest.raises(sw.SweepInterrupted) as e:
        sw.run_to_folder(_spec(), tmp_path / "S", _StopAfterFirst(1), chunk=1, progress=None)
    assert e.value.kept == tmp_path / "S"
    assert json.loads((tmp_path / "S" / sweep_files.MANIFEST_NAME).read_text())["status"] == "interrupted"
    assert _sweep(tmp_path / "S", "--resume") == 0


def test_overwrite_completes_by_exchange(done, tmp_path):
    assert _sweep(done, "--overwrite") == 0
    assert json.loads((done / sweep_files.MANIFEST_NAME).read_text())["status"] == "complete"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S"]


def test_a_folder_of_another_command_is_refused_both_ways(done, tmp_path, capsys):
    assert main(["simulate", "--scenario", "fig9", "--dt", "0.01", "--out", str(tmp_path / "C")]) == 0
    before = _tree(tmp_path / "C")
    assert _sweep(tmp_path / "C", "--overwrite") == 2
    assert "another command" in capsys.readouterr().err
    assert _tree(tmp_path / "C") == before
    before = _tree(done)
    assert main(["simulate", "--scenario", "fig9", "--dt", "0.01", "--overwrite", "--out", str(done)]) == 2
    assert "holds a sweep" in capsys.readouterr().err
    assert _tree(done) == before


# ---------------------------------------------------------------------------- --resume checks the rows


def _cut_rows(path: Path, keep: int) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:1 + keep]))


@pytest.mark.parametrize("damage", ["cut to 2 rows", "header only", "an extra row", "a value changed",
                                    "a grid value changed"])
def test_resume_of_a_damaged_complete_sweep_is_refused_naming_the_file(done, capsys, damage):
    csv = done / sweep_files.CSV_NAME
    lines = csv.read_text().splitlines(keepends=True)
    if damage == "cut to 2 rows":
        _cut_rows(csv, 2)
    elif damage == "header only":
        _cut_rows(csv, 0)
    elif damage == "an extra row":
        csv.write_text("".join(lines) + lines[-1].replace("2,", "3,", 1))
    elif damage == "a value changed":
        i = lines[2].rindex("0.")
        csv.write_text("".join(lines[:2]) + lines[2][:i] + "9." + lines[2][i + 2:] + "".join(lines[3:]))
    else:
        csv.write_text("".join(lines[:2]) + lines[2].replace("0.1", "0.15", 1) + "".join(lines[3:]))
    rc = _sweep(done, "--resume")
    err = capsys.readouterr().err
    assert rc == 2 and str(csv) in err and "internal error" not in err, err


@pytest.mark.parametrize("text", ["[]", "null", '"x"', "{not json", "\xff\xfe"])
def test_a_corrupt_manifest_is_exit_2_naming_the_file(done, capsys, text):
    (done / sweep_files.MANIFEST_NAME).write_bytes(text.encode("latin-1"))
    rc = _sweep(done, "--resume")
    err = capsys.readouterr().err
    assert rc == 2 and sweep_files.MANIFEST_NAME in err and "internal error" not in err, err


@pytest.mark.parametrize("key,value", [("history", "x"), ("engine", "x"), ("rows", -1), ("grid", [])])
def test_a_manifest_entry_of_the_wrong_shape_is_exit_2(done, capsys, key, value):
    man = json.loads((done / sweep_files.MANIFEST_NAME).read_text())
    man[key] = value
    (done / sweep_files.MANIFEST_NAME).write_text(json.dumps(man))
    rc = _sweep(done, "--resume")
    err = capsys.readouterr().err
    assert rc == 2 and sweep_files.MANIFEST_NAME in err and "internal error" not in err, err


def test_resume_of_an_intact_complete_sweep_says_so(done, capsys):
    assert _sweep(done, "--resume") == 0
    assert "already complete" in capsys.readouterr().out


# ---------------------------------------------------------------------------- ignored parameters


def test_a_set_of_a_geometry_the_scenario_fixes_is_refused(tmp_path, capsys):
    rc = _sweep(tmp_path / "S", "--set", "l_L=0.2")
    assert rc == 2 and "l_L = 0.2" in capsys.readouterr().err
    assert not (tmp_path / "S").exists()


def test_a_gridded_geometry_is_swept(tmp_path):
    assert main(["sweep", "--scenario", "fig9", "--grid", "l_L=0.05,0.2", "--dt", "0.01", "--t-end", "0.2",
                 "--threads", "1", "--out", str(tmp_path / "S")]) == 0
    rows = list(sweep_files.iter_rows(tmp_path / "S" / sweep_files.CSV_NAME,
                             sw.make_spec("fig9", {"l_L": [0.05, 0.2]}, dt=0.01, t_end=0.2)))
    assert rows[0]["x_B"] != rows[1]["x_B"]


@pytest.mark.parametrize("name,value", [("rotor_mass", "0.2"), ("h_T", "0.1"), ("gear_sense", "-1")])
def test_a_real_physics_parameter_under_paper_physics_is_refused(tmp_path, capsys, name, value):
    rc = _sweep(tmp_path / "S", "--set", f"{name}={value}")
    assert rc == 2 and name in capsys.readouterr().err
    rc = main(["compare", "--scenario", "fig9", "--set", f"{name}={value}", "--out", str(tmp_path / "C")])
    assert rc == 2 and "--physics real" in capsys.readouterr().err
    assert not (tmp_path / "S").exists() and not (tmp_path / "C").exists()


def test_a_sigterm_while_ray_starts_is_the_signal_not_rays_exit_15(monkeypatch):
    """ray.init installs its own SIGTERM handler (sys.exit(15)) while it starts a local instance (20 s and more
    on a loaded machine: the fault benchmark caught exit 15 twice); the engine turns that exit into the signal
    (exit 128 + 15), shuts the half-started instance down and puts the sweep's handler back."""
    import os
    import sys

    monkeypatch.setenv(ray_engine.RAY_CLUSTER_ENV, "0")        # as the engine imports it: loopback only
    import ray

    def init(**kw):
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))     # what ray.init installs
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("the signal did not arrive")

    monkeypatch.setattr(ray, "init", init)
    ours = signal.getsignal(signal.SIGTERM)
    eng = ray_engine.RayEngine(workers=1)
    with pytest.raises(errors.Interrupted) as e:
        eng.__enter__()
    assert e.value.exit_code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is ours and eng.temp_dir is None


def _catches_sigterm() -> bool:
    """The kernel's view (SigCgt of /proc/self/status), not Python's cached handler."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    raise AssertionError("no SigCgt line")


def test_ray_shutdown_leaves_the_sweeps_sigterm_handler_in_place(monkeypatch):
    """ray.shutdown sets SIGTERM to SIG_DFL in C behind Python's back (a SIGTERM after it killed the driver
    before its commit in the fault benchmark, twice in 100 trials); the engine sets its handler again."""
    import ctypes

    monkeypatch.setenv(ray_engine.RAY_CLUSTER_ENV, "0")
    import ray

    libc = ctypes.CDLL(None)
    libc.signal.restype = ctypes.c_void_p
    libc.signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
    monkeypatch.setattr(ray, "is_initialized", lambda: True)
    monkeypatch.setattr(ray, "shutdown", lambda: libc.signal(signal.SIGTERM, 0))     # 0: SIG_DFL, as Ray leaves it
    ours = signal.getsignal(signal.SIGTERM)
    old = signal.signal(signal.SIGTERM, lambda *a: None) if ours in (signal.SIG_DFL, None) else None
    try:
        assert _catches_sigterm()
        eng = ray_engine.RayEngine(workers=1)
        eng._depth = 1
        eng.__exit__(None, None, None)
        assert _catches_sigterm()
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
