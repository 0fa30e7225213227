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
"""

from __future__ import annotations

import ctypes
import re
import datetime as _dt
import json
import os
import shutil
import signal
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from . import provenance
from .errors import (CheckFailed, Interrupted, UsageError, critical_enter, critical_leave, deliver_signal,
                     hold_swallowed, interrupt_in, raise_pending)


__all__ = ["OutputDir", "OutputLock", "write_atomic", "write_json", "versions", "git_commit", "signals_raise",
           "sibling_names", "json_safe", "validate_out", "check_not_nested", "check_inputs_outside", "command_line",
           "current_command", "exchange_into"]


# ---------------------------------------------------------------------------- atomic files


def write_atomic(path: str | Path, data: str | bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` through a temporary file beside it and a rename.

    The project's one atomic writer (the analytic side's CSV writer is its own: ``analytic``
    imports nothing of ``diffbot_mj``). The file gets ``mode``, default 0666 less the umask
    (0644 usually; mkstemp would leave 0600). A reader sees the old file or the new one,
    never a part.
    """
    if mode is None:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    b = data.encode() if isinstance(data, str) else data
    try:
        with open(tmp, "wb") as fh:
            fh.write(b)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def json_safe(obj: Any, errors: dict[str, str] | None = None, _path: str = "") -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (valid JSON), recording where in ``errors``."""
    import math

    if isinstance(obj, dict):
        return {k: json_safe(v, errors, f"{_path}.{k}" if _path else str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, errors, f"{_path}[{i}]") for i, v in enumerate(obj)]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):           # numpy scalars and arrays
        return json_safe(obj.tolist(), errors, _path)
    if isinstance(obj, float) and not math.isfinite(obj):
        if errors is not None:
            errors[_path or "value"] = f"not finite ({obj!r})"
        return None
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)


def write_json(path: str | Path, obj: Any) -> Path:
    """Strict JSON (no NaN/Infinity) written atomically; non-finite values become null."""
    return write_atomic(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


# ---------------------------------------------------------------------------- provenance


# the one collector (shared with the MCAP metadata and the report); re-exported here for callers of outdir
versions = provenance.versions
git_commit = provenance.git_commit


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


# ---------------------------------------------------------------------------- signals


@contextmanager
def signals_raise():
    """While inside: SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (then handlers restored)."""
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


# ---------------------------------------------------------------------------- lock


def _proc_start(pid: int) -> str | None:
    """Start time of ``pid`` in clock ticks since boot (field 22 of /proc/PID/stat), or None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]


