"""The Ray engine of a sweep: its chunks on a local Ray instance that listens on 127.0.0.1 only, or on an existing
cluster (``--address``).

:class:`RayEngine` is an engine as :mod:`diffbot_mj.sweep._engines` describes one (``workers``, ``startup_s``,
``describe()``, ``map_ordered``). A local instance is started through Ray's public options, bound to loopback,
with its workers' imports warmed (:data:`WARM_MODULES`); its processes end with the sweep however the sweep
ends: a watchdog (:mod:`diffbot_mj.sweep._ray_reaper`) outlives a killed driver and stops every process that
uses the instance's folder (:func:`stop_processes_using`), and the folders of instances whose driver is gone
are removed (:func:`clean_dead_instances`).
"""

from __future__ import annotations

import os
import secrets
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from . import _ray_reaper as ray_reaper
from ._cores import MAX_THREADS_PER_CORE, check_count, usable_cores
from ..errors import UsageError, Interrupted, critical_enter, critical_leave

__all__ = ["RAY_CLUSTER_ENV", "RAY_NO_FAILURE_HANDLER_ENV", "WARM_MODULES", "stop_processes_using",
           "clean_dead_instances", "RayEngine"]


@contextmanager
def _keep_sigterm():
    """ray.init replaces the SIGTERM handler with sys.exit(15); the sweep's own (exit 128 + 15, rows kept) stays."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGTERM) if main else None
    try:
        yield
    except SystemExit as e:
        # a SIGTERM while ray.init runs meets Ray's handler (sys.exit(15)): it is the signal, exit 128 + 15
        # with the instance shut down, as a SIGTERM at any other moment (a loaded machine: init took 20 s)
        if main and e.code == signal.SIGTERM and signal.getsignal(signal.SIGTERM) is not old:
            raise Interrupted(signal.SIGTERM) from None
        raise
    finally:
        if main and old is not None:
            signal.signal(signal.SIGTERM, old)


#: Ray's switch for clusters of several hosts: "0" keeps a local instance's node address 127.0.0.1 (otherwise
#: Ray turns 127.0.0.1 into this machine's outward address so that other hosts could join); Ray reads it once,
#: when ray is imported
RAY_CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


#: Ray's switch for the driver's C++ failure-signal handler (abseil's), read once, when ray is imported. On,
#: the core worker started inside ``ray.init`` takes SIGTERM from Python: a SIGTERM in that window aborted the
#: driver (exit -6, "*** SIGTERM received", 1 of 44 signalled Ray fault trials) instead of the sweep's exit
#: 143 with the instance shut down. Set only while the driver imports ray: the workers, which import ray
#: themselves, keep their crash handler.
RAY_NO_FAILURE_HANDLER_ENV = "RAY_DISABLE_FAILURE_SIGNAL_HANDLER"

#: not empty once this module imported ray with those settings
_RAY_ON_LOOPBACK: list[bool] = []


def _import_ray_on_loopback() -> None:
    """Import ray with multi-host clusters off (:data:`RAY_CLUSTER_ENV` = 0 while it is imported) and the
    driver's C++ failure-signal handler off (:data:`RAY_NO_FAILURE_HANDLER_ENV`; a ray imported earlier by
    someone else keeps its own, and ``_keep_sigterm`` then narrows the window it can abort in).

    Raises:
        UsageError: Ray is not installed, or this process imported it earlier without that setting
            (a local instance would then listen beyond loopback).
    """
    import sys

    if "ray" in sys.modules:
        if not _RAY_ON_LOOPBACK and os.environ.get(RAY_CLUSTER_ENV) != "0":
            raise UsageError(f"--engine ray: this process imported ray before diffbot_mj without {RAY_CLUSTER_ENV}=0, "
                             "so a local Ray instance would listen beyond 127.0.0.1; set it before importing ray")
        return
    saved = {k: os.environ.get(k) for k in (RAY_CLUSTER_ENV, RAY_NO_FAILURE_HANDLER_ENV)}
    os.environ[RAY_CLUSTER_ENV] = "0"
    os.environ[RAY_NO_FAILURE_HANDLER_ENV] = "1"
    try:
        import ray  # noqa: F401
    except ImportError:
        raise UsageError("--engine ray needs Ray, an optional dependency: pip install 'diffbot-mj[ray]'") from None
    else:
        _RAY_ON_LOOPBACK.append(True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: what a Ray worker imports before the sweep's clock starts (the modules of the chunk function)
WARM_MODULES = ("mujoco", "diffbot_mj.sweep._worker")


def _warm(modules: Sequence[str]) -> int:
    """Import what a chunk needs (counted as start-up, not as sweep time); the worker's PID."""
    import importlib

    for m in modules:
        importlib.import_module(m)
    return os.getpid()


