"""What a sweep costs against its floor, and the analytic references its points share.

* **The floor**: a map can go no faster than MuJoCo stepping its points. The
  floor is the plugin robot's own ``mujoco.rollout`` rate on one core, in steps
  per second, measured in the same run (:func:`floor_rate`: point 0's robot,
  settled, rolled out on the calling thread with nothing else of the sweep
  running, once before the points and once after them). A sweep's throughput
  is the MuJoCo steps its points took per second of sweep time per worker;
  their ratio (:func:`throughput`) is 1 when every worker does nothing but step, and the rest of a point (building, settling,
  recording, the references, predictions, classification, writing) is what
  keeps it below.
* **Shared references**: the rigid-body and paper models do not read the fields
  in :data:`UNUSED_BY_REFERENCES` (friction, gravity, the rotor bodies, the
  compliant contact, the sample period), so a grid over one of those (or over
  the closed-loop design's T_s) has as many distinct references as it has
  distinct other parameters. :func:`shared_references` computes each once per
  process and keeps the most recent ones (:data:`CACHE_BYTES`); their arrays are
  read-only, so a reader cannot change another point's reference.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, fields

import numpy as np

from analytic import Params

__all__ = ["UNUSED_BY_REFERENCES", "CACHE_BYTES", "FLOOR_STEPS", "reference_key", "shared_references",
           "clear_references", "Floor", "floor_rate", "cpu_seconds", "Throughput", "throughput"]

#: Params fields neither analytic model reads (tests/test_sweep_cost.py changes each and checks the references
#: bit for bit): friction and gravity enter only the load predictions and MuJoCo; the rotor bodies, h_T and the
#: compliant contact only the MuJoCo robot (and the loads); T_s only the closed loop's controller
UNUSED_BY_REFERENCES = ("mu", "g", "rotor_mass", "rotor_radius", "gear_sense", "h_T", "T_s", "k_wheel", "c_wheel",
                        "k_caster", "c_caster", "mu_caster")
_USED = tuple(f.name for f in fields(Params) if f.name not in UNUSED_BY_REFERENCES)

#: the references kept per process: a full-length fig9 pair is 8.6 MB (20,001 samples x 27 columns x 2 models)
CACHE_BYTES = 64 * 2**20
#: steps of the floor's rollout in a sweep (at most the sweep's own n_steps): 2 s of fig9, ~45 ms on a quiet core
FLOOR_STEPS = 2000

_LOCK = threading.Lock()
_CACHE: "OrderedDict[tuple, object]" = OrderedDict()


class _Pending:
    """A reference another thread is computing."""

    def __init__(self):
        self.done = threading.Event()
        self.value: dict | None = None


def reference_key(sc, p: Params, dt: float) -> tuple:
    """What the analytic references of scenario ``sc`` at parameters ``p`` on step ``dt`` depend on."""
    return (sc, float(dt), tuple(getattr(p, f) for f in _USED))


def _nbytes(refs: dict) -> int:
    return sum(tr.data.nbytes for tr in refs.values())


def shared_references(sc, p: Params, dt: float, compute) -> dict:
    """``compute()`` (``{"rigid": Trajectory, "paper": Trajectory}``) once per :func:`reference_key`.

    Threads asking for a reference another thread is computing wait for it; a failed computation
    is not kept (each asker then computes, and fails, itself).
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


@dataclass(frozen=True)
class Floor:
    """The floor's rollout: ``steps`` MuJoCo steps in ``wall_s`` seconds, ``cpu_s`` of them on this thread's CPU."""

    steps: int
    wall_s: float
    cpu_s: float

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s

    def combined(self, other: "Floor") -> "Floor":
        """Both rollouts as one (their steps and seconds added)."""
        return Floor(self.steps + other.steps, self.wall_s + other.wall_s, self.cpu_s + other.cpu_s)

    @property
    def steps_per_cpu_s(self) -> float:
        return self.steps / self.cpu_s if self.cpu_s > 0 else float("nan")