def _alive(pid: int, start: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    now = _proc_start(pid)
    return start is None or now is None or now == start


class OutputLock:
    """``OUT.lock``: at most one live process per output directory.

    Args:
        out: the output directory the lock guards (the lock is ``OUT.lock`` beside it).

    Raises:
        UsageError: another live process holds the lock (its PID is named).
    """

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.path = self.out.with_name(self.out.name + ".lock")
        self.notes: list[str] = []
        self.stale_pid: int | None = None
        self._held = False

    def acquire(self) -> "OutputLock":
        me = f"{os.getpid()} {_proc_start(os.getpid()) or ''}\n"
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                pid, start = self._read()
                if pid is not None and _alive(pid, start):
                    raise UsageError(f"--out {self.out}: another run (PID {pid}) is writing it (lock {self.path}); "
                                     "wait for it, or aim this run at another --out") from None
                # the owner is dead (SIGKILL, power loss): take the lock over
                self.stale_pid = pid
                self.notes.append(f"took over the stale lock {self.path} of PID {pid}, which is no longer running")
                try:
                    self.path.unlink()
                except FileNotFoundError:
                    pass
                continue
            except OSError as e:
                raise UsageError(f"--out {self.out}: cannot create the lock {self.path}: {e.strerror}") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(me)
            self._held = True
            return self
        raise UsageError(f"--out {self.out}: could not take the lock {self.path} (it keeps reappearing)")

    def _read(self) -> tuple[int | None, str | None]:
        try:
            parts = self.path.read_text().split()
        except OSError:
            return None, None
        try:
            return int(parts[0]), (parts[1] if len(parts) > 1 else None)
        except (ValueError, IndexError):
            return None, None

    def release(self) -> None:
        if self._held:
            self._held = False
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def sibling_names(out: str | Path) -> tuple[str, str, str]:
    """(lock, interrupted, temporary-directory prefix) names that may appear beside ``out``."""
    name = Path(out).name
    return f"{name}.lock", f"{name}.interrupted", f".{name}.tmp-"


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


def validate_out(out: str | Path | None, option: str = "--out") -> Path:
    """An output directory argument, checked (exit 2 for an empty or impossible path)."""
    if out is None or str(out).strip() == "":
        raise UsageError(f"{option} is empty: give a directory to write into, e.g. {option} runs/mine")
    p = Path(out)
    if p.name in ("", ".", ".."):
        raise UsageError(f"{option} {str(out)!r}: name a directory of its own (not '.', '..' or '/'); "
                         f"results go into it as a whole, e.g. {option} runs/mine")
    if p.is_symlink():
        # the transaction renames OUT as a whole: through a link it would replace the link by a folder and
        # leave the target untouched (or move the target's files), so the real folder must be named
        target = os.path.realpath(p)
        raise UsageError(f"{option} {out}: is a symbolic link (to {target}); results replace {option} as a "
                         f"whole, which a link cannot take: pass the target itself, {option} {target}")
    if len(os.fsencode(p.name)) + 24 > 255:
        raise UsageError(f"{option} {out}: its last name is {len(os.fsencode(p.name))} bytes; the run's "
                         f"temporary folder beside it (.NAME.tmp-PID) must fit the file system's 255-byte limit, "
                         f"so use a name of at most 231 bytes")
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {out}: exists and is not a directory")
    parent = p.absolute().parent
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{option} {out}: its parent {parent} is not a directory")
    return p


_TMP_NAME = re.compile(r"^\.(.+)\.tmp-\d+(-old)?$")


def _run_folder_mark(d: Path) -> str | None:
    """Why ``d`` is (part of) another run's output: its manifest, its live lock, or a run's temporary name."""
    for m in ("manifest.json", "sweep.manifest.json"):
        if (d / m).is_file():
            return f"holds {m}"
    lock = d.with_name(d.name + ".lock")
    if lock.exists() or lock.is_symlink():
        return f"is locked by {lock}"
    # this process's own temporary folder holds its own parts (run-all's validity-map sweep)
    if _TMP_NAME.match(d.name) and d.name.rpartition("-")[2] != str(os.getpid()):
        return "is a run's temporary folder"
    if d.name.endswith(".interrupted") and (d / "manifest.json").is_file():
        return "holds an interrupted run"
    return None


def check_not_nested(out: str | Path, option: str = "--out", own: Path | None = None) -> None:
    """Refuse an output folder inside, or around, another run's output, lock or temporary folder.

    A run replaces its ``--out`` as a whole: a run writing inside another's folder is deleted when that one
    is replaced, and a run replacing a folder around another's deletes it. Checked after this run took its
    own lock, so of two runs started together at least one sees the other.

    Args:
        own: this run's own temporary folder (not counted as another's).

    Raises:
        UsageError: naming the other folder and why it is another run's.
    """
    p = Path(os.path.abspath(out))
    for anc in p.parents:
        if anc == anc.parent:
            break
        why = _run_folder_mark(anc)
        if why:
            raise UsageError(f"{option} {out}: is inside {anc}, which {why} (another run's output); a run "
                             f"replaces its folder as a whole, so nested outputs would delete each other: choose "
                             f"a folder outside {anc}")
    if not p.is_dir():
        return
    seen = 0
    for root, dirs, files in os.walk(p):
        r = Path(root)
        for f in files:
            if f.endswith(".lock"):
                raise UsageError(f"{option} {out}: holds {r / f}, the lock of another run writing inside it; "
                                 "replacing the folder would delete that run's output: wait for it, or choose "
                                 "another folder")
        for d in list(dirs):
            sub = r / d
            if own is not None and sub == own:
                dirs.remove(d)
                continue
            if _TMP_NAME.match(d) or (sub / "manifest.json").is_file() or (sub / "sweep.manifest.json").is_file():
                if sub.is_symlink():
                    continue
                raise UsageError(f"{option} {out}: holds {sub}, another run's output or temporary folder; "
                                 "replacing the folder would delete it: move it out first, or choose another folder")
            if os.path.islink(sub):
                dirs.remove(d)           # a link's target is not part of this folder
        seen += 1
        if seen > 100_000:               # a huge tree is no run's output folder: stop looking
            break


def _inside(path: Path, folder: Path) -> bool:
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
    except ValueError:
        return False
    return True


def check_inputs_outside(out: str | Path, inputs, option: str = "--out") -> None:
    """Refuse an input file inside ``OUT`` or ``OUT.interrupted`` (both are replaced as a whole)."""
    out = Path(out)
    _, intr, _ = sibling_names(out)
    for name, path in inputs:
        if path is None or str(path) == "":
            continue
        for folder in (out, out.with_name(intr)):
            if folder.exists() and Path(path).exists() and _inside(Path(path), folder):
                raise UsageError(f"{name} {path}: is inside {folder}, which this run replaces as a whole "
                                 f"({option} {out}): the input would be deleted; copy it out of {folder} first, "
                                 "or choose another " + option)


_COMMAND: list[list[str]] = []


@contextmanager
def command_line(argv: list[str]):
    """While inside: ``argv`` is the command line of the run (manifests, the inputs-inside-OUT check)."""
    _COMMAND.append(list(argv))
    try:
        yield
    finally:
        _COMMAND.pop()


def current_command() -> list[str]:
    """The command line set by :func:`command_line` (program name first), else ``sys.argv``."""
    return list(_COMMAND[-1]) if _COMMAND else list(sys.argv)


def _command_inputs(argv: list[str]) -> list[tuple[str, str]]:
    """(option, value) of every argument after the program name that names an existing file (the run's inputs)."""
    out, prev = [], "argument"
    for a in argv[1:]:
        if a.startswith("--") and "=" in a:
            name, val = a.split("=", 1)
        else:
            name, val = prev, a
        prev = a if a.startswith("-") else "argument"
        try:
            if val and os.path.isfile(val):
                out.append((name, val))
        except (OSError, ValueError):
            pass
    return out


class OutputDir:
    """The transaction around one run's ``--out`` (see the module doc).

    Use::

        with OutputDir(out, overwrite=args.overwrite, command=sys.argv) as od:
            write into od.path ...
            od.manifest["params"] = p.as_dict()

    Args:
        out: the final directory.
        overwrite: replace an existing ``out`` holding earlier results.
        command: the command line for the manifest.
        option: the option's name in error messages.

    Attributes:
        path: the private temporary directory to write into (valid inside the block).
        manifest: extra manifest entries (parameters, seeds, ...), written at the end.
        notes: what the transaction did on its own (stale lock taken over, killed run's log kept).
    """

    def __init__(self, out: str | Path, overwrite: bool = False, command: list[str] | None = None,
                 option: str = "--out", inputs: list[tuple[str, str | Path | None]] | None = None):
        self.out = validate_out(out, option)
        self.overwrite = overwrite
        self.command = list(current_command() if command is None else command)
        self.inputs = list(inputs or []) + _command_inputs(self.command)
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
            if pid != os.getpid() and _alive(pid, None) and pid != self.lock.stale_pid:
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
    """Put the complete folder ``new`` at ``out`` in one step (the previous ``out``, if any, removed after)."""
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