_DRIVER_FILE = "diffbot-driver.pid"


#: the longest the driver waits for a chunk without looking at the signals that came [s]
_WAIT_S = 0.25


def _processes_using(path: str) -> list[int]:
    """PIDs (not this one) of the local Ray instance living in ``path`` (:func:`ray_reaper.processes_in`:
    by environment, command line, files held open under ``path``, descent)."""
    return ray_reaper.processes_in(path)


def stop_processes_using(path: str, grace_s: float = 2.0) -> int:
    """End every process of the Ray instance living in ``path``.

    SIGTERM, then SIGKILL for those that ignore it, as Ray's agents do, again while new ones appear.

    Args:
        path: the instance's temporary folder.
        grace_s: how long each signal is given to work [s].

    Returns:
        The number that had to be ended.
    """
    return ray_reaper.stop_instance(path, grace_s=grace_s)


def _driver_file_alive(marker: Path) -> bool | None:
    """Whether the driver named in an instance folder's driver file (``PID START``) still runs; None if
    the folder has no readable driver file (not this package's)."""
    try:
        fields = marker.read_text().split()
        pid = int(fields[0])
        start = int(fields[1]) if len(fields) > 1 else None
    except (OSError, ValueError, IndexError):
        return None
    return ray_reaper.driver_alive(f"{pid}:{start}:{marker.parent}")


def clean_dead_instances(root: str = "/tmp") -> list[str]:
    """End the local Ray instances of sweeps whose driver died and whose watchdog did not end them.

    (SIGKILL cannot clean up; the watchdog was killed along with it.) Their processes ended
    (:func:`ray_reaper.processes_in`; by their environment even where their folder is gone) and their temporary
    folders removed. Only folders marked with this package's driver file are touched.

    Args:
        root: the folder holding the instances' ``ray-*`` folders.

    Returns:
        The temporary folders of the instances ended.
    """
    done = [parse[2] for parse in map(ray_reaper.parse_tag, ray_reaper.reap_dead())]
    for d in sorted(Path(root).glob("ray-*")):
        if _driver_file_alive(d / _DRIVER_FILE) is not False:
            continue                         # its driver still runs, or not a folder of ours
        stop_processes_using(str(d), grace_s=1.0)
        shutil.rmtree(d, ignore_errors=True)
        if str(d) not in done:
            done.append(str(d))
    return done


