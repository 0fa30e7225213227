"""Parameter sweeps on the native plugin: the front door and the driver (engines, resumable output, the floor).

``diffbot sweep --scenario fig9 --grid R_z=0,0.1,0.2 --grid l_T=0,0.01,0.02 --out DIR``
runs one rollout per grid point and reduces each to one row of ``DIR/sweep.csv``. The sweep is a validity
map: ``--physics paper | real`` chooses the MuJoCo world (and its base parameters,
:func:`analytic.limits.base_params`), and every point gets the analytic model's predicted verdict beside the
one that emerges from MuJoCo's own contact forces. ``--converge`` adds the physics-or-artifact verdict at
every ok point outside the no-slip regime.

Who owns what (docs/architecture.md): the grid and its checks :mod:`diffbot_mj.sweep._grid`; one point and its
row :mod:`diffbot_mj.sweep._point` (the statuses are listed there); a chunk on a worker
:mod:`diffbot_mj.sweep._worker`; the engines :mod:`diffbot_mj.sweep._engines`; the files (CSV, manifest,
resume) :mod:`diffbot_mj.sweep._files`; the summary and ``sweep.md`` :mod:`diffbot_mj.sweep._report`; the
figures :mod:`diffbot_mj.sweep._figures`; the floor :mod:`diffbot_mj.sweep._cost`. This module runs them:
:func:`run_to_folder` (the command's sweep, resumable) and :func:`run_in_memory` (no files: the rows
returned). It re-exports what a caller needs to state a sweep (:class:`SweepSpec`, :func:`make_spec`,
:func:`parse_grid`) and the outcome both return (:class:`SweepOutcome`): one import runs a sweep.

Points are grouped into chunks run by an engine (threads in this process, or Ray). Chunks are appended to
``DIR/sweep.csv`` in grid order as they finish (flushed and fsynced), beside ``DIR/sweep.manifest.json``
(grid, parameters, engine, versions) and under ``DIR.lock``; a killed sweep continues with ``--resume``.
``sweep.md``, ``sweep.png`` and the validity map ``validity.png`` / ``validity.svg`` are written at the end
from ``sweep.csv``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

from analytic import Params
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_PHYSICS

from ..errors import CheckFailed, Interrupted, UsageError, critical_enter, critical_leave, interrupt_in
from ..stageclock import stage
from ._cost import FloorRun, cpu_seconds, sched_seconds, throughput, DrakeFloorRun
from ._files import (CSV_NAME, MANIFEST_NAME, clean_killed_sweeps, csv_text, differences, hash_file, iter_rows,
                     load_manifest, manifest, verify_rows, write_manifest)
from ._grid import SweepSpec, make_spec, parse_grid
from ._point import DRAKE_STEPPING_KEY, SETTLE_S, columns
from ._report import SweepOutcome, summarise, write_markdown
from ._worker import one_blas_thread, quiet_mujoco, run_chunk, run_chunk_quiet
from . import _engines as engines
from ..outdir import (OutputLock, check_not_nested, current_command, exchange_into, sibling_names, signals_raise,
                      validate_out, write_atomic)

__all__ = ["SweepSpec", "make_spec", "parse_grid", "SweepOutcome", "SweepProgress", "SweepInterrupted",
           "default_chunk", "default_title", "run_to_folder", "run_in_memory"]


class SweepProgress:
    """Points done, rate, time left, written to a stream.

    On a terminal one line rewritten in place; elsewhere (a log file, a CI job) a line with the elapsed time at
    the first update, at most every :attr:`every_s` after, and at the end.

    Args:
        stream: where to write (a text stream); None: nothing is written.
        total: the sweep's points.
        done: points already done when it starts (a resumed sweep's), not counted in the rate.

    Attributes:
        stream: as given.
        tty: ``stream`` is a terminal.
        total: as given.
        start_done: ``done`` as given.
        t0: when it started (``time.perf_counter()``) [s].
        every_s: the least interval between two lines off a terminal [s].
    """

    every_s = 5.0

    def __init__(self, stream, total: int, done: int):
        self.stream = stream
        self.tty = stream is not None and getattr(stream, "isatty", lambda: False)()
        self.total, self.start_done, self.t0 = total, done, time.perf_counter()
        self._last: float | None = None

    def update(self, done: int) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        el = now - self.t0
        rate = (done - self.start_done) / el if el > 0 else 0.0
        left = (self.total - done) / rate if rate > 0 else float("nan")
        text = f"[{done}/{self.total}] points, {rate:.1f} points/s, {left:.0f} s left"
        if self.tty:
            self.stream.write(f"\r{text}   " + ("\n" if done == self.total else ""))
        elif done == self.total or self._last is None or now - self._last >= self.every_s:
            self.stream.write(f"sweep: {el:6.1f} s  {text}\n")
            self._last = now
        else:
            return
        self.stream.flush()


def _peak_rss_mib() -> float | None:
    """This process's peak resident memory so far (VmHWM) [MiB], or None off Linux."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def default_chunk(n_points: int, workers: int) -> int:
    """Points per chunk: at least 4 chunks per worker for balance, at most 64 points (a lost chunk costs little).

    Args:
        n_points: the points to compute.
        workers: the engine's workers (at least 1 counted).

    Returns:
        The points per chunk, 1..64.
    """
    return max(1, min(64, math.ceil(n_points / (4 * max(1, workers)))))


class SweepInterrupted(Interrupted):
    """A signal ended the sweep; ``kept`` is the folder holding the rows done so far (None: nothing was kept).

    Its exit code is 128 + the signal's number, as for :class:`diffbot_mj.errors.Interrupted`.

    Args:
        signum: the signal's number.
        kept: the folder holding the rows done so far, or None.
        resume_out: the folder to resume the sweep in (``--out`` of ``--resume``), or None.

    Attributes:
        kept: as given.
        resume_out: as given.
    """

    def __init__(self, signum: int, kept: Path | None, resume_out: Path | None):
        super().__init__(signum)
        self.kept = kept
        self.resume_out = resume_out


def run_to_folder(spec: SweepSpec, out: str | Path, engine=None, resume: bool = False, overwrite: bool = False,
                  chunk: int | None = None, progress=sys.stderr, command: list[str] | None = None,
                  title: str | None = None, measure_floor: bool = True) -> SweepOutcome:
    """Run ``spec`` into ``out`` (see the module doc); the report is written when every point is done.

    A new sweep into an absent or empty ``out`` writes there (resumable); ``overwrite`` of an earlier sweep is a
    transaction: the new sweep is written beside ``out`` and replaces it only when complete (interrupted, its
    rows go to ``OUT.interrupted``, resumable there), so ``out`` holds the previous complete sweep or the new one.

    Args:
        spec: what to compute (:func:`make_spec`).
        out: the sweep's folder.
        engine: an engine of :mod:`diffbot_mj.sweep._engines` (default: threads on this machine's cores),
            entered here.
        resume: continue the sweep in ``out`` (same spec, and rows that match its manifest, required).
        overwrite: replace an earlier sweep in ``out``.
        chunk: points per chunk (default :func:`default_chunk`).
        progress: the stream of :class:`SweepProgress`; None: no progress.
        command: the command line for the manifest; None: :func:`diffbot_mj.outdir.current_command`.
        title: the report's title; None: :func:`default_title`.
        measure_floor: measure the floor and the map's throughput against it (one point's whole run on as many
            threads as the engine has workers: 1.2 CPU s for fig9 on 2 threads; with Drake also Drake's stepping
            of its first 2,000 steps on as many, ~1 CPU s a thread); False: no ``throughput``.

    Returns:
        The outcome; ``outcome.ok`` False when a point is not ok (the caller turns that into exit 1).

    Raises:
        UsageError: (exit 2) ``out`` holds something else, or the resumed sweep differs (named).
        SweepInterrupted: SIGINT / SIGTERM (the rows written so far stay, ready for ``--resume``).
    """
    import shutil

    out = validate_out(out)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise UsageError(f"--chunk {chunk!r}: must be a whole number >= 1 (points per chunk)")
    command = current_command() if command is None else command
    check_not_nested(out)
    engine = engine if engine is not None else engines.ThreadsEngine()
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    lock = OutputLock(out)
    with lock, signals_raise(), quiet_mujoco():
        check_not_nested(out)
        for note in lock.notes + clean_killed_sweeps(out):
            print(f"diffbot sweep: {note}", file=sys.stderr)
        ident = spec.identity()
        done_rows = 0
        previous: dict | None = None
        held = out.exists() and any(out.iterdir())
        if resume:
            man_path = out / MANIFEST_NAME
            if not man_path.is_file():
                raise UsageError(f"--resume: {out} holds no sweep ({MANIFEST_NAME} missing); run without --resume")
            previous = load_manifest(man_path)
            diffs = differences(previous, ident)
            if diffs:
                raise UsageError(f"--resume: {out} holds a different sweep: " + "; ".join(diffs))
            complete = previous.get("status") == "complete"
            done_rows = verify_rows(out, spec, previous, complete)
            if complete:
                summ = summarise(iter_rows(out / CSV_NAME, spec))
                oc = summ.outcome(spec.n_points, 0.0, previous.get("engine", {}).get("name", "?"))
                oc.already_complete, oc.resumed_from = True, summ.n
                return oc
        elif held and not overwrite:
            raise UsageError(f"--out {out}: holds earlier results; pass --resume to continue the sweep in it, "
                             "--overwrite to replace it, or choose another directory")
        elif held and not (out / MANIFEST_NAME).is_file():
            raise UsageError(f"--out {out}: holds results of another command (no {MANIFEST_NAME}); --overwrite "
                             "replaces an earlier sweep only: choose another directory")
        # where the rows go: OUT itself (new or resumed), or beside it until the new sweep is complete
        work = out.with_name(f"{sibling_names(out)[2]}{os.getpid()}") if held and not resume else out
        interrupted_dir = out.with_name(sibling_names(out)[1])
        csv_path, man_path = work / CSV_NAME, work / MANIFEST_NAME
        t0 = time.perf_counter()
        man: dict = {}
        try:
            with engine:
                # the engine is up before --out is touched: a failed start leaves nothing behind
                if work != out:
                    if work.exists():
                        shutil.rmtree(work)
                    work.mkdir()
                else:
                    out.mkdir(parents=True, exist_ok=True)
                startup = engine.startup_s
                eng_desc = engine.describe()
                n = spec.n_points
                size = chunk or default_chunk(n, engine.workers)
                start_time = _now()
                if done_rows == 0:
                    write_atomic(csv_path, csv_text(columns(spec), [dict(zip(columns(spec), columns(spec)))]))
                hasher, nbytes = hash_file(csv_path)
                man = manifest(spec, eng_desc, "running", command,
                                {"chunk": size, "start": start_time, "resumed_from": done_rows,
                                 "rows": done_rows, "csv_bytes": nbytes, "csv_sha256": hasher.hexdigest(),
                                 "history": (previous or {}).get("history", []) + [
                                     {"start": start_time, "resumed_from": done_rows, "engine": eng_desc}]})
                write_manifest(work, man)
                bounds = [(a, min(a + size, n)) for a in range(done_rows, n, size)]
                prog = SweepProgress(progress, n, done_rows)
                floor_run, floor = _floor_before(spec, engine.workers) if bounds and measure_floor else (None, None)
                drake_run, drake_floor = (_drake_floor_before(spec, engine.workers) if floor is not None
                                          else (None, None))
                drake_ran = [0, 0.0]
                t_run, cpu0, sched0 = time.perf_counter(), cpu_seconds(), sched_seconds()
                cols = columns(spec)
                with open(csv_path, "a", newline="") as fh:
                    for rows in engine.map_ordered(run_chunk if engine.in_process else run_chunk_quiet, spec, bounds):
                        _take_drake_stepping(rows, drake_ran)
                        with stage("writing"):
                            text = csv_text(cols, rows).encode()
                            fh.write(text.decode())
                            fh.flush()
                            os.fsync(fh.fileno())
                            hasher.update(text)
                            nbytes += len(text)
                            # the manifest follows the rows: --resume checks the rows it records against it
                            man.update(rows=rows[-1]["index"] + 1, csv_bytes=nbytes, csv_sha256=hasher.hexdigest())
                            write_manifest(work, man)
                        prog.update(rows[-1]["index"] + 1)
                seconds = time.perf_counter() - t_run
                cpu = cpu_seconds() - cpu0 if engine.in_process else None
                sched = _sched_since(sched0) if engine.in_process else None
                floor = _floor_after(floor_run, floor)
                drake_floor = _floor_after(drake_run, drake_floor)
        except BaseException as e0:
            e = interrupt_in(e0)            # a signal, also one that cut a lazy import short
            if e is None:
                if work != out:
                    shutil.rmtree(work, ignore_errors=True)     # the previous sweep stays in OUT
                raise
            kept = resume_out = None
            critical_enter()                # a second signal must not cut the keeping of the rows
            try:
                if man and csv_path.is_file():
                    man.update(status="interrupted", end=_now(), reason=str(e))
                    try:
                        write_manifest(work, man)
                    except OSError:
                        pass
                    if work != out:
                        if interrupted_dir.is_dir() and not interrupted_dir.is_symlink():
                            shutil.rmtree(interrupted_dir)
                        if not interrupted_dir.exists():
                            os.rename(work, interrupted_dir)
                            kept = resume_out = interrupted_dir
                    else:
                        kept = resume_out = out
                elif work != out:
                    shutil.rmtree(work, ignore_errors=True)
            finally:
                try:
                    critical_leave()
                except Interrupted:
                    pass
            raise SweepInterrupted(e.signum, kept, resume_out) from None
        rss_sweep = _peak_rss_mib()
        summ = summarise(iter_rows(csv_path, spec))
        if summ.n != n:
            raise CheckFailed(f"{csv_path}: {summ.n} rows after the sweep, expected {n}")
        oc = summ.outcome(n, seconds, eng_desc["name"])
        oc.startup_s, oc.computed, oc.resumed_from = startup, n - done_rows, done_rows
        if floor is not None and (drake_floor is not None or "drake" not in spec.simulators):
            oc.throughput = throughput(spec, oc.computed, seconds, engine.workers, floor, cpu, sched,
                                       drake_floor, *drake_ran)
        critical_enter()                 # the report, the manifest and the exchange are not cut by a signal
        try:
            with stage("report"):
                # matplotlib (0.57 s) is imported here, when the report is drawn: a sweep refused before it runs,
                # and the processes that only run points, never import it
                from ._figures import write_figures

                write_markdown(work, spec, summ, title or default_title(spec), oc)
                write_figures(work, spec, summ, title or default_title(spec))
            man.update({"status": "complete", "end": _now(), "seconds": seconds, "startup_s": startup,
                        "wall_s": time.perf_counter() - t0, "counts": oc.counts,
                        "verdict": "ok" if oc.ok else "failed", "n_not_ok": oc.n_not_ok,
                        "not_ok": [{"index": i, "status": s, "reason": r} for i, s, r in oc.not_ok],
                        "peak_rss_mib_after_points": rss_sweep, "peak_rss_mib_after_report": _peak_rss_mib(),
                        **({"throughput": oc.throughput.as_dict()} if oc.throughput is not None else {})})
            write_manifest(work, man)
            if work != out:
                exchange_into(work, out)
        finally:
            critical_leave()
        return oc


def _floor_before(spec: SweepSpec, workers: int):
    """The floor's robot (:class:`diffbot_mj.sweep._cost.FloorRun` on ``workers`` threads) and the first half of its
    run, measured before the points: (None, None) where point 0's robot cannot be built or the scenario has no
    open-loop inputs (its points say why). :func:`_floor_after` measures the second half after them, so that a
    load that changes during the map weighs on both sides."""
    if spec.closed_loop:
        return None, None
    try:
        with one_blas_thread(), stage("floor"):
            fr = FloorRun(spec, threads=workers)
            return fr, fr.measure(max(1, fr.n // 2))
    except (ValueError, RuntimeError, ArithmeticError):
        return None, None


def _floor_after(fr, before):
    """Both halves of the floor's run as one (``before`` alone where nothing is left or the second half fails)."""
    if fr is None or fr.done >= fr.n:
        return before
    try:
        with one_blas_thread(), stage("floor"):
            return before.combined(fr.measure())
    except (ValueError, RuntimeError, ArithmeticError):
        return before


def _drake_floor_before(spec: SweepSpec, workers: int):
    """Drake's floor (:class:`diffbot_mj.sweep._cost.DrakeFloorRun` of point 0 on ``workers`` threads) and the first
    half of its run, as :func:`_floor_before` measures MuJoCo's: (None, None) for a MuJoCo-only sweep, or where
    point 0's Drake robot cannot be built (the map then records no throughput: its floor is not known)."""
    if "drake" not in spec.simulators:
        return None, None
    from ..drake import DrakeMissing

    try:
        with one_blas_thread(), stage("floor"):
            fr = DrakeFloorRun(spec, threads=workers, settle_time=SETTLE_S)
            return fr, fr.measure(max(1, fr.n // 2))
    except (ValueError, RuntimeError, ArithmeticError, DrakeMissing):
        return None, None


def _take_drake_stepping(rows: list[dict], acc: list) -> None:
    """Add to ``acc`` = [points that ran Drake, their own stepping CPU seconds or None where one is not known] the
    Drake runs of ``rows`` (a sweep with Drake's ok points: their ``emergent_drake`` is set), taking each row's
    :data:`DRAKE_STEPPING_KEY` off it."""
    for r in rows:
        cpu = r.pop(DRAKE_STEPPING_KEY, None)
        if r.get("emergent_drake") is not None:
            acc[0] += 1
            acc[1] = None if cpu is None or acc[1] is None else acc[1] + cpu


def _sched_since(start):
    """(on a CPU, waiting for one) thread-seconds since ``start`` (:func:`diffbot_mj.sweep._cost.sched_seconds`)."""
    now = sched_seconds()
    return None if now is None or start is None else (now[0] - start[0], now[1] - start[1])


def _now() -> str:
    import datetime as _dt

    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def default_title(spec: SweepSpec) -> str:
    """The report's title: the scenario, the MuJoCo world and run, and the grid's names.

    Args:
        spec: the sweep.

    Returns:
        The title.
    """
    return (f"{spec.scenario}: MuJoCo ({spec.physics} physics, plugin, {spec.integrator}, dt {spec.dt:g} s, "
            f"t_end {spec.t_end:g} s) over " + " x ".join(spec.names))


def run_in_memory(scenario: str, grid: dict[str, list[float]], params: Params | None = None, dt: float = DEFAULT_DT,
                  integrator: str = DEFAULT_INTEGRATOR, t_end: float | None = None, threads: int | None = None,
                  progress=None, engine=None, physics: str = DEFAULT_PHYSICS, converge: bool = False,
                  simulators: tuple[str, ...] = ("mujoco",)) -> SweepOutcome:
    """Run the grid in memory (no files): ``outcome.rows`` in grid order. See the module doc.

    Args:
        scenario: as for :func:`make_spec`.
        grid: as for :func:`make_spec`.
        params: the base parameters; None: the physics variant's base parameters.
        dt: MuJoCo timestep and output step [s].
        integrator: as for :func:`make_spec`.
        t_end: rollout length [s], a whole multiple of ``dt``; None: the scenario's.
        threads: the threads of the default engine; None: this machine's cores.
        progress: not used: a run in memory writes no progress.
        engine: an engine of :mod:`diffbot_mj.sweep._engines`, entered here; None: threads.
        physics: ``paper`` | ``real``.
        converge: as for :func:`make_spec`.
        simulators: as for :func:`make_spec`.

    Returns:
        The outcome, with ``rows``, ``computed`` and (when the floor was measured) ``throughput``.

    Raises:
        UsageError: (exit 2) from :func:`make_spec`.
    """
    spec = make_spec(scenario, grid, params, dt=dt, t_end=t_end, integrator=integrator, physics=physics,
                     converge=converge, simulators=tuple(simulators))
    engine = engine if engine is not None else engines.ThreadsEngine(threads)
    rows: list[dict] = []
    with engine, quiet_mujoco():
        floor_run, floor = _floor_before(spec, engine.workers)
        drake_run, drake_floor = _drake_floor_before(spec, engine.workers) if floor is not None else (None, None)
        t0, cpu0, sched0 = time.perf_counter(), cpu_seconds(), sched_seconds()
        size = default_chunk(spec.n_points, engine.workers)
        bounds = [(a, min(a + size, spec.n_points)) for a in range(0, spec.n_points, size)]
        drake_ran = [0, 0.0]
        for r in engine.map_ordered(run_chunk if engine.in_process else run_chunk_quiet, spec, bounds):
            _take_drake_stepping(r, drake_ran)
            rows += r
        seconds = time.perf_counter() - t0
        cpu = cpu_seconds() - cpu0 if engine.in_process else None
        sched = _sched_since(sched0) if engine.in_process else None
        floor = _floor_after(floor_run, floor)
        drake_floor = _floor_after(drake_run, drake_floor)
    oc = summarise(iter(rows)).outcome(spec.n_points, seconds, engine.describe()["name"])
    oc.rows, oc.computed, oc.startup_s = rows, len(rows), engine.startup_s
    if floor is not None and (drake_floor is not None or "drake" not in spec.simulators):
        oc.throughput = throughput(spec, len(rows), seconds, engine.workers, floor, cpu, sched,
                                   drake_floor, *drake_ran)
    return oc