def floor_rate(spec, index: int = 0, steps: int | None = None) -> Floor:
    """The plugin robot's rollout on this thread: point ``index``'s robot settled at rest, then ``steps``
    (default ``min(n_steps, FLOOR_STEPS)``) steps of its inputs in one ``mujoco.rollout``."""
    import mujoco
    from mujoco import rollout

    from .robot import build_model
    from .runner import scenario_controls, settle

    n = min(spec.n_steps, FLOOR_STEPS) if steps is None else int(steps)
    p, sc = spec.point_params(index), spec.point_scenario(index)
    bm = build_model(p, dt=spec.dt, integrator=spec.integrator, motor="plugin", physics=spec.physics)
    d = mujoco.MjData(bm.model)
    settle(bm, d, sc.alpha0, 0.5)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(bm.model, kind))
    mujoco.mj_getState(bm.model, d, s0, kind)
    U, _ = scenario_controls(sc, n, spec.dt)
    ctrl = np.zeros((n, bm.model.nu))
    ctrl[:, bm.ids["act_L"]], ctrl[:, bm.ids["act_P"]] = U[:n, 0], U[:n, 1]
    d1 = mujoco.MjData(bm.model)
    c0, t0 = time.thread_time(), time.perf_counter()
    rollout.rollout(bm.model, d1, s0[None], ctrl[None])      # one thread: this one
    return Floor(n, time.perf_counter() - t0, time.thread_time() - c0)


def cpu_seconds() -> float:
    """User + system CPU seconds of this process so far (every thread; not Ray's worker processes)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


@dataclass(frozen=True)
class Throughput:
    """A map's MuJoCo stepping against the floor.

    Attributes:
        steps: MuJoCo rollout steps of the points computed (n_steps each; settling not counted).
        seconds: sweep time of those points [s]; workers: the engine's threads or Ray workers.
        floor_steps_per_s: the floor's rollout rate on one core in the same run [steps/s].
        cpu_seconds: CPU seconds this process got while the points ran (None: they ran in other
            processes, Ray); floor_steps_per_cpu_s: the floor's steps per CPU second of its thread.
            On a machine shared with other work, wall seconds x workers overstates the cores the map
            had; per CPU second the two rates compare what each got.
    """

    steps: int
    seconds: float
    workers: int
    floor_steps_per_s: float
    cpu_seconds: float | None = None
    floor_steps_per_cpu_s: float | None = None

    def __post_init__(self):
        if self.steps < 0 or self.workers < 1 or not self.seconds >= 0 or not self.floor_steps_per_s > 0:
            raise ValueError(f"Throughput({self.steps}, {self.seconds}, {self.workers}, {self.floor_steps_per_s}): "
                             "steps >= 0, seconds >= 0, workers >= 1 and a floor > 0 steps/s expected")

    @property
    def steps_per_s_per_core(self) -> float:
        return self.steps / (self.seconds * self.workers) if self.seconds > 0 else float("nan")

    @property
    def ratio(self) -> float:
        """Achieved steps/s/core over the floor's (1: every worker only steps)."""
        return self.steps_per_s_per_core / self.floor_steps_per_s

    @property
    def cpu_ratio(self) -> float | None:
        """Steps per CPU second of the map over the floor's (None without both CPU times)."""
        if not self.cpu_seconds or not self.floor_steps_per_cpu_s or not math.isfinite(self.floor_steps_per_cpu_s):
            return None
        return self.steps / self.cpu_seconds / self.floor_steps_per_cpu_s

    def line(self) -> str:
        cpu = self.cpu_ratio
        return (f"throughput {self.steps_per_s_per_core:,.0f} MuJoCo steps/s per core on {self.workers} worker(s) "
                f"= {self.ratio:.2f} x the floor (the plugin's own rollout: {self.floor_steps_per_s:,.0f} steps/s "
                "on one core, this run)" + (f"; per CPU second this process got, {cpu:.2f} x" if cpu else ""))

    def as_dict(self) -> dict:
        return {"steps": self.steps, "seconds": self.seconds, "workers": self.workers,
                "floor_steps_per_s": self.floor_steps_per_s, "steps_per_s_per_core": self.steps_per_s_per_core,
                "ratio_to_floor": self.ratio, "cpu_seconds": self.cpu_seconds,
                "floor_steps_per_cpu_s": self.floor_steps_per_cpu_s, "cpu_ratio_to_floor": self.cpu_ratio}


def throughput(spec, points: int, seconds: float, workers: int, floor: Floor,
               cpu_seconds: float | None = None) -> Throughput:
    """The :class:`Throughput` of ``points`` points of ``spec`` computed in ``seconds`` on ``workers``."""
    return Throughput(int(points) * spec.n_steps, float(seconds), int(workers), floor.steps_per_s,
                      cpu_seconds, floor.steps_per_cpu_s if cpu_seconds is not None else None)
