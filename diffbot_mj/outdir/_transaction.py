"""A run's output directory as a transaction, its lock, and its manifest.

``--out OUT`` holds either the previous complete result or the new complete
result, never a mix:

* the run writes into a private temporary directory beside ``OUT``
  (``.OUT.tmp-PID``) and renames it into place when it ends (an atomic exchange
  with an older ``OUT`` when ``overwrite`` is given);
* an existing, non-empty ``OUT`` is refused (exit 2) unless ``overwrite``;
* ``OUT.lock`` beside ``OUT`` holds the running process's PID (and its start
  time, so a recycled PID is not mistaken for the owner): a second run aimed at
  the same ``OUT`` fails at once (exit 2) naming that PID; a lock whose owner
  is dead is taken over with a note;
* an interrupted run (SIGINT, SIGTERM, or an unexpected error) renames what it
  wrote to ``OUT.interrupted/`` (replacing an older one), its MCAP finished by
  the logger on the way out;
* SIGKILL cannot clean up, so the next run aimed at ``OUT`` removes the killed
  run's temporary directory and stale lock, keeping its MCAP as
  ``OUT.interrupted/run.mcap`` for ``diffbot recover``.

Beside ``OUT`` only the temporary directory, ``OUT.lock`` (while running) and
``OUT.interrupted/`` ever appear. Every committed or interrupted directory gets
``manifest.json``: the command line, the parameters, package versions, the
project's version and git commit, seeds, start and end times, and the status.

This module owns the transaction (:class:`OutputDir`, :func:`exchange_into`), the manifest and
signals raising :class:`~diffbot_mj.errors.Interrupted`; the lock is ``_lock``'s, the checks of the path and
the command line ``_checks``', the atomic writer and strict JSON ``_atomic``'.
"""

from __future__ import annotations

import ctypes
import datetime as _dt
import json
import os
import shutil
import signal
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .. import provenance
from ._atomic import json_safe, write_atomic, write_json
from ..errors import (CheckFailed, Interrupted, UsageError, critical_enter, critical_leave, deliver_signal,
                      hold_swallowed, interrupt_in, raise_pending)
from ._checks import (check_inputs_outside, check_not_nested, command_inputs, command_line, current_command,
                      sibling_names, validate_out)
from ._lock import OutputLock, process_alive


__all__ = ["OutputDir", "OutputLock", "write_atomic", "write_json", "versions", "git_commit", "signals_raise",
           "sibling_names", "json_safe", "validate_out", "check_not_nested", "check_inputs_outside", "command_line",
           "current_command", "exchange_into"]


# ---------------------------------------------------------------------------- provenance


# the one collector (shared with the MCAP metadata and the report); re-exported here for callers of outdir
versions = provenance.versions
git_commit = provenance.git_commit


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


# ---------------------------------------------------------------------------- signals


