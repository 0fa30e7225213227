"""What a sweep costs against its floor (the references its points share: :mod:`diffbot_mj.sweep._references`).

* **The floor**: a map can go no faster than MuJoCo stepping its points. The
  floor is the plugin robot's own ``mujoco.rollout`` rate per core, in steps
  per second, measured in the same run (:class:`FloorRun`: point 0's robot,
  settled, rolled out with nothing else of the sweep running, the first half of
  its run before the points and the second half after them, on as many threads
  at once as the map has workers). The whole run, because a step's cost changes
  along it (fig9: its first 2 s step ~9 % faster than the whole 20 s); as many
  threads as workers, because a machine shared with other work gives a process's
  threads together what it gives one thread alone (Linux's autogroup shares a
  core by session, not by thread), so a one-thread floor would be measured with
  more CPU per thread than the map's workers get. A sweep's throughput
  is the MuJoCo steps its points took per second of sweep time per worker;
  their ratio (:func:`throughput`) is 1 when every worker does nothing but step, and the rest of a point (building, settling,
  recording, the references, predictions, classification, writing) is what
  keeps it below.
* **The floor of its simulators**: a sweep with Drake (``simulators=("mujoco",
  "drake")``) also measures Drake's own stepping of point 0's run
  (:class:`DrakeFloorRun`: the step's duty and ``Simulator.AdvanceTo``, nothing
  recorded, on as many threads as workers, half of :data:`DRAKE_FLOOR_STEPS`
  before the points and half after); a point's floor is its MuJoCo steps at MuJoCo's floor plus its own
  Drake run's stepping (the CPU seconds it spent in ``AdvanceTo``, at the floor
  run's share of a core), in core-seconds, and the ratio is their sum over the
  map's (:class:`Throughput`, which says why each point's own stepping and why
  the first-event studies are not counted).
  On threads the Drake copies share the GIL (the motors are a Python system
  stepped at every step), as the map's workers do: measured, two threads of the
  floor sleep about half their time, and the per-CPU-second ratio is the fair one.
* **Where the workers' time went** (:func:`sched_seconds`): Linux's per-thread
  scheduler statistics split a map's thread-seconds into on a CPU, runnable but
  waiting for one (other work on the machine), and asleep (the GIL, waiting for
  work, writing): the first is what the map got, the second is load, the third
  is the map's own serial sections.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

import numpy as np


__all__ = ["FLOOR_STEPS", "DRAKE_FLOOR_STEPS", "Floor", "FloorRun", "DrakeFloorRun", "floor_rate", "cpu_seconds", "sched_seconds", "Throughput",
           "throughput"]

#: steps of the floor's rollout in a sweep (at most the sweep's own n_steps): a whole fig9 run, ~0.45 s on a
#: quiet core, half before the points and half after them
FLOOR_STEPS = 20_000

#: steps of Drake's floor run in a sweep with Drake (at most its run's n_steps + 1): half before the points, half
#: after. The run measures the share of a core a thread stepping Drake gets beside the map's other work and the
#: GIL; the cost of a step comes from each point's own run (Throughput), so a whole run (~10 CPU s for fig9's 20 s,
#: on every worker) would buy nothing more
DRAKE_FLOOR_STEPS = 2_000

@dataclass(frozen=True)
class Floor:
    """The floor's rollout: ``steps`` MuJoCo steps (all threads together) in ``wall_s`` seconds on ``threads`` threads.

    The threads run at once; ``cpu_s`` CPU seconds of this process during it.

    Attributes:
        steps: the steps, all threads together.
        wall_s: the rollout's wall time [s].
        cpu_s: this process's CPU seconds during it [s].
        threads: the threads that rolled out at once.
    """

    steps: int
    wall_s: float
    cpu_s: float
    threads: int = 1

    @property
    def steps_per_s(self) -> float:
        """Steps per second per thread (per core)."""
        return self.steps / (self.wall_s * self.threads)

    def combined(self, other: "Floor") -> "Floor":
        """Both rollouts as one (their steps and seconds added; the same thread count)."""
        if other.threads != self.threads:
            raise ValueError(f"Floor.combined: {self.threads} and {other.threads} threads; expected the same")
        return Floor(self.steps + other.steps, self.wall_s + other.wall_s, self.cpu_s + other.cpu_s, self.threads)

    @property
    def steps_per_cpu_s(self) -> float:
        return self.steps / self.cpu_s if self.cpu_s > 0 else float("nan")


class FloorRun:
    """The floor's robot, ready to roll out.

    Point ``index``'s plugin robot settled at rest with its inputs for ``steps`` (default ``min(n_steps,
    FLOOR_STEPS)``) steps; :meth:`measure` rolls out the next part of that run (from where the previous part stopped,
    its state and warmstart carried) on ``threads`` identical copies at once, one ``mujoco.rollout`` over them on
    MuJoCo's own thread pool.

    Args:
        spec: the sweep.
        index: the point whose robot and inputs are rolled out.
        steps: the run's steps; None: ``min(n_steps, FLOOR_STEPS)``.
        threads: the copies rolled out at once, a whole number >= 1.

    Raises:
        ValueError, RuntimeError: point ``index``'s robot cannot be built or settled.
    """

    def __init__(self, spec, index: int = 0, steps: int | None = None, threads: int = 1):
        import mujoco

        from ..robot import build_model
        from ..simulation import scenario_controls, settle

        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"FloorRun threads = {threads!r}: a whole number >= 1 expected")
        self.n = min(spec.n_steps, FLOOR_STEPS) if steps is None else int(steps)
        self.threads = threads
        p, sc = spec.point_params(index), spec.point_scenario(index)
        self.bm = bm = build_model(p, dt=spec.dt, integrator=spec.integrator, motor="plugin", physics=spec.physics)
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, 0.5)
        kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state = np.empty(mujoco.mj_stateSize(bm.model, kind))
        mujoco.mj_getState(bm.model, d, self.state, kind)
        self.warm = d.qacc_warmstart.copy()
        U, _ = scenario_controls(sc, self.n, spec.dt)
        self.ctrl = np.zeros((self.n, bm.model.nu))
        self.ctrl[:, bm.ids["act_L"]], self.ctrl[:, bm.ids["act_P"]] = U[:self.n, 0], U[:self.n, 1]
        self.done = 0
        self.datas = [mujoco.MjData(bm.model) for _ in range(threads)]

    def measure(self, steps: int | None = None) -> Floor:
        """Roll out the next ``steps`` steps (default: the rest of the run) on every copy; its :class:`Floor`."""
        from mujoco import rollout

        k = self.n - self.done if steps is None else min(int(steps), self.n - self.done)
        if k < 1:
            raise ValueError(f"FloorRun.measure: {self.n} steps rolled out already; nothing left to measure")
        t = self.threads
        s0 = np.repeat(self.state[None], t, axis=0)
        w0 = np.repeat(self.warm[None], t, axis=0)
        ctrl = np.repeat(self.ctrl[None, self.done:self.done + k], t, axis=0)
        c0, t0 = cpu_seconds(), time.perf_counter()
        # one thread: the calling one; more: MuJoCo's pool, one copy each (every copy the same run)
        st, _ = rollout.rollout(self.bm.model, self.datas, s0, ctrl, initial_warmstart=w0)
        wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
        # every copy is the same run, but MuJoCo's pool may give both copies to one thread's MjData: the warmstart
        # comes from a data that stepped to the end (its time is the state's; state[0] is the time), not datas[0],
        # which under load can be one that did not run this part at all
        self.state = st[0, -1].copy()
        ran = next(d for d in self.datas if d.time == self.state[0])
        self.warm = ran.qacc_warmstart.copy()
        self.done += k
        return Floor(k * t, wall, cpu, t)


class DrakeFloorRun:
    """Drake's floor: point ``index``'s Drake run as the sweep's Drake column makes it, on ``threads`` copies.

    (:func:`diffbot_mj.drake.run_start`: the same robot, contact and ``settle_time`` [s], the sweep's
    ``SETTLE_S``) on ``threads`` copies, each its
    own ``Simulator`` stepped by a thread of its own; :meth:`measure` advances the next part of that run (from where
    the previous part stopped) on every copy at once, at most ``min(n_steps + 1, DRAKE_FLOOR_STEPS)`` steps in all
    (the column's run takes ``n_steps + 1``: its last step reaches t_end). A step is
    what the column's run does to advance, the step's duty and ``Simulator.AdvanceTo`` the middle of the step,
    without its recording (the state, the currents and the contact results read back every step).

    Threads, not processes: the map's Drake runs are its workers' threads too, and pydrake's Python systems (the
    motors' :class:`Drive`) take the GIL at every step, so the copies contend for it as the map's workers do.

    Args:
        spec: the sweep.
        index: the point whose Drake run is stepped.
        threads: the copies stepped at once, a whole number >= 1.
        settle_time: the rest settling before the run [s] (the sweep passes its ``SETTLE_S``).

    Raises:
        ValueError, RuntimeError: point ``index``'s Drake robot cannot be built or settled.
        diffbot_mj.drake.DrakeMissing: pydrake is not installed.
    """

    def __init__(self, spec, index: int = 0, threads: int = 1, settle_time: float = 0.5):
        from ..drake import run_start

        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"DrakeFloorRun threads = {threads!r}: a whole number >= 1 expected")
        self.threads, self.dt = threads, spec.dt
        p, sc = spec.point_params(index), spec.point_scenario(index)
        self.runs = [run_start(sc, p, dt=spec.dt, t_end=spec.t_end, physics=spec.physics, settle_time=settle_time)
                     for _ in range(threads)]
        self.n = min(len(self.runs[0][1]), DRAKE_FLOOR_STEPS)
        self.done = 0

    def _advance(self, k: int, j: int) -> None:
        s, U = self.runs[j]
        dt = self.dt
        for i in range(self.done, self.done + k):
            s.set_duty(U[i])
            s.advance((i + 0.5) * dt)

    def measure(self, steps: int | None = None) -> Floor:
        """Advance the next ``steps`` steps (default: the rest of the run) on every copy at once; its :class:`Floor`."""
        k = self.n - self.done if steps is None else min(int(steps), self.n - self.done)
        if k < 1:
            raise ValueError(f"DrakeFloorRun.measure: {self.n} steps advanced already; nothing left to measure")
        errors: list[BaseException] = []

        def work(j):
            try:
                self._advance(k, j)
            except BaseException as e:         # noqa: BLE001 (re-raised in the calling thread)
                errors.append(e)

        workers = [threading.Thread(target=work, args=(j,), name=f"drake-floor-{j}") for j in range(1, self.threads)]
        c0, t0 = cpu_seconds(), time.perf_counter()
        for w in workers:
            w.start()
        work(0)                                 # one copy on the calling thread, as FloorRun's single thread
        for w in workers:
            w.join()
        wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
        if errors:
            raise errors[0]
        self.done += k
        return Floor(k * self.threads, wall, cpu, self.threads)


def floor_rate(spec, index: int = 0, steps: int | None = None, threads: int = 1) -> Floor:
    """The plugin robot's rollout (:class:`FloorRun`) as one measurement.

    Point ``index``'s robot settled at rest, then ``steps`` (default ``min(n_steps, FLOOR_STEPS)``) steps of its
    inputs on ``threads`` copies at once.

    Args:
        spec: the sweep.
        index: the point whose robot and inputs are rolled out.
        steps: the steps; None: ``min(n_steps, FLOOR_STEPS)``.
        threads: the copies rolled out at once.

    Returns:
        The rollout's :class:`Floor`.
    """
    return FloorRun(spec, index, steps, threads).measure()


def sched_seconds() -> tuple[float, float] | None:
    """(on a CPU, runnable but waiting for one) [s], summed over this process's live threads.

    From Linux's ``/proc/self/task/*/schedstat``. A thread that ended is not counted.

    Returns:
        (on a CPU, waiting for one) [s]; None where the kernel does not keep them.
    """
    run = wait = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return None
    seen = False
    for t in tasks:
        try:
            with open(f"/proc/self/task/{t}/schedstat") as fh:
                a, b, _ = fh.read().split()
        except (OSError, ValueError):
            continue
        run, wait, seen = run + int(a), wait + int(b), True
    return (run / 1e9, wait / 1e9) if seen else None


def cpu_seconds() -> float:
    """User + system CPU seconds of this process so far (every thread; not Ray's worker processes).

    Returns:
        The CPU seconds [s].
    """
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


@dataclass(frozen=True)
class Throughput:
    """A map's MuJoCo stepping against the floor.

    Attributes:
        steps: MuJoCo rollout steps of the points computed (n_steps each; settling not counted).
        seconds: sweep time of those points [s].
        workers: the engine's threads or Ray workers.
        floor_steps_per_s: the floor's rollout rate per core (on as many threads as workers) in the same run [steps/s].
        cpu_seconds: CPU seconds this process got while the points ran (None: they ran in other
            processes, Ray).
        floor_steps_per_cpu_s: the floor's steps per CPU second of its thread.
            On a machine shared with other work, wall seconds x workers overstates the cores the map
            had; per CPU second the two rates compare what each got.
        on_cpu_s, waiting_s: this process's thread-seconds on a CPU and runnable but waiting for one while the
            points ran (:func:`sched_seconds`; None: not known, or the points ran in other processes). The rest of
            ``seconds x workers`` the workers slept: the GIL, waiting for work, writing.
        drake_steps: Drake steps of the points' own Drake runs (None: a MuJoCo-only map).
        drake_floor_steps_per_s, drake_floor_steps_per_cpu_s: Drake's floor run (:class:`DrakeFloorRun`, point 0) per
            core and per CPU second.
        drake_stepping_cpu_s: the CPU seconds the points' own Drake runs spent in
            ``Simulator.AdvanceTo`` (each run's thread CPU time; None: not known).
            With Drake the floor is the floor of the map's simulators, in core-seconds (:attr:`floor_core_s`):
            the points' MuJoCo steps at MuJoCo's floor plus their Drake stepping. Drake's is each point's own:
            its step's cost changes from point to point (fig9 over mu 5-6 x U_0 9-12: 1,471 to 1,691 steps per
            CPU second, one thread) and with the load as the map runs, so point 0's run alone would misstate
            it; the points' stepping CPU seconds are converted to core-seconds with the share of a core the floor
            run's threads got (``wall x threads / CPU`` of :class:`DrakeFloorRun`: the load and the GIL as the
            map's workers meet them), as MuJoCo's floor converts its steps.

    What the floor counts: each point's own full-length runs, MuJoCo's and Drake's. The first-event studies
    (``converge``: MuJoCo's dt halving, and with Drake the verdict's halvings and stiffness curve over a window
    of the run) step the simulators too, but how many runs they take depends on the point (a study stops when
    its onset settles) and at which dt and stiffness; they are counted as the map's cost above its floor, not
    as floor (the benchmark's breakdown times them apart), so a ``converge`` map's ratio says how much of its
    time went into the runs every map has.

    Raises:
        ValueError: negative steps or seconds, no worker, or a floor that is not > 0 steps/s (Drake's too, with
            ``drake_steps``).
    """

    steps: int
    seconds: float
    workers: int
    floor_steps_per_s: float
    cpu_seconds: float | None = None
    floor_steps_per_cpu_s: float | None = None
    on_cpu_s: float | None = None
    waiting_s: float | None = None
    drake_steps: int | None = None
    drake_floor_steps_per_s: float | None = None
    drake_floor_steps_per_cpu_s: float | None = None
    drake_stepping_cpu_s: float | None = None

    def __post_init__(self):
        if self.steps < 0 or self.workers < 1 or not self.seconds >= 0 or not self.floor_steps_per_s > 0:
            raise ValueError(f"Throughput({self.steps}, {self.seconds}, {self.workers}, {self.floor_steps_per_s}): "
                             "steps >= 0, seconds >= 0, workers >= 1 and a floor > 0 steps/s expected")
        if self.drake_steps is not None and (self.drake_steps < 0 or not (self.drake_floor_steps_per_s or 0) > 0):
            raise ValueError(f"Throughput drake_steps = {self.drake_steps}, drake_floor_steps_per_s = "
                             f"{self.drake_floor_steps_per_s}: drake_steps >= 0 and Drake's floor > 0 steps/s expected")

    @property
    def floor_core_s(self) -> dict[str, float]:
        """Core-seconds the points' runs take at each simulator's floor: ``{"mujoco": ..., "drake": ...}`` [s]."""
        out = {"mujoco": self.steps / self.floor_steps_per_s}
        if self.drake_steps is not None:
            share = self._drake_core_per_cpu()
            out["drake"] = (self.drake_stepping_cpu_s * share if share is not None
                            else self.drake_steps / self.drake_floor_steps_per_s)
        return out

    def _drake_core_per_cpu(self) -> float | None:
        """Core-seconds per CPU second of Drake's floor run (None: the points' stepping or that run's CPU unknown)."""
        r = self.drake_floor_steps_per_cpu_s
        if self.drake_stepping_cpu_s is None or not r or not math.isfinite(r):
            return None
        return r / self.drake_floor_steps_per_s

    def _floor_cpu_s(self) -> dict[str, float] | None:
        """CPU seconds the points' runs take at each simulator's floor per CPU second (None: not both known)."""
        rates = {"mujoco": (self.steps, self.floor_steps_per_cpu_s)}
        if self.drake_steps is not None:
            rates["drake"] = (self.drake_steps, self.drake_floor_steps_per_cpu_s)
        if any(not r or not math.isfinite(r) for _, r in rates.values()):
            return None
        out = {k: n / r for k, (n, r) in rates.items()}
        if self.drake_stepping_cpu_s is not None:
            out["drake"] = self.drake_stepping_cpu_s
        return out

    @property
    def steps_per_s_per_core(self) -> float:
        return self.steps / (self.seconds * self.workers) if self.seconds > 0 else float("nan")

    @property
    def ratio(self) -> float:
        """Achieved steps/s/core over the floor's (1: every worker only steps); with Drake, the floor of its
        simulators: the core-seconds of :attr:`floor_core_s` summed over the map's ``seconds x workers``."""
        if self.drake_steps is None:
            return self.steps_per_s_per_core / self.floor_steps_per_s
        total = self.seconds * self.workers
        return sum(self.floor_core_s.values()) / total if total > 0 else float("nan")

    @property
    def cpu_ratio(self) -> float | None:
        """Steps per CPU second of the map over the floor's (None without both CPU times); with Drake, the CPU
        seconds of its simulators' floors summed over the map's CPU seconds."""
        if self.drake_steps is not None:
            fl = self._floor_cpu_s()
            return sum(fl.values()) / self.cpu_seconds if fl and self.cpu_seconds else None
        if not self.cpu_seconds or not self.floor_steps_per_cpu_s or not math.isfinite(self.floor_steps_per_cpu_s):
            return None
        return self.steps / self.cpu_seconds / self.floor_steps_per_cpu_s

    def time_split(self) -> dict | None:
        """The workers' thread-seconds (``seconds x workers``) as shares: ``on_cpu``, ``waiting`` for a CPU (other
        work on the machine), ``asleep`` (the rest); None without the scheduler's statistics."""
        if self.on_cpu_s is None or self.waiting_s is None or not self.seconds > 0:
            return None
        total = self.seconds * self.workers
        on, wait = self.on_cpu_s / total, self.waiting_s / total
        return {"on_cpu": on, "waiting": wait, "asleep": 1.0 - on - wait}

    def line(self) -> str:
        cpu = self.cpu_ratio
        sp = self.time_split()
        tail = ((f"; per CPU second this process got, {cpu:.2f} x" if cpu else "")
                + (f"; the workers' time {sp['on_cpu'] * 100:.0f} % on a CPU, {sp['waiting'] * 100:.0f} % waiting for "
                   f"one (other work), {sp['asleep'] * 100:.0f} % asleep" if sp else ""))
        if self.drake_steps is not None:
            fc = self.floor_core_s
            rate = self.drake_steps / fc["drake"] if fc["drake"] > 0 else float("nan")
            return (f"throughput {self.steps:,} MuJoCo + {self.drake_steps:,} Drake steps in {self.seconds:.2f} s on "
                    f"{self.workers} worker(s) = {self.ratio:.2f} x the floor of its simulators (MuJoCo "
                    f"{self.floor_steps_per_s:,.0f} + Drake {rate:,.0f} steps/s per core on as many threads, this run: "
                    f"{fc['mujoco']:.2f} + {fc['drake']:.2f} core-s)" + tail)
        return (f"throughput {self.steps_per_s_per_core:,.0f} MuJoCo steps/s per core on {self.workers} worker(s) "
                f"= {self.ratio:.2f} x the floor (the plugin's own rollout: {self.floor_steps_per_s:,.0f} steps/s "
                "per core on as many threads, this run)" + tail)

    def as_dict(self) -> dict:
        out = {"steps": self.steps, "seconds": self.seconds, "workers": self.workers,
               "floor_steps_per_s": self.floor_steps_per_s, "steps_per_s_per_core": self.steps_per_s_per_core,
               "ratio_to_floor": self.ratio, "cpu_seconds": self.cpu_seconds,
               "floor_steps_per_cpu_s": self.floor_steps_per_cpu_s, "cpu_ratio_to_floor": self.cpu_ratio,
               "on_cpu_s": self.on_cpu_s, "waiting_s": self.waiting_s, "time_split": self.time_split()}
        if self.drake_steps is not None:
            # each simulator's floor, and the core-seconds (CPU seconds) the map's runs take at it: their sum over
            # the map's seconds x workers (CPU seconds) is ratio_to_floor (cpu_ratio_to_floor)
            fcpu = self._floor_cpu_s() or {}
            fc = self.floor_core_s
            out["floors"] = {
                "mujoco": {"steps": self.steps, "floor_steps_per_s": self.floor_steps_per_s,
                           "floor_steps_per_cpu_s": self.floor_steps_per_cpu_s, "floor_core_s": fc["mujoco"],
                           "floor_cpu_s": fcpu.get("mujoco")},
                # the points' own stepping (stepping_cpu_s) at the floor run's share of a core; floor_run: point 0's
                # run on as many threads (DrakeFloorRun)
                "drake": {"steps": self.drake_steps,
                          "floor_steps_per_s": self.drake_steps / fc["drake"] if fc["drake"] > 0 else None,
                          "floor_steps_per_cpu_s": (self.drake_steps / fcpu["drake"] if fcpu.get("drake") else None),
                          "floor_core_s": fc["drake"], "floor_cpu_s": fcpu.get("drake"),
                          "stepping_cpu_s": self.drake_stepping_cpu_s,
                          "floor_run": {"steps_per_s": self.drake_floor_steps_per_s,
                                        "steps_per_cpu_s": self.drake_floor_steps_per_cpu_s}}}
        return out


def throughput(spec, points: int, seconds: float, workers: int, floor: Floor,
               cpu_seconds: float | None = None, sched: tuple[float, float] | None = None,
               drake_floor: Floor | None = None, drake_points: int | None = None,
               drake_stepping_cpu_s: float | None = None) -> Throughput:
    """The :class:`Throughput` of ``points`` points of ``spec`` computed in ``seconds`` on ``workers``.

    Args:
        spec: the sweep (its ``n_steps``).
        points: the points computed, ``n_steps`` MuJoCo steps each.
        seconds: the sweep time they took [s].
        workers: the engine's threads or Ray workers.
        floor: MuJoCo's floor (:class:`FloorRun`).
        cpu_seconds: CPU seconds this process got while they ran [s] (None: they ran in other processes).
        sched: (on a CPU, waiting for one) thread-seconds while they ran (differences of :func:`sched_seconds`);
            None: not known.
        drake_floor: Drake's floor (:class:`DrakeFloorRun`) for a map with Drake; None: a MuJoCo-only map.
        drake_points: the points that ran Drake (its ok points), ``n_steps + 1`` steps each (its run's own steps:
            the last one reaches t_end).
        drake_stepping_cpu_s: the CPU seconds those runs spent stepping (None: not known; then point 0's floor
            run stands for every point).

    Returns:
        The throughput.
    """
    drake = {}
    if drake_floor is not None:
        drake = {"drake_steps": int(drake_points) * (spec.n_steps + 1), "drake_floor_steps_per_s": drake_floor.steps_per_s,
                 "drake_floor_steps_per_cpu_s": drake_floor.steps_per_cpu_s,
                 "drake_stepping_cpu_s": None if drake_stepping_cpu_s is None else float(drake_stepping_cpu_s)}
    return Throughput(int(points) * spec.n_steps, float(seconds), int(workers), floor.steps_per_s,
                      cpu_seconds, floor.steps_per_cpu_s if cpu_seconds is not None else None,
                      *(sched if sched is not None else (None, None)), **drake)
