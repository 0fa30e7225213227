"""The ``diffbot`` command as a test runs it: in this process (fast) or as the real console script.

``run_in_process`` calls :func:`diffbot_mj.cli.main` with ``argv`` in ``cwd`` and captures
what a process would show: the exit code, stdout, stderr (Python-level; MuJoCo's own C
prints are not captured, so inputs whose behaviour needs a real process use
``run_subprocess``). It puts back the process-wide state ``main`` sets up for the rest of
a command's life (the working directory, logging handlers, warning filters, MuJoCo's
warning callback) and asserts that ``main`` itself restored what it must (signal
handlers, no held signal), so calls do not leak into each other or into later tests.

The hostile-input world (``make_world``, ``snapshot``) lives here too, so test files of
hostile cases beyond ``tests/test_hostile.py`` share one table format::

    (argv, exit code, regex the error must contain)

and check a case with :func:`check_case`.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import signal
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Ran", "run_in_process", "run_subprocess", "DIFFBOT", "FILES", "make_world", "snapshot", "check_case"]

#: the console script of this environment
DIFFBOT = str(Path(sys.executable).with_name("diffbot"))

_LOGGERS = ("diffbot_mj", "analytic")
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass(frozen=True)
class Ran:
    """What one ``diffbot`` command showed: its exit code, stdout and stderr."""

    returncode: int
    stdout: str
    stderr: str


def run_in_process(argv: list[str], cwd: Path) -> Ran:
    """``diffbot ARGV`` run in this process with ``cwd`` as the working directory."""
    import mujoco

    from diffbot_mj import cli, errors

    out, err = io.StringIO(), io.StringIO()
    saved_loggers = {n: (lg.handlers[:], lg.level, lg.propagate) for n in _LOGGERS
                     for lg in [logging.getLogger(n)]}
    saved_signals = {s: signal.getsignal(s) for s in _SIGNALS}
    saved_warning_cb = mujoco.get_mju_user_warning()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(list(argv))
    finally:
        os.chdir(here)
        mujoco.set_mju_user_warning(saved_warning_cb)
        for n, (handlers, level, propagate) in saved_loggers.items():
            lg = logging.getLogger(n)
            lg.handlers[:], lg.level, lg.propagate = handlers, level, propagate
    leaked = {s.name: h for s, h in ((s, signal.getsignal(s)) for s in _SIGNALS) if h is not saved_signals[s]}
    assert not leaked, f"diffbot {' '.join(argv)} left signal handlers installed: {leaked}"
    assert not errors.signal_pending(), f"diffbot {' '.join(argv)} left a held signal"
    return Ran(code, out.getvalue(), err.getvalue())


def run_subprocess(argv: list[str], cwd: Path, timeout: float = 120) -> Ran:
    """``diffbot ARGV`` as the real console script (a process of its own) in ``cwd``."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"} | {"MUJOCO_GL": "osmesa",
                                                                         "PYOPENGL_PLATFORM": "osmesa"}
    r = subprocess.run([DIFFBOT, *argv], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env,
                       stdin=subprocess.DEVNULL)
    return Ran(r.returncode, r.stdout, r.stderr)


#: the files of the hostile-input world (paths relative to its folder)
FILES = {
    "bad.toml": "R = = 2\n",
    "table.toml": "[motor]\nR = 2.0\n",
    "beside.toml": "R = 3.0\n[params]\nL = 0.1\n",
    "unknown.toml": "Rz = 0.1\n",
    "str.toml": 'R = "2.0"\n',
    "bool.toml": "R = true\n",
    "neg.toml": "R = -1.0\n",
    "nan.toml": "R = nan\n",
    "inf.toml": "L = inf\n",
    "nested.toml": "[params]\n[params.motor]\nR = 2\n",
    "params_not_table.toml": "params = 3\n",
    "latin1.toml": b"R = 2 # \xe9\n",
    "afile": "just a file\n",
    "latin1.csv": b"t,u_L,u_P,i_L,i_P,omega_L,omega_P,v_B,omega_B\n0,0,0,0,0,0,0,0,0 # \xe9\n",
    "empty.mcap": b"",
    "notmcap.mcap": "this is not an MCAP file\n",
    "full/old.txt": "an earlier result\n",
}


def make_world(root: Path) -> None:
    """The files of :data:`FILES` under ``root``, plus the folders ``dir.toml`` and ``adir``, a FIFO
    ``fifo.mcap``, a link ``null.mcap`` to /dev/null and ``nomsgs.mcap``: a valid MCAP without a message."""
    from mcap.writer import Writer

    for rel, text in FILES.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    (root / "dir.toml").mkdir()
    (root / "adir").mkdir()
    os.mkfifo(root / "fifo.mcap")
    (root / "null.mcap").symlink_to("/dev/null")
    with open(root / "nomsgs.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="tests")
        w.finish()


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` -> (size [bytes], mtime [ns])."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            st_ = p.lstat()
            out[str(p.relative_to(root))] = (st_.st_size, st_.st_mtime_ns)
    return out


def check_case(argv: list[str], code: int, pattern: str, root: Path, run=run_in_process) -> Ran:
    """One hostile case in a fresh world at ``root``: exit ``code``, ``pattern`` in stderr, no traceback,
    and nothing changed in the working directory, except for a run that failed a check with ``--out``
    (exit 1): then only the result folder ``o`` appeared, and its manifest says failed."""
    make_world(root)
    before = snapshot(root)
    r = run(argv, root)
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert r.returncode == code, f"exit {r.returncode}, expected {code}\nstderr: {r.stderr}"
    assert re.search(pattern, r.stderr), f"no /{pattern}/ in: {r.stderr}"
    after = snapshot(root)
    if code == 1 and "--out" in argv:
        new = set(after) - set(before)
        assert new and all(p == "o" or p.startswith("o/") for p in new), sorted(new)
        assert "o/manifest.json" in new
        assert '"status": "failed"' in (root / "o" / "manifest.json").read_text()
    else:
        assert after == before, f"the working directory changed: {sorted(set(after) ^ set(before))}"
    return r