@contextmanager
def signals_raise():
    """While inside: SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (then handlers restored).

    Outside the main thread it does nothing (signals are delivered to the main thread only).

    Raises:
        Interrupted: (exit 128 + N) on signal N, now or when the logger's critical section ends.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        deliver_signal(signum)               # now, or when the logger's critical section ends

    previous_hook = sys.unraisablehook

    def unraisable(args):
        if not hold_swallowed(args):     # a signal Python swallowed is held, raised at the next section end
            previous_hook(args)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    sys.unraisablehook = unraisable
    try:
        yield
        raise_pending()                      # held and no critical section ended since: the run ends here
    finally:
        sys.unraisablehook = previous_hook
        for s, h in old.items():
            signal.signal(s, h)


# ---------------------------------------------------------------------------- the transaction


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    rc = fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE)
    return rc == 0



class OutputDir:
    """The transaction around one run's ``--out`` (see the module doc).

    Use::

        with OutputDir(out, overwrite=args.overwrite, command=sys.argv) as od:
            write into od.path ...
            od.manifest["params"] = p.as_dict()

    Making it checks ``out`` (:func:`validate_out`); entering checks its surroundings (:func:`check_not_nested`,
    :func:`check_inputs_outside`), takes ``OUT.lock`` and makes the temporary folder; leaving renames it into
    place (or keeps an interrupted run's log in ``OUT.interrupted``).

    Args:
        out: the final directory.
        overwrite: replace an existing ``out`` holding earlier results.
        command: the command line for the manifest (program name first); ``None`` takes
            :func:`current_command`.
        option: the option's name in error messages.
        inputs: the run's input files as ``(option name, path)`` pairs, refused when inside ``out`` or
            ``OUT.interrupted`` (a ``None`` or empty path is skipped); the files the command line names are added.

    Attributes:
        path: the private temporary directory to write into (valid inside the block).
        manifest: extra manifest entries (parameters, seeds, ...), written at the end.
        notes: what the transaction did on its own (stale lock taken over, killed run's log kept).
        out: the final directory, checked.
        status: how the block ended (``"complete"``, ``"failed"``, ``"refused"``, ...); ``None`` until it
            ends.

    Raises:
        UsageError: (exit 2) on making or entering it: a refused ``out``, a lock held by another live process,
            earlier results without ``overwrite``, a folder that cannot be made.
    """

    def __init__(self, out: str | Path, overwrite: bool = False, command: list[str] | None = None,
                 option: str = "--out", inputs: list[tuple[str, str | Path | None]] | None = None):
        self.out = validate_out(out, option)
        self.overwrite = overwrite
        self.command = list(current_command() if command is None else command)
        self.inputs = list(inputs or []) + command_inputs(self.command)
        self.option = option
        self.lock = OutputLock(self.out)
        lock_name, intr_name, tmp_prefix = sibling_names(self.out)
        self.interrupted_path = self.out.with_name(intr_name)
        self.path = self.out.with_name(f"{tmp_prefix}{os.getpid()}")
        self.manifest: dict[str, Any] = {}
        self.notes: list[str] = []
        self.status: str | None = None
        self._start = None

    # -- entering
    def __enter__(self) -> "OutputDir":
        parent = self.out.absolute().parent
        check_not_nested(self.out, self.option, own=self.path.absolute())      # before anything is made
        check_inputs_outside(self.out, self.inputs, self.option)
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"{self.option} {self.out}: cannot create its parent {parent}: {e.strerror}") from None
        # A signal between taking the lock and making the temporary folder would leave neither a
        # result nor OUT.interrupted: it is held until both exist, then ends the run like any other.
        critical_enter()
        ready = False
        try:
            self.lock.acquire()
            try:
                self.notes += self.lock.notes
                check_not_nested(self.out, self.option, own=self.path.absolute())
                check_inputs_outside(self.out, self.inputs, self.option)
                ip = self.interrupted_path
                if ip.is_symlink() or (ip.exists() and not ip.is_dir()):
                    raise UsageError(f"{self.option} {self.out}: {ip} is "
                                     f"{'a symbolic link' if ip.is_symlink() else 'not a directory'}; an "
                                     "interrupted run is kept there, so it must be a folder or absent: move it away")
                self._clean_killed()
                if self.out.exists() and any(self.out.iterdir()) and not self.overwrite:
                    raise UsageError(f"{self.option} {self.out}: holds earlier results; pass --overwrite to replace "
                                     "them, or choose another directory")
                if (self.out / "sweep.manifest.json").is_file() and not (self.out / "manifest.json").is_file():
                    raise UsageError(f"{self.option} {self.out}: holds a sweep (sweep.manifest.json); --overwrite "
                                     "replaces results of the same command only: choose another directory")
                if self.path.exists():
                    shutil.rmtree(self.path)
                try:
                    self.path.mkdir(mode=0o755)
                except OSError as e:
                    raise UsageError(f"{self.option} {self.out}: cannot create {self.path}: {e.strerror}") from None
            except BaseException:
                self.lock.release()
                raise
            self._start = _now()
            ready = True
        finally:
            try:
                critical_leave()
            except Interrupted as e:
                if ready:
                    self.__exit__(type(e), e, e.__traceback__)
                raise
        return self

    def _clean_killed(self) -> None:
        """Remove the temporaries of runs that died without cleaning up; keep a killed run's MCAP."""
        _, _, prefix = sibling_names(self.out)
        for tmp in sorted(self.out.absolute().parent.glob(prefix + "*")):
            try:
                pid = int(tmp.name[len(prefix):])
            except ValueError:
                continue
            if pid != os.getpid() and process_alive(pid, None) and pid != self.lock.stale_pid:
                continue                     # a live process's: not ours to touch (it holds no lock on OUT though)
            if tmp.is_symlink() or not tmp.is_dir():
                tmp.unlink()             # never a run's own folder: nothing it points at is touched
                continue
            logs = sorted(f for f in tmp.rglob("*.mcap") if f.is_file() and not f.is_symlink())
            if logs:
                if self.interrupted_path.exists():
                    shutil.rmtree(self.interrupted_path)
                self.interrupted_path.mkdir()
                for f in logs:
                    rel = f.relative_to(tmp)
                    dst = self.interrupted_path / rel
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(f, dst)
                note = (f"a run (PID {pid}) was killed before it finished; its log is kept in "
                        f"{self.interrupted_path} (restore it with 'diffbot recover')")
                self.notes.append(note)
                # what is known of the killed run: it left no manifest of its own
                write_json(self.interrupted_path / "manifest.json", {
                    "status": "killed", "reason": f"PID {pid} ended without cleaning up (SIGKILL, power loss)",
                    "pid": pid, "kept": [str(f.relative_to(tmp)) for f in logs], "found_by": self.command,
                    "found": _now()})
            shutil.rmtree(tmp, ignore_errors=True)

    # -- leaving
    def _write_manifest(self, status: str, reason: str) -> None:
        try:
            cwd: str | None = os.getcwd()
        except OSError:
            cwd = None                       # the working directory was deleted while the run ran
        man = {"command": self.command, "cwd": cwd, "status": status, "reason": reason,
               "version": versions().get("diffbot-mj"), "git_commit": git_commit(), "versions": versions(),
               "start": self._start, "end": _now(), "notes": self.notes}
        man.update(self.manifest)
        errors: dict[str, str] = {}
        man = json_safe(man, errors)
        if errors:
            man["errors"] = errors
        write_atomic(self.path / "manifest.json", json.dumps(man, indent=2, allow_nan=False) + "\n")

    def __exit__(self, etype, exc, tb) -> bool:
        # Commit first, then report: a signal arriving now is held until the result is in OUT (or in
        # OUT.interrupted), and a manifest that cannot be written does not keep a finished result out of OUT.
        critical_enter()
        problem: BaseException | None = None
        try:
            if etype is None or issubclass(etype, CheckFailed):
                status = "complete" if etype is None else "failed"
                try:
                    self._write_manifest(status, "" if exc is None else str(exc))
                except OSError as e:
                    problem = e
                try:
                    self._commit()
                    self.status = status
                except OSError:
                    self._to_interrupted(status, "the result could not be moved into place")
                    raise
            elif issubclass(etype, UsageError):
                shutil.rmtree(self.path, ignore_errors=True)      # nothing ran: nothing to keep
                self.status = "refused"
            else:
                reason = str(exc) or etype.__name__
                if issubclass(etype, KeyboardInterrupt):
                    reason = "interrupted by SIGINT"
                behind = interrupt_in(exc)
                if behind is not None:
                    reason = str(behind)
                # SystemExit: a library's own signal handler ended the process (128 + N)
                status = ("interrupted" if issubclass(etype, (Interrupted, KeyboardInterrupt, SystemExit))
                          or behind is not None else "failed")
                self._to_interrupted(status, reason)
        finally:
            self.lock.release()
            try:
                critical_leave()
            except Interrupted:
                if etype is None and problem is None:
                    raise                    # the result is committed; the run still ends as the signal asks
        if problem is not None and etype is None:
            where = getattr(problem, "filename", None) or self.out / "manifest.json"
            raise UsageError(f"the result is in {self.out}, but its manifest could not be written ({where}: "
                             f"{getattr(problem, 'strerror', None) or problem})") from None
        return False

    def _to_interrupted(self, status: str, reason: str) -> None:
        try:
            self._write_manifest(status, reason)
        except OSError:
            pass
        ip = self.interrupted_path
        if ip.is_symlink() or (ip.exists() and not ip.is_dir()):
            return                           # refused at the start; made since: leave the temporary folder
        if ip.exists():
            shutil.rmtree(ip)
        os.rename(self.path, ip)
        self.status = status

    def _commit(self) -> None:
        exchange_into(self.path, self.out)


def exchange_into(new: Path, out: Path) -> None:
    """Put the complete folder ``new`` at ``out`` in one step (the previous ``out``, if any, removed after).

    Where the file system can swap two paths atomically (Linux ``renameat2`` RENAME_EXCHANGE) it does; otherwise
    the previous ``out`` is renamed aside, then ``new`` into place (between the two renames there is no ``out``).

    Args:
        new: the complete folder, beside ``out``.
        out: where it goes.
    """
    if out.exists():
        if not _exchange(new, out):
            old = new.with_name(new.name + "-old")
            os.rename(out, old)
            os.rename(new, out)
            shutil.rmtree(old, ignore_errors=True)
            return
        shutil.rmtree(new, ignore_errors=True)        # now holds the previous result
    else:
        os.rename(new, out)
