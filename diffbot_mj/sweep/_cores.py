"""How many workers a sweep may have: the cores this process may run on, and a thread or worker count checked
against them (at most :data:`MAX_THREADS_PER_CORE` a core). Both engines (:mod:`diffbot_mj.sweep._engines`,
:mod:`diffbot_mj.sweep._ray_engine`) check their counts here."""

from __future__ import annotations

import os

from ..errors import UsageError

__all__ = ["MAX_THREADS_PER_CORE", "usable_cores", "check_count"]


MAX_THREADS_PER_CORE = 4        # oversubscription beyond this only adds switching


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity), else the machine's count.

    Returns:
        At least 1.
    """
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def check_count(option: str, value, hi: int) -> int:
    """A worker/thread count, checked: a whole number in 1..hi (UsageError naming the range).

    Args:
        option: the option named in a refusal, e.g. "--threads".
        value: the count given.
        hi: the largest count allowed.

    Returns:
        ``value``.

    Raises:
        UsageError: ``value`` is not a whole number in 1..hi.
    """
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
        raise UsageError(f"{option} {value!r}: must be a whole number from 1 to {hi} "
                         f"(this machine has {usable_cores()} core(s); at most {MAX_THREADS_PER_CORE} per core)")
    return value
