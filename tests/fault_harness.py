"""Random-signal fault injection over the whole life of a command (used by tests/test_fault_harness.py and
benchmarks/bench_faults.py).

A *chain* runs one command again and again with ``--overwrite --out OUT`` on the same OUT. Each trial sends
SIGINT, SIGTERM or SIGKILL (seeded choice) at a uniformly random time between the start and 1.1 times the
command's clean running time, measured like the trials run: without line coverage (SIGINT and SIGTERM are held pending through the interpreter's own start-up,
before any line of diffbot runs: see ``hold_signals``), and then checks:

* the exit code: the command's own (it finished first, or the signal came after the commit) or 128 + N;
* OUT holds a complete result: its manifest says ``complete`` (or ``failed``: a named check of a finished
  run) and it has exactly the files of a clean run; an interrupted trial left the previous result in place,
  a finished one the new result;
* ``OUT.interrupted``, if there, has its manifest; no ``.OUT.tmp-*`` and no ``OUT.lock`` remain;
* no process of the trial remains (every process it started inherits a marker in its environment, found in
  ``/proc/*/environ``, and its working directory, the chain's folder: a process can blank its environment).

SIGKILL cannot clean up: after one, the checks are made after the next trial (or a final clean run) on the
same OUT, which must have removed what the killed one left.
"""

from __future__ import annotations

import collections
import json
import os
import random
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Chain", "marked_processes", "processes_in_dir", "wait_gone", "calibrate", "run_chain", "hold_signals", "DIFFBOT", "MARKER", "SIGNALS"]

DIFFBOT = str(Path(sys.executable).with_name("diffbot"))
MARKER = "DIFFBOT_FAULT_TRIAL"
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)


@dataclass
class Chain:
    """One command under fault injection and what the trials found."""

    name: str
    argv: list[str]
    manifest: str = "manifest.json"
    life_s: float = 0.0
    rc_clean: int | None = None
    files: frozenset = frozenset()
    outcomes: collections.Counter = field(default_factory=collections.Counter)
    failures: list[str] = field(default_factory=list)


def _files(out: Path) -> frozenset:
    return frozenset(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())


def _manifest(out: Path, name: str) -> dict | None:
    try:
        return json.loads((out / name).read_text())
    except (OSError, ValueError):
        return None


def marked_processes(marker: str) -> list[int]:
    """PIDs whose environment holds ``MARKER=marker`` (a trial's processes, its children included)."""
    needle = f"{MARKER}={marker}".encode()
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as fh:
                if needle in fh.read().split(b"\0"):
                    found.append(int(d))
        except OSError:
            continue
    return found


def processes_in_dir(path: Path) -> list[int]:
    """PIDs (not this one) whose working directory is ``path`` or under it: a process whose environment
    shows blank (Ray's agents, once renamed, measured) still has the cwd it inherited from its run."""
    path, me, found = str(Path(path).resolve()), os.getpid(), []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            cwd = os.readlink(f"/proc/{d}/cwd")
        except OSError:                       # gone, a zombie, or another user's
            continue
        if cwd == path or cwd.startswith(path + os.sep):
            found.append(int(d))
    return found


def wait_gone(marker: str, timeout: float = 5.0, cwd: Path | None = None) -> list[int]:
    """The processes of a run (its marker; with ``cwd``, any process working in that folder too) left
    after ``timeout`` seconds."""
    t_end = time.monotonic() + timeout
    while True:
        left = sorted(set(marked_processes(marker)) | set(processes_in_dir(cwd) if cwd is not None else ()))
        if not left or time.monotonic() > t_end:
            return left
        time.sleep(0.05)


def _described(pids: list[int]) -> list[str]:
    out = []
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").strip()[:80].decode(errors="replace")
        except OSError:
            cmd = "(gone)"
        out.append(f"{pid} {cmd}")
    return out


def hold_signals() -> None:
    # in the child before exec: SIGINT and SIGTERM stay pending through the interpreter's own start-up
    # (site packages and, in the tests, coverage's subprocess hook: measured up to about 0.2 s, and no line
    # of diffbot runs there) until diffbot's entry point has its handlers and unblocks them
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


#: coverage's subprocess hook (scripts/test.sh: patch = ["subprocess"]) starts in every child whose environment
#: holds one of these; it costs a trial 55-75 % more CPU (measured: compare fig9 at dt 0.01 s, 3.7 s without, 5.7-6.6 s
#: with it)
COVERAGE_ENV = ("COVERAGE_PROCESS_CONFIG", "COVERAGE_PROCESS_START")


