"""The processes of a sweep's local Ray instance, and their end when their driver dies, however it dies.

A local instance's processes are the driver's children (GCS, raylet, log monitor), the raylet's children
(workers, agents) and, once the raylet died, orphans reparented to init. Workers and agents rename
themselves (``ray::IDLE``, ``ray::DashboardAgent``) and Ray's process-title code can blank what
``/proc/PID/environ`` shows (measured on both agents), so no single trace finds them all. A process is the
instance's (:func:`processes_in`) when its environment holds :data:`INSTANCE_ENV` naming the instance's
folder, or its command line names the folder, or it holds a file under the folder open (every Ray process
writes its logs there), or it descends from such a process. The tag ``PID:START:TEMP_DIR`` names the
driver by PID and start time, so a reused PID is not taken for a live driver.

Two things end an instance whose driver cannot (SIGKILL): the watchdog, a small process the driver starts
before Ray (:func:`start_watchdog`) that waits on a pipe only the driver holds and, when the pipe closes
without the driver's word, ends the instance and removes its folder; and the next local instance's clean-up
(``sweep._ray_engine.clean_dead_instances``), for a watchdog killed along with its driver.

This module imports nothing of the package: the watchdog runs it as a script (``python -I -S``, about
20 ms of CPU to start).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

__all__ = ["INSTANCE_ENV", "DONE", "instance_tag", "parse_tag", "driver_alive", "instances", "processes_in",
           "stop_instance", "reap_dead", "start_watchdog", "stop_watchdog", "watch", "WATCH_ENV"]

#: the environment variable naming a local instance in each of its processes
INSTANCE_ENV = "DIFFBOT_RAY_INSTANCE"
#: the environment variable that gives the watchdog its instance's tag
WATCH_ENV = "DIFFBOT_RAY_WATCHDOG_OF"
#: what the driver writes to the watchdog once it has shut its instance down itself
DONE = b"done\n"


def _start_time(pid: int) -> int | None:
    """The process's start time in clock ticks since boot (/proc/PID/stat field 22), None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            # "pid (comm) state ppid ...": comm may hold spaces and parentheses, so split after the last ")"
            return int(fh.read().rsplit(b")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def instance_tag(temp_dir: str, pid: int | None = None) -> str:
    """:data:`INSTANCE_ENV`'s value for the instance in ``temp_dir`` driven by ``pid`` (default this process).

    Args:
        temp_dir: the instance's folder.
        pid: the driver's PID; None: this process.

    Returns:
        The tag ``PID:START:TEMP_DIR`` (START: the driver's start time in clock ticks since boot, "None" if unknown).
    """
    pid = os.getpid() if pid is None else pid
    return f"{pid}:{_start_time(pid)}:{temp_dir}"


def parse_tag(tag: str) -> tuple[int, int | None, str]:
    """``(driver PID, its start time or None, temp dir)`` of a tag; ValueError if it is not one.

    Args:
        tag: a tag of :func:`instance_tag`.

    Returns:
        (driver PID, its start time [clock ticks since boot] or None, temp dir).

    Raises:
        ValueError: ``tag`` is not a tag.
    """
    pid, start, temp_dir = tag.split(":", 2)
    return int(pid), (None if start == "None" else int(start)), temp_dir


def driver_alive(tag: str) -> bool:
    """Whether the tag's driver still runs (the same process: its PID and its start time).

    Args:
        tag: a tag of :func:`instance_tag`.

    Returns:
        True while the driver runs.

    Raises:
        ValueError: ``tag`` is not a tag.
    """
    pid, start, _ = parse_tag(tag)
    now = _start_time(pid)
    return now is not None and (start is None or now == start)


def instances() -> dict[str, list[int]]:
    """Every process (not this one) whose environment holds :data:`INSTANCE_ENV`, by its value.

    Returns:
        Tag -> the PIDs whose environment holds it.
    """
    prefix, me = f"{INSTANCE_ENV}=".encode(), os.getpid()
    found: dict[str, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as fh:
                env = fh.read().split(b"\0")
        except OSError:                 # gone, or another user's
            continue
        for e in env:
            if e.startswith(prefix):
                found.setdefault(os.fsdecode(e[len(prefix):]), []).append(int(d))
                break
    return found


def _holds_open(pid: str, prefix: str) -> bool:
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}").startswith(prefix):     # " (deleted)" after it too
                return True
        except OSError:
            continue
    return False


def processes_in(temp_dir: str) -> list[int]:
    """PIDs (not this one) of the local instance living in ``temp_dir``.

    By environment, command line, open files or descent (the module's docstring says why each).

    Args:
        temp_dir: the instance's folder.

    Returns:
        The PIDs, ascending.
    """
    temp_dir = os.path.abspath(temp_dir)
    needle, prefix, me = os.fsencode(temp_dir), temp_dir + os.sep, os.getpid()
    pids: set[int] = set()
    for tag, tagged in instances().items():
        try:
            if parse_tag(tag)[2] == temp_dir:
                pids |= set(tagged)
        except ValueError:
            continue
    parent = {}
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            with open(f"/proc/{d}/stat", "rb") as fh:
                # "pid (comm) state ppid ...": comm may hold spaces and parentheses, so split after the last ")"
                parent[int(d)] = int(fh.read().rsplit(b")", 1)[1].split()[1])
            if int(d) in pids:
                continue
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                if needle in fh.read() or _holds_open(d, prefix):
                    pids.add(int(d))
        except (OSError, IndexError, ValueError):
            continue
    grown = True
    while grown:
        more = {c for c, pp in parent.items() if pp in pids and c not in pids}
        pids |= more
        grown = bool(more)
    return sorted(pids)


def _gone(pids) -> bool:
    # a zombie (state Z) has ended; its parent, not this process, reaps it
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat", "rb") as fh:
                if fh.read().rsplit(b")", 1)[1].split()[0] != b"Z":
                    return False
        except (OSError, IndexError):
            continue
    return True


def stop_instance(temp_dir: str, grace_s: float = 2.0, rounds: int = 5) -> int:
    """End every process of the instance in ``temp_dir``.

    SIGTERM, then SIGKILL for those left after ``grace_s`` (Ray's agents ignore SIGTERM), again while a new one
    appears (a raylet may start a worker between two scans).

    Args:
        temp_dir: the instance's folder.
        grace_s: how long each signal is given to work [s].
        rounds: the most scans for processes that (re)appeared.

    Returns:
        How many processes had to be ended.
    """
    ended: set[int] = set()
    for _ in range(rounds):
        pids = processes_in(temp_dir)
        if not pids or _gone(pids):
            break
        ended |= set(pids)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for pid in processes_in(temp_dir) if sig == signal.SIGKILL else pids:
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
            t_end = time.monotonic() + grace_s
            while time.monotonic() < t_end and not _gone(processes_in(temp_dir)):
                time.sleep(0.1)
    return len(ended)


def _remove_folder(temp_dir: str) -> None:
    # only a folder of this package's making: a short "ray-*" folder directly under the temporary root
    if os.path.basename(temp_dir).startswith("ray-") and os.path.isdir(temp_dir) and not os.path.islink(temp_dir):
        shutil.rmtree(temp_dir, ignore_errors=True)


def reap_dead() -> list[str]:
    """End the instances whose driver is gone and remove their folders.

    Returns:
        Their tags.
    """
    done = []
    for tag in sorted(instances()):
        try:
            if driver_alive(tag):
                continue
        except ValueError:              # not a tag of ours
            continue
        stop_instance(parse_tag(tag)[2], grace_s=1.0)
        _remove_folder(parse_tag(tag)[2])
        done.append(tag)
    return done


def start_watchdog(tag: str) -> subprocess.Popen:
    """The watchdog of the instance ``tag``.

    It ends the instance and removes its folder when the pipe from this process closes without :data:`DONE` (the
    driver died). Start it before the instance: it is not one of the instance's processes (its environment does not
    name it).

    Args:
        tag: the instance's tag (:func:`instance_tag`).

    Returns:
        The watchdog's process; its stdin is the pipe (:func:`stop_watchdog` closes it).
    """
    # the tag goes in a variable of another name: neither the watchdog's environment nor its command line
    # (which a search by the temp dir's path reads) makes it one of the instance's processes
    env = {k: v for k, v in os.environ.items() if k != INSTANCE_ENV}
    env[WATCH_ENV] = tag
    # the write end stays in this process only (not inheritable: Ray's children do not hold it open)
    return subprocess.Popen([sys.executable, "-I", "-S", os.path.abspath(__file__)], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, close_fds=True)


def stop_watchdog(dog: subprocess.Popen, timeout: float = 10.0) -> None:
    """Tell the watchdog the instance is shut down (it then exits without scanning) and wait for it.

    Args:
        dog: the watchdog, from :func:`start_watchdog`.
        timeout: how long to wait before killing it [s].
    """
    try:
        dog.stdin.write(DONE)
        dog.stdin.close()
    except OSError:                     # it died: nothing to tell
        pass
    try:
        dog.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        dog.kill()
        dog.wait()


def watch(tag: str, fd: int = 0) -> bool:
    """The watchdog's work: wait until ``fd`` (the pipe from the driver) closes.

    Unless the driver wrote :data:`DONE`, end the instance and remove its folder.

    Args:
        tag: the instance's tag (:func:`instance_tag`).
        fd: the pipe's read end (default stdin).

    Returns:
        Whether it had to.
    """
    got = b""
    while True:
        chunk = os.read(fd, 64)
        if not chunk:
            break
        got += chunk
    if got == DONE:
        return False
    stop_instance(parse_tag(tag)[2])
    _remove_folder(parse_tag(tag)[2])
    return True


if __name__ == "__main__":
    # a Ctrl-C or a SIGTERM sent to the whole process group is the driver's to handle (it shuts the
    # instance down and says so); the watchdog outlives it to end what the driver could not
    for _s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(_s, signal.SIG_IGN)
    watch(os.environ[WATCH_ENV])
