"""The analytic references a sweep's points share.

The rigid-body and paper models do not read the fields in :data:`UNUSED_BY_REFERENCES` (friction, gravity,
the rotor bodies, the compliant contact, the sample period), so a grid over one of those (or over the
closed-loop design's T_s) has as many distinct references as it has distinct other parameters.
:func:`shared_references` computes each once per process (a thread that asks for one another thread is
computing waits for it) and keeps the most recent ones (:data:`CACHE_BYTES`); their arrays are read-only, so a
reader cannot change another point's reference, and a computation that fails is not kept.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import fields


from analytic import Params

__all__ = ["UNUSED_BY_REFERENCES", "CACHE_BYTES", "reference_key", "shared_references", "clear_references"]


#: Params fields neither analytic model reads (tests/test_sweep_cost.py changes each and checks the references
#: bit for bit): friction and gravity enter only the load predictions and MuJoCo; the rotor bodies, h_T and the
#: compliant contact only the MuJoCo robot (and the loads); T_s only the closed loop's controller
UNUSED_BY_REFERENCES = ("mu", "g", "rotor_mass", "rotor_radius", "gear_sense", "h_T", "T_s", "k_wheel", "c_wheel",
                        "k_caster", "c_caster", "mu_caster")


_USED = tuple(f.name for f in fields(Params) if f.name not in UNUSED_BY_REFERENCES)


#: the references kept per process: a full-length fig9 pair is 8.6 MB (20,001 samples x 27 columns x 2 models)
CACHE_BYTES = 64 * 2**20


_LOCK = threading.Lock()


_CACHE: "OrderedDict[tuple, object]" = OrderedDict()


class _Pending:
    """A reference another thread is computing."""

    def __init__(self):
        self.done = threading.Event()
        self.value: dict | None = None


def reference_key(sc, p: Params, dt: float) -> tuple:
    """What the analytic references of scenario ``sc`` at parameters ``p`` on step ``dt`` depend on.

    Args:
        sc: the scenario.
        p: the parameters (only the fields the references read count, not :data:`UNUSED_BY_REFERENCES`).
        dt: the step [s].

    Returns:
        The key (scenario, dt, the fields the references read).
    """
    return (sc, float(dt), tuple(getattr(p, f) for f in _USED))


def _nbytes(refs: dict) -> int:
    return sum(tr.data.nbytes for tr in refs.values())


def shared_references(sc, p: Params, dt: float, compute) -> dict:
    """``compute()`` (``{"rigid": Trajectory, "paper": Trajectory}``) once per :func:`reference_key`.

    Threads asking for a reference another thread is computing wait for it; a failed computation
    is not kept (each asker then computes, and fails, itself).

    Args:
        sc: the scenario.
        p: the parameters.
        dt: the step [s].
        compute: makes the references, called without arguments when none is kept for this key.

    Returns:
        ``{"rigid": Trajectory, "paper": Trajectory}``, their arrays read-only (shared with other points).
    """
    key = reference_key(sc, p, dt)
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is None:
            mine = _CACHE[key] = _Pending()
        else:
            _CACHE.move_to_end(key)
    if isinstance(hit, _Pending):
        hit.done.wait()
        return hit.value if hit.value is not None else compute()
    if hit is not None:
        return hit
    try:
        refs = compute()
        for tr in refs.values():
            tr.data.flags.writeable = False
    except BaseException:
        with _LOCK:
            _CACHE.pop(key, None)
        mine.done.set()
        raise
    with _LOCK:
        _CACHE[key] = refs
        total = sum(_nbytes(v) for v in _CACHE.values() if isinstance(v, dict))
        for k in list(_CACHE):             # the least recently used first (this one too, beyond the budget)
            if total <= CACHE_BYTES:
                break
            if isinstance(_CACHE[k], dict):
                total -= _nbytes(_CACHE.pop(k))
    mine.value = refs
    mine.done.set()
    return refs


def clear_references() -> None:
    """Forget every kept reference (a benchmark measuring the unshared cost)."""
    with _LOCK:
        _CACHE.clear()