class RayEngine:
    """Chunks as Ray tasks (retried when a worker dies).

    Without ``address`` a local Ray instance is started for the sweep and shut
    down after it, every process bound to 127.0.0.1 (node IP, GCS, raylet,
    workers, agents), no dashboard, no usage statistics, its temporary
    directory a short path under /tmp (Unix socket paths are limited to 107
    bytes) removed at the end. With ``address`` (``HOST:PORT`` or ``auto``) the
    chunks run on that existing cluster, which is left running.

    Args:
        address: an existing cluster, or None for a local instance.
        workers: CPUs of the local instance (default this machine's cores) or, with an
            address, chunks in flight / 2 (default the cluster's CPUs).
        max_retries: how often a chunk whose worker died is run again.
        window: chunks in flight (default 2 x workers).
        warm_modules: the modules every worker imports when the engine starts (counted as start-up, not as
            sweep time).

    Raises:
        UsageError: an empty ``address``, or a ``workers`` count out of range.
    """

    name = "ray"
    #: chunks run in worker processes of their own
    in_process = False
    # Ray resolves "127.0.0.1" to the machine's outward IP unless told it is not part of a cluster of hosts
    #: RAY_worker_niceness: Ray starts its workers at nice 15 unless told otherwise; beside any other work on
    #: the machine (the driver's own, a second program) such a worker gets about 36/1024 of a core's share
    #: (measured: 8 full-length fig9 points in 176 s, 0.04 x the floor, against 13.5 s on the threads engine
    #: at load 6; the workers at 4 % CPU). A map's workers are its computation: they run at the driver's
    #: priority, as the threads engine's do.
    _LOCAL_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
                  "RAY_DISABLE_IMPORT_WARNING": "1", "RAY_worker_niceness": "0"}

    def __init__(self, address: str | None = None, workers: int | None = None, max_retries: int = 3,
                 window: int | None = None, warm_modules: Sequence[str] = WARM_MODULES):
        _import_ray_on_loopback()
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise UsageError(f"--address {address!r}: give HOST:PORT of a running Ray cluster's GCS, or 'auto'")
        self.address = address
        hi = MAX_THREADS_PER_CORE * usable_cores() if address is None else 100_000
        self.workers = None if workers is None else check_count("--workers", workers, hi)
        if self.workers is None and address is None:
            self.workers = usable_cores()
        self.max_retries = max_retries
        self._window = window
        self.startup_s = 0.0
        self.temp_dir: str | None = None
        self._watchdog = None
        self.worker_pids: set[int] = set()
        self._saved_env: dict[str, str | None] = {}
        self._remotes: dict = {}
        self._warm_modules = tuple(warm_modules)
        self._depth = 0

    @property
    def window(self) -> int:
        return self._window or 2 * (self.workers or 1)

    def describe(self) -> dict:
        import ray

        return {"name": self.name, "address": self.address or "local (127.0.0.1)", "workers": self.workers,
                "ray": ray.__version__}

    def __enter__(self) -> "RayEngine":
        import ray

        self._depth += 1
        if self._depth > 1:
            return self
        t0 = time.perf_counter()
        try:
            with _keep_sigterm():
                self._start(ray)
        except BaseException:            # a signal during ray.init: the half-started instance goes too
            if self._depth > 0:
                self._depth = 1
                self.__exit__(None, None, None)
            raise
        try:
            warm = ray.remote(num_cpus=1)(_warm)
            self.worker_pids = set(ray.get([warm.remote(self._warm_modules) for _ in range(self.workers)]))
            # where ray was imported before this module (its failure handler on), the core worker can put
            # abseil's C-level SIGTERM handler in place after ray.init returned (abort, exit -6): set ours again
            with _keep_sigterm():
                pass
        except BaseException:            # SIGTERM while warming up: still shut the instance down
            self._depth = 1
            self.__exit__(None, None, None)
            raise
        self.startup_s = time.perf_counter() - t0
        return self

    def _start(self, ray) -> None:
        if self.address is None:
            for k, v in self._LOCAL_ENV.items():
                self._saved_env[k] = os.environ.get(k)
                os.environ[k] = v
            clean_dead_instances()
            self.temp_dir = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
            tag = ray_reaper.instance_tag(self.temp_dir)
            with open(os.path.join(self.temp_dir, _DRIVER_FILE), "w") as fh:
                fh.write(f"{tag.split(':')[0]} {tag.split(':')[1]}\n")
            # the instance dies with this process however it dies: a SIGKILL leaves no cleanup to this
            # process, so the watchdog (started first, not one of the instance's processes) ends it
            self._watchdog = ray_reaper.start_watchdog(tag)
            # the token authenticating this instance's processes stays inside its temp dir, not in ~/.ray
            self._saved_env["RAY_AUTH_TOKEN_PATH"] = os.environ.get("RAY_AUTH_TOKEN_PATH")
            token = os.path.join(self.temp_dir, "auth_token")
            fd = os.open(token, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "w") as fh:
                fh.write(secrets.token_hex(32))
            os.environ["RAY_AUTH_TOKEN_PATH"] = token
            # Ray's temporary root (its sessions, sockets, address file) is this short folder
            self._saved_env["RAY_TMPDIR"] = os.environ.get("RAY_TMPDIR")
            os.environ["RAY_TMPDIR"] = self.temp_dir
            try:
                # "local": a new instance even when RAY_ADDRESS names a cluster; its node address is
                # 127.0.0.1 because ray was imported with multi-host clusters off (_import_ray_on_loopback)
                # every process the instance starts inherits the tag (workers and agents from the raylet,
                # which inherits it here); children this process starts later do not
                os.environ[ray_reaper.INSTANCE_ENV] = tag
                try:
                    ray.init(address="local", num_cpus=self.workers, include_dashboard=False, log_to_driver=False,
                             logging_level="WARNING", configure_logging=False)
                finally:
                    os.environ.pop(ray_reaper.INSTANCE_ENV, None)
            except Exception as e:
                self._depth = 1
                self.__exit__(None, None, None)
                raise UsageError(f"--engine ray: could not start a local Ray instance: {e}") from None
            beyond = sorted({n["NodeManagerAddress"] for n in ray.nodes()} - {"127.0.0.1"})
            if beyond:
                self._depth = 1
                self.__exit__(None, None, None)
                raise UsageError(f"--engine ray: the local Ray instance came up on {', '.join(beyond)}, not "
                                 "127.0.0.1; refusing to run beyond loopback")
        else:
            self._check_reachable()
            try:
                ray.init(address=self.address, log_to_driver=False, logging_level="WARNING", configure_logging=False)
            except Exception as e:
                self._depth = 0
                raise UsageError(f"--address {self.address}: could not connect to a Ray cluster there: {e}") from None
            if self.workers is None:
                self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def __exit__(self, *exc) -> None:
        critical_enter()                # a second signal must not cut the shutdown short (orphans)
        try:
            self._shutdown()
        finally:
            try:
                critical_leave()
            except Interrupted:
                if exc[0] is None:
                    raise

    def _check_reachable(self) -> None:
        """A HOST:PORT address must answer before Ray is asked (its own message for a closed port speaks of
        token authentication)."""
        import socket

        host, sep, port = self.address.rpartition(":")
        if not sep or self.address in ("auto", "local"):
            return
        if not port.isdigit() or not 0 < int(port) < 65536 or not host:
            raise UsageError(f"--address {self.address!r}: expected HOST:PORT of a Ray cluster's GCS (PORT 1..65535), "
                             "or 'auto'")
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=5.0):
                pass
        except OSError as e:
            self._depth = 0
            raise UsageError(f"--address {self.address}: no Ray cluster answers there ({e.strerror or e}); start "
                             "one (ray start --head) or leave --address out for a local instance") from None

    def _shutdown(self) -> None:
        import ray

        self._depth -= 1
        if self._depth > 0:
            return
        self._remotes = {}              # bound to this instance of Ray
        if ray.is_initialized():
            try:
                # ray.shutdown leaves SIGTERM at SIG_DFL in C while Python still names the sweep's handler
                # (measured: /proc/self/status SigCgt loses bit 15): a SIGTERM after it killed the driver
                # before its commit (exit -15, .OUT.tmp and OUT.lock left); the handler is set again
                with _keep_sigterm():
                    ray.shutdown()
            except Exception:           # noqa: BLE001 - the processes are ended below in any case
                pass
        if self.temp_dir is not None:
            # ray.shutdown leaves agents that ignore SIGTERM (and, when interrupted, more): end every process
            # of this instance before its folder goes
            stop_processes_using(self.temp_dir)
        for k, v in self._saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        self._saved_env = {}
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None
        if self._watchdog is not None:
            ray_reaper.stop_watchdog(self._watchdog)
            self._watchdog = None

    def map_ordered(self, fn: Callable, spec, bounds: Sequence[tuple[int, int]]) -> Iterator[list]:
        import ray

        assert self._depth > 0, "enter the engine first"
        remote = self._remotes.get(fn)
        if remote is None:
            remote = self._remotes[fn] = ray.remote(max_retries=self.max_retries, num_cpus=1)(fn)
        spec_ref = ray.put(spec)
        pending: dict = {}
        done: dict[int, list] = {}
        nxt = sub = 0
        try:
            while nxt < len(bounds):
                while sub < len(bounds) and len(pending) + len(done) < self.window:
                    pending[remote.remote(spec_ref, *bounds[sub])] = sub
                    sub += 1
                # with a timeout, so that the interpreter runs a signal's handler within it: without one
                # ray.wait blocks in C until a chunk ends, and a SIGINT to a map of full-length points waited
                # for the chunk (64 points, a minute and more) before the sweep stopped
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=_WAIT_S)
                for r in ready:
                    k = pending.pop(r)
                    try:
                        done[k] = ray.get(r)
                    except ray.exceptions.RayError as e:
                        raise RuntimeError(f"chunk of points {bounds[k][0]}..{bounds[k][1] - 1} failed on Ray "
                                           f"after {self.max_retries} retries: {e}") from None
                while nxt in done:
                    yield done.pop(nxt)
                    nxt += 1
        finally:
            for r in pending:
                ray.cancel(r, force=True)
