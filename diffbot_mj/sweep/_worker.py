"""What a sweep's worker runs: a chunk of grid points, with OpenBLAS on one thread and MuJoCo's warning text
dropped.

An engine (:mod:`diffbot_mj.sweep._engines`) maps :func:`run_chunk` (threads in the driver's process) or
:func:`run_chunk_quiet` (a Ray worker process of its own) over the chunks; a Ray worker imports this module
and what it imports (:data:`diffbot_mj.sweep._ray_engine.WARM_MODULES`): nothing here draws.
"""

from __future__ import annotations

from contextlib import contextmanager

from ._grid import SweepSpec
from ._point import SETTLE_S, run_point

__all__ = ["one_blas_thread", "run_chunk", "quiet_mujoco", "run_chunk_quiet"]


def _openblas_local_setters() -> list:
    """``openblas_set_num_threads_local`` of every OpenBLAS loaded in this process (numpy's, scipy's)."""
    import ctypes

    out = []
    try:
        with open("/proc/self/maps") as fh:
            libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    except OSError:
        return out
    for lib in libs:
        try:
            fn = ctypes.CDLL(lib).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_int], ctypes.c_int
        out.append(fn)
    return out


@contextmanager
def one_blas_thread():
    """While inside, in this thread only: OpenBLAS runs single-threaded.

    The sweep already keeps every core busy with points; the analytic references' small
    matrix exponentials then wait for OpenBLAS's own threads, which compete with the points
    for the same cores (16 fig9 points of 0.05 s on 2 busy cores: 2.76-3.28 s with OpenBLAS's
    default, 1.09-1.38 s with one thread). OpenBLAS >= 0.3.27 keeps a per-thread count,
    so other threads of the process are untouched.
    """
    setters = _openblas_local_setters()
    old = [fn(1) for fn in setters]
    try:
        yield
    finally:
        for fn, n in zip(setters, old):
            fn(n)


def run_chunk(spec: SweepSpec, start: int, stop: int) -> list[dict]:
    """Rows of points ``start .. stop-1``, in point order.

    Open-loop points are rolled out a few at a time in one ``mujoco.rollout`` (:func:`diffbot_mj.sweep._batch.rows`,
    as many as a batch's trajectories fit in memory); the others one at a time.

    Args:
        spec: the sweep.
        start: the first point's index.
        stop: one past the last point's index.

    Returns:
        The rows, in point order.
    """
    from . import _batch as sweep_batch

    with one_blas_thread():
        if sweep_batch.batchable(spec):
            return sweep_batch.rows(spec, start, stop, run_point, SETTLE_S)
        return [run_point(spec, i) for i in range(start, stop)]


def _drop_warning_text(msg: str) -> None:
    """MuJoCo's warning text goes nowhere: each point's own MjData counts its warnings into its status."""


def quiet_mujoco():
    """While inside: MuJoCo's warnings neither print nor append to MUJOCO_LOG.TXT in the current directory."""
    from ..simulation import mujoco_warnings

    return mujoco_warnings(_drop_warning_text)


def run_chunk_quiet(spec: SweepSpec, start: int, stop: int) -> list[dict]:
    """:func:`run_chunk` in a worker process of its own (Ray): MuJoCo's warning text dropped.

    Args:
        spec: the sweep.
        start: the first point's index.
        stop: one past the last point's index.

    Returns:
        The rows, in point order.
    """
    with quiet_mujoco():
        return run_chunk(spec, start, stop)
