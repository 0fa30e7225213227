"""``OUT.lock``: at most one live process writes an output directory.

The lock beside ``OUT`` holds the running process's PID and its start time, so a recycled PID is not
mistaken for the owner; a second run aimed at the same ``OUT`` fails at once (exit 2) naming that PID,
and a lock whose owner is dead is taken over with a note.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import UsageError


__all__ = ["OutputLock", "process_alive"]


def _proc_start(pid: int) -> str | None:
    """Start time of ``pid`` in clock ticks since boot (field 22 of /proc/PID/stat), or None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]


def process_alive(pid: int, start: str | None) -> bool:
    """Is ``pid`` running, and the same process that started at ``start`` (None: any process of that PID)?

    Args:
        pid: the process ID.
        start: its start time in clock ticks since boot, as /proc/PID/stat gives it; None: any process of that PID.

    Returns:
        True while it runs (also when it is another user's, or its start time cannot be read).
    """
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

    The lock holds its owner's PID and start time, so a recycled PID is not the owner; a dead owner's lock is
    taken over, with a note. Taken by :meth:`acquire` or on entering a ``with`` block, released on leaving it.

    Args:
        out: the output directory the lock guards (the lock is ``OUT.lock`` beside it).

    Attributes:
        out: as given.
        path: the lock file, ``OUT.lock``.
        notes: what taking the lock did on its own (a stale lock taken over).
        stale_pid: the PID of the dead owner whose lock was taken over, or None.

    Raises:
        UsageError: (exit 2) another live process holds the lock (its PID is named), or the lock cannot be
            created.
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
                if pid is not None and process_alive(pid, start):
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