def _start(argv: list[str], out: Path, marker: str, cwd: Path, measured: bool = True) -> subprocess.Popen:
    """``measured=False``: without line coverage (a random-signal trial: the lines it runs are those of the
    clean runs, measured, and of the signal paths, measured by tests/test_faults.py and test_cli_log.py)."""
    env = dict(os.environ, **{MARKER: marker, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"})
    if not measured:
        for k in COVERAGE_ENV:
            env.pop(k, None)
    return subprocess.Popen([DIFFBOT, *argv, "--overwrite", "--out", str(out)], cwd=cwd, env=env,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=hold_signals)


def _check(ch: Chain, out: Path, rc: int | None, sig: int | None, before_end: str | None, what: str) -> str | None:
    """The state after a trial (or after the run that follows a SIGKILL); the new manifest's end time."""
    parent = out.parent
    name = out.name
    if rc is not None and rc not in (ch.rc_clean, 128 + (sig or 0)):
        ch.failures.append(f"{what}: exit {rc}, expected {ch.rc_clean} or {128 + (sig or 0)}")
    man = _manifest(out, ch.manifest)
    if man is None or man.get("status") not in ("complete", "failed"):
        ch.failures.append(f"{what}: {out} holds no complete result (manifest {man and man.get('status')!r})")
    elif _files(out) != ch.files:
        ch.failures.append(f"{what}: {out} holds a mixed result: {sorted(_files(out) ^ ch.files)}")
    leftovers = sorted(p.name for p in parent.iterdir() if p.name.startswith(f".{name}.tmp-") or p.name == f"{name}.lock")
    if leftovers:
        ch.failures.append(f"{what}: left {leftovers}")
    intr = parent / f"{name}.interrupted"
    if intr.exists() and _manifest(intr, ch.manifest) is None:
        ch.failures.append(f"{what}: {intr} has no {ch.manifest}")
    return None if man is None else man.get("end")


def calibrate(ch: Chain, work: Path) -> None:
    """Two clean runs. The first, measured (line coverage, where the suite measures it): its exit code and
    files are what every trial is checked against. The second, unmeasured like the trials: its running
    time is the life the signals are spread over (the measured run lasts 55-75 % longer, so that with its
    time about 40 % of the trials would end before their signal came)."""
    out = work / ch.name
    for measured in (True, False):
        marker = uuid.uuid4().hex
        t0 = time.monotonic()
        p = _start(ch.argv, out, marker, work, measured=measured)
        _, err = p.communicate(timeout=600)
        ch.life_s = time.monotonic() - t0
        if p.returncode not in (0, 1) or (not measured and p.returncode != ch.rc_clean):
            raise RuntimeError(f"{ch.name}: the clean run failed ({p.returncode}): {err.decode()[-2000:]}")
        if measured:
            ch.rc_clean = p.returncode
            ch.files = _files(out)
        elif _files(out) != ch.files:
            raise RuntimeError(f"{ch.name}: two clean runs wrote different files: {sorted(_files(out) ^ ch.files)}")


def run_side_by_side(chains: list[tuple[Chain, int, int]], work: Path) -> list[str]:
    """Each ``(chain, trials, seed)`` in a thread of its own, in ``work/<chain name>``; the errors the chains
    raised (a chain's findings are in its ``failures``)."""
    import threading

    errors: list[str] = []

    def one(ch, n, seed):
        try:
            (work / ch.name).mkdir()
            run_chain(ch, work / ch.name, n, seed)
        except Exception as e:      # noqa: BLE001 - reported, with the chain's name
            errors.append(f"{ch.name}: {e!r}")

    threads = [threading.Thread(target=one, args=c) for c in chains]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors


__all__ += ["run_side_by_side", "check_side_by_side"]


def check_side_by_side(chains: list[tuple[Chain, int, int]], work: Path, least: int) -> None:
    """:func:`run_side_by_side`, then assert it: no chain raised, at least ``least`` trials in all, and no trial
    found an orphaned or mixed output or a stray process (the outcomes are printed by chain)."""
    errors = run_side_by_side(chains, work)
    assert not errors, errors
    total = sum(sum(ch.outcomes.values()) for ch, _, _ in chains)
    for ch, _, _ in chains:
        print(f"{ch.name}: clean run {ch.life_s:.1f} s, exit {ch.rc_clean}; {dict(ch.outcomes)}")
    assert total >= least
    failures = [f"{ch.name}: {f}" for ch, _, _ in chains for f in ch.failures]
    assert not failures, "\n".join(failures)


def remeasure(ch: Chain, work: Path) -> None:
    """One more clean run, unmeasured like the trials, on the chain's OUT: its running time becomes the life the
    next signals are spread over, and it must end as the first clean run did (exit code and files)."""
    out = work / ch.name
    marker = uuid.uuid4().hex
    t0 = time.monotonic()
    p = _start(ch.argv, out, marker, work, measured=False)
    _, err = p.communicate(timeout=600)
    life = time.monotonic() - t0
    if p.returncode != ch.rc_clean or _files(out) != ch.files:
        ch.failures.append(f"a clean run to re-measure the life ended with exit {p.returncode} and "
                           f"{sorted(_files(out) ^ ch.files)} beside the first clean run's files: {err.decode()[-600:]}")
        return
    ch.life_s = life
    ch.outcomes["clean run (life re-measured)"] += 1


def run_chain(ch: Chain, work: Path, trials: int, seed: int, timeout_s: float = 300.0,
              remeasure_every: int = 0) -> Chain:
    """``trials`` random signals over the life of ``ch`` (calibrated first if not yet).

    ``remeasure_every`` (> 0): before every such number of trials the life is measured again by a clean run
    (:func:`remeasure`): a long benchmark on a shared machine sees the load, and with it a command's running
    time, change several-fold (measured: 19 to 4.6 over one hour), and signals spread over a stale life
    would mostly come after the end."""
    if not ch.files:
        calibrate(ch, work)
    rnd = random.Random(seed)
    out = work / ch.name
    killed: list[str] = []                    # markers of SIGKILLed trials, checked after the next run
    since = 0                                 # trials since the life was last measured
    for i in range(trials):
        if remeasure_every > 0 and since >= remeasure_every and not killed:   # not the run that must clean up
            remeasure(ch, work)
            since = 0
        since += 1
        sig = rnd.choice(SIGNALS)
        delay = rnd.uniform(0.0, 1.1 * ch.life_s)
        if killed:
            delay = float("inf")              # the run after a SIGKILL runs to its end: it must clean up
        marker = uuid.uuid4().hex
        before = (_manifest(out, ch.manifest) or {}).get("end")
        # a run after a SIGKILL runs to its end, measured (it cleans up what the killed one left)
        p = _start(ch.argv, out, marker, work, measured=delay == float("inf"))
        try:
            p.wait(timeout=None if delay == float("inf") else delay)
            sent = False
        except subprocess.TimeoutExpired:
            p.send_signal(sig)
            sent = True
        try:
            _, err = p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            ch.failures.append(f"trial {i}: hung {timeout_s:g} s after {signal.Signals(sig).name}")
            continue
        what = (f"trial {i} ({signal.Signals(sig).name} at {delay:.2f} s, exit {p.returncode})" if sent else
                f"trial {i} (no signal: it ended first, exit {p.returncode})")
        if b"Traceback" in err:
            ch.failures.append(f"{what}: a traceback: {err.decode()[-1500:]}")
        if sent and sig == signal.SIGKILL:
            killed.append(marker)
            ch.outcomes["SIGKILL (checked after the next run)"] += 1
            continue
        n_fail = len(ch.failures)
        end = _check(ch, out, p.returncode, sig if sent else None, before, what)
        if len(ch.failures) > n_fail:
            ch.failures[-1] += f"\n    stderr: {err.decode(errors='replace')[-600:]}"
        for m in killed:                      # what the SIGKILLed runs before left must be gone now
            if wait_gone(m, 10.0, cwd=work):
                ch.failures.append(f"{what}: processes of an earlier SIGKILLed trial remain: "
                                   f"{_described(wait_gone(m, 0.0, cwd=work))}")
        killed.clear()
        left = wait_gone(marker, cwd=work)
        if left:
            ch.failures.append(f"{what}: stray processes {_described(left)}")
        if delay == float("inf"):
            ch.outcomes["clean run after a SIGKILL (cleaned up)"] += 1
        elif not sent or p.returncode == ch.rc_clean:
            ch.outcomes["finished (new result)"] += 1
        elif end == before:
            ch.outcomes[f"{signal.Signals(sig).name} (previous result kept)"] += 1
        else:
            ch.outcomes[f"{signal.Signals(sig).name} after the commit (new result, exit 128+N)"] += 1
    if killed:                                # a final clean run cleans what the last SIGKILL left
        marker = uuid.uuid4().hex
        p = _start(ch.argv, out, marker, work)
        p.communicate(timeout=600)
        _check(ch, out, p.returncode, None, None, "the run after the last SIGKILL")
        for m in killed:
            if wait_gone(m, 10.0, cwd=work):
                ch.failures.append(f"processes of a SIGKILLed trial remain after the next run: "
                                   f"{_described(wait_gone(m, 0.0, cwd=work))}")
    return ch
