"""Engines that run a sweep's chunks: threads in this process (:class:`ThreadsEngine`), or Ray
(:class:`~diffbot_mj.sweep._ray_engine.RayEngine`), chosen by :func:`make_engine`.

An engine is a context manager with ``workers``, ``startup_s`` (seconds from
entering to ready, measured), ``describe()`` (for the manifest) and
``map_ordered(fn, spec, bounds)``, which calls ``fn(spec, start, stop)`` for
every ``(start, stop)`` in ``bounds`` and yields the results in the order of
``bounds`` while keeping at most ``window`` chunks in flight (memory is bounded
by the chunks in flight, not by the grid).

Both engines run the same pure function on the same inputs, one MjData per
point, so their rows are bit-identical.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

from ._cores import MAX_THREADS_PER_CORE, check_count, usable_cores
from ._ray_engine import RayEngine
from ..errors import UsageError

__all__ = ["ThreadsEngine", "make_engine"]


class ThreadsEngine:
    """Chunks on a pool of threads in this process (MuJoCo releases the GIL while it steps).

    Args:
        threads: pool size, 1 .. 4 x cores (default: this machine's cores).
        window: chunks in flight (default 2 x threads).
    """

    name = "threads"
    #: chunks run in this process (the caller's MuJoCo warning routing applies to them)
    in_process = True

    def __init__(self, threads: int | None = None, window: int | None = None):
        hi = MAX_THREADS_PER_CORE * usable_cores()
        self.workers = check_count("--threads", usable_cores() if threads is None else threads, hi)
        self.window = window or 2 * self.workers
        self.startup_s = 0.0
        self._pool: ThreadPoolExecutor | None = None
        self._depth = 0         # re-entrant: an entered engine can be handed to several sweeps

    def describe(self) -> dict:
        return {"name": self.name, "threads": self.workers}

    def __enter__(self) -> "ThreadsEngine":
        self._depth += 1
        if self._depth > 1:
            return self
        t0 = time.perf_counter()
        self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="sweep")
        self.startup_s = time.perf_counter() - t0
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0 and self._pool is not None:
            # a running chunk finishes (a rollout cannot be stopped midway); queued ones are dropped
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def map_ordered(self, fn: Callable, spec, bounds: Sequence[tuple[int, int]]) -> Iterator[list]:
        assert self._pool is not None, "enter the engine first"
        pending: dict = {}
        done: dict[int, list] = {}
        nxt = sub = 0
        while nxt < len(bounds):
            while sub < len(bounds) and len(pending) + len(done) < self.window:
                pending[self._pool.submit(fn, spec, *bounds[sub])] = sub
                sub += 1
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for f in finished:
                done[pending.pop(f)] = f.result()
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1



def make_engine(name: str, threads: int | None = None, address: str | None = None, workers: int | None = None):
    """The engine of ``--engine NAME`` (options checked; UsageError names the wrong one).

    Args:
        name: ``threads`` or ``ray``.
        threads: the thread pool's size (threads only); None: this machine's cores.
        address: an existing Ray cluster (``HOST:PORT`` or ``auto``; ray only); None: a local instance.
        workers: the Ray instance's CPUs, or with an address chunks in flight / 2 (ray only); None: the
            default of ``RayEngine``.

    Returns:
        A ``ThreadsEngine`` or a ``RayEngine``, not yet entered.

    Raises:
        UsageError: (exit 2) an unknown name, or an option of the other engine.
    """
    if name == "threads":
        if address is not None or workers is not None:
            raise UsageError("--address and --workers are options of --engine ray; with --engine threads use "
                             "--threads N")
        return ThreadsEngine(threads)
    if name == "ray":
        if threads is not None:
            raise UsageError("--threads is an option of --engine threads; with --engine ray use --workers N")
        return RayEngine(address, workers)
    raise UsageError(f"--engine {name!r}: unknown; known: threads, ray")
