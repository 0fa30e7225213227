"""Wall-clock seconds by stage, summed over every thread of this process while a clock runs.

A sweep point's code marks its stages (``with stage("physics"): ...``); nothing is
timed unless :func:`clocking` is active, and then each stage costs two
``perf_counter`` calls and one locked addition (about 1 us, against a point's
tens of milliseconds). Stages nest by name: a ``physics`` stage (MuJoCo's rollout
call) inside ``compare`` is counted as ``compare/physics``, inside the
convergence reruns as ``convergence/physics``; an outer stage's seconds include
its inner ones.
Worker processes (Ray) keep their own clocks: only this process's stages are
counted.
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager

__all__ = ["stage", "add", "clocking", "StageTimes"]

_LOCK = threading.Lock()
_ACTIVE: list["StageTimes"] = []
_PATH = threading.local()          # this thread's enclosing stage names


class StageTimes:
    """Seconds and calls per stage name (filled while :func:`clocking` is active)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.calls[name] = self.calls.get(name, 0) + 1


class stage:
    """``with stage(name):`` adds the block's wall seconds to every active clock (a no-op otherwise).

    Args:
        name: the stage's name; nested stages are recorded under ``outer/inner``.
    """

    __slots__ = ("name", "t0", "path")

    def __init__(self, name: str):
        self.name = name
        self.t0 = 0.0
        self.path = None

    def __enter__(self) -> "stage":
        if _ACTIVE:
            stack = _stack()
            stack.append(self.name)
            self.path = "/".join(stack)
            self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        if self.path is not None:
            dt = time.perf_counter() - self.t0
            _stack().pop()
            with _LOCK:
                for clock in _ACTIVE:
                    clock.add(self.path, dt)
            self.path = None


def _stack() -> list[str]:
    st = getattr(_PATH, "names", None)
    if st is None:
        st = _PATH.names = []
    return st


@contextmanager
def clocking():
    """While inside: every :class:`stage` of every thread of this process adds to the yielded clock."""
    clock = StageTimes()
    with _LOCK:
        _ACTIVE.append(clock)
    try:
        yield clock
    finally:
        with _LOCK:
            _ACTIVE.remove(clock)


def add(name: str, seconds: float) -> None:
    """Add ``seconds`` measured elsewhere (e.g. a callee's own timings) to stage ``name`` of every active clock.

    Args:
        name: the stage's name, under the stages open now.
        seconds: the wall time to add [s].
    """
    if _ACTIVE:
        path = "/".join([*_stack(), name])
        with _LOCK:
            for clock in _ACTIVE:
                clock.add(path, seconds)
