"""The main job: every experiment of the paper on the MuJoCo robot and both analytic models.

``diffbot run-all --out runs/NAME`` runs the steady states A-D (Tables III-VI)
and the scenarios fig8, fig9, fig10 (Figs. 8-11), and writes per experiment the
trajectories, metrics, plots (PNG + SVG), an orthographic OSMesa top-down still,
for a scenario an MP4 video (and its last frame), an MCAP log, and at the top ``report.md``, ``report.html`` and
``summary.json``. Exit status 1 when any agreement check fails or an assumption
of the analytic model broke, naming which.
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path


import analytic
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR
from analytic.trajectory import SIGNALS
from analytic import CASES, SCENARIOS, Params
from analytic.scenarios import IDENTIFICATION_SCENARIOS
from analytic.trajectory import csv_stride

from .. import render
from ..experiment import run_experiment
from ..outdir import write_atomic, json_safe
from ..outputs import REFERENCE_CSVS, write_compare_outputs, write_scenario_outputs
from ..report import (LAYOUT_NAME, ScenarioResult, SteadyResult, markdown_to_html, plot_dynamics, plot_trajectory,
                     render_markdown, with_contents, write_reproduction)
from ..errors import UsageError
from ._holds import holds_markdown, run_holds
from ..closedloop import run_closed_loop, closed_loop_markdown
from ..resources import layout_path
from ..events import first_event_status


__all__ = ["FAST_T_END", "VIDEOS", "VIDEO_SECONDS", "PLOTS_IN_WORKER", "plot_scenario", "Timer", "Progress",
           "run_scenario", "run_case", "run_all", "MAIN_JOB_SCENARIOS"]


#: the scenarios the main job runs: the paper's. The identification inputs (prbs, 124 s) are for a user's
#: robot and 'diffbot identify', not the paper's reproduction, and the job has no time for them.
MAIN_JOB_SCENARIOS: tuple[str, ...] = tuple(s for s in SCENARIOS if s not in IDENTIFICATION_SCENARIOS)

#: fast mode (for tests): scenario durations [s]
FAST_T_END = {"fig8": 2.0, "fig9": 2.0, "fig10": 12.0}

#: scenarios with a video (the others, and every case, get the top-down still only; ``diffbot compare
#: --scenario NAME --video`` makes any of them); the main job's other videos: the robot of real parts in
#: fig9 (_holds.REAL_VIDEOS) and the closed loop's square
VIDEOS = ("fig9", "fig10")
#: their length [s of video] at render.VIDEO_FPS: 8 s (240 frames), as long as the main job's two other videos
#: (render.EXTRA_VIDEO_SECONDS), because the render worker must finish with the rest of the job: a frame costs
#: about 27 ms of the worker's CPU and 11 ms of the encoder's (fig9, 960x544), the four videos' 960 frames the
#: largest share of the worker's time
VIDEO_SECONDS = render.EXTRA_VIDEO_SECONDS


@dataclass
class Timer:
    """Wall seconds of the main job per phase; ``with timer("simulation"):`` adds the block's time.

    Attributes:
        phases: {phase: seconds [s]}, starting with simulation, rendering, plotting, logging and report at 0.
    """
    phases: dict = field(default_factory=lambda: {"simulation": 0.0, "rendering": 0.0, "plotting": 0.0,
                                                  "logging": 0.0, "report": 0.0})

    @contextmanager
    def __call__(self, phase: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.phases[phase] = self.phases.get(phase, 0.0) + time.perf_counter() - t0


class Progress:
    """One line per step on stderr; on a terminal, the line is rewritten in place.

    Elsewhere (a log file, a CI job) a step that takes longer than ``heartbeat_s`` gets a line
    every ``heartbeat_s`` saying what is still running and for how long, so that the output is
    never silent for longer (the render wait included). A context manager (ends that clock).

    Args:
        total: the number of steps the job will report.
        stream: where the lines go; None: ``sys.stderr`` as it is when the job starts.
        heartbeat_s: the heartbeat's period [s] off a terminal; 0: none.
    """

    def __init__(self, total: int, stream=None, heartbeat_s: float = 5.0):
        import threading

        # the stderr of the moment the job starts, not of run_all's import (a caller may have replaced it since)
        self.total, self.done, self.stream = total, 0, sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.doing = "starting"
        self._last = self.t0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._beat = None
        if not self.tty and heartbeat_s > 0:
            self._beat = threading.Thread(target=self._heartbeat, args=(heartbeat_s,), daemon=True,
                                          name="run-all progress")
            self._beat.start()

    def _write(self, msg: str) -> None:
        with self._lock:
            if self.tty:
                self.stream.write("\r\033[K" + msg)
                if self.done == self.total:
                    self.stream.write("\n")
            else:
                self.stream.write(msg + "\n")
            self.stream.flush()
            self._last = time.perf_counter()

    def _heartbeat(self, every: float) -> None:
        while not self._stop.wait(min(1.0, every / 4)):
            now = time.perf_counter()
            if now - self._last >= every:
                try:
                    self._write(f"[{self.done}/{self.total}] {now - self.t0:6.1f} s  ... still {self.doing}")
                except (ValueError, OSError):
                    # the stream was closed (or its pipe's reader left) under a Progress nobody closed: there
                    # is no one left to tell that the run is alive, and the run's own output is not this
                    return

    def now(self, what: str) -> None:
        """Say what runs next (the heartbeat names it)."""
        self.doing = what

    def step(self, what: str) -> None:
        self.done += 1
        el = time.perf_counter() - self.t0
        self.doing = f"working (the last step: {what})"
        self._write(f"[{self.done}/{self.total}] {el:6.1f} s  {what}")

    def close(self) -> None:
        self._stop.set()
        if self._beat is not None:
            self._beat.join(timeout=2)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _render(job: render.RenderJob, renders: tuple | None, timer: Timer, images: list, files: list) -> None:
    """Render ``job`` here, or queue it when ``renders`` is (a :class:`render.RenderPool`, a list of pending
    (result, images, files)); its images and files join the lists when it is done (:func:`_collect_renders`)."""
    if renders is None:
        r = render.render_experiment(job)
        timer.phases["rendering"] += r.seconds
        images += r.images
        files += r.files
    else:
        pool, pending = renders
        pending.append((pool.submit(job), images, files))


def _collect_renders(pending: list, timer: Timer, progress: Progress | None = None) -> None:
    """Wait for the queued renders; the rendering phase is the worker's busy time, "render wait" the main
    process's wait for it after everything else."""
    t0 = time.perf_counter()
    for k, (fut, images, files, *results) in enumerate(pending):
        if progress is not None:
            progress.now(f"rendering (waiting for the render worker: job {k + 1} of {len(pending)})")
        try:
            r = fut.get()
        except (OSError, RuntimeError, ImportError) as e:
            # the worker could not start ffmpeg or OpenGL: the machine lacks a system part
            raise UsageError(f"rendering failed in the render worker ({type(e).__name__}: {e}); it needs OSMesa, "
                             "a system library: on Debian or Ubuntu 'apt-get install libosmesa6' (Fedora: "
                             "mesa-libOSMesa); from a source checkout scripts/setup.sh installs it") from None
        timer.phases[r.phase] = timer.phases.get(r.phase, 0.0) + r.seconds
        images += r.images
        files += r.files
        for res in results:             # a fourth element, a list, receives the RenderResult itself
            res.append(r)
    timer.phases["render wait"] = time.perf_counter() - t0


#: the scenarios whose plots the render worker draws (when there is one): the main process simulates
#: for longer than the worker renders, and fig8's figures (about 2.3 s of CPU, no video of its own) even
#: the two out
PLOTS_IN_WORKER = ("fig8",)


def plot_scenario(runs: dict, p: Params, d: Path, name: str, titles: tuple[str, str]) -> render.RenderResult:
    """A scenario's figures (``NAME_dynamics`` and ``NAME_trajectory``, PNG and SVG, in ``d``) from its runs.

    By model; in the render worker or here.

    Args:
        runs: {model: trajectory} of the scenario (``mujoco``, ``rigid``, ``paper``).
        p: the scenario's parameters.
        d: the experiment's folder.
        name: the scenario's name (the files' prefix).
        titles: (dynamics figure's title, trajectory figure's title).

    Returns:
        The figures as a :class:`render.RenderResult` (phase ``plotting``).
    """
    t0 = time.perf_counter()
    images = plot_dynamics(runs, p, d / f"{name}_dynamics", titles[0])
    images += plot_trajectory(dict(runs), d / f"{name}_trajectory", titles[1])
    return render.RenderResult(images, [], time.perf_counter() - t0, phase="plotting")


def run_scenario(name: str, out: Path, params: Params, fast: bool, timer: Timer, progress: Progress,
                 dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR, motor: str = DEFAULT_MOTOR,
                 csv_hz: float | None = None, renders: tuple | None = None,
                 reference_csv: bool = False, analytic_runs: dict | None = None) -> ScenarioResult:
    """One scenario into ``out/NAME``.

    Args:
        name: the scenario's name.
        out: the job's folder.
        params: the base parameters.
        fast: the short durations of :data:`FAST_T_END` (for tests).
        timer: the job's phase clock.
        progress: the job's progress lines.
        dt: the MuJoCo step [s].
        integrator: MuJoCo's integrator.
        motor: the motor model.
        csv_hz: rows per simulated second of the CSVs [Hz]; None: the MCAP plot rate.
        renders: (render pool, pending list) to queue plots and renders on the worker; None: done here.
        reference_csv: also write the analytic references' CSVs.
        analytic_runs: if given, receives its analytic references by ``(name, model)`` (the paper
            reproduction reuses those that are its own runs).

    Returns:
        The scenario's result for the report (verdict, agreement table, findings, images, files).
    """
    sc = analytic.get_scenario(name)
    t_end = FAST_T_END[name] if fast else sc.t_end
    p = sc.params(params)
    d = out / name
    with timer("simulation"):
        res = run_experiment(name, params, dt=dt, integrator=integrator, motor=motor, t_end=t_end)
        mj = res.trajectory
        runs = {"mujoco": mj, **write_scenario_outputs(res, d, dt, csv_hz, reference_csv)}
        if analytic_runs is not None:
            analytic_runs.update({(name, m): res.references[m] for m in ("rigid", "paper")})
    progress.step(f"{name}: simulated {t_end:g} s ({'ok' if res.ok else 'FAILED'})")

    images, files = [], [d / "metrics.json", d / "trajectory.csv"] + ([d / f for f in REFERENCE_CSVS]
                                                                      if reference_csv else [])
    titles = (f"{name} ({sc.figure}): MuJoCo ({integrator}, dt {dt:g} s) vs analytic",
              f"{name}: wheel, caster and CoG traces")
    if renders is not None and name in PLOTS_IN_WORKER:
        # queued before the renders: the report lists the plots first, as when they are drawn here
        renders[1].append((renders[0].call(plot_scenario, runs, p, d, name, titles), images, []))
    else:
        with timer("plotting"):
            images += plot_scenario(runs, p, d, name, titles).images
    tracks = {m: render.Track.from_trajectory(runs[m], p) for m in ("mujoco", "rigid", "paper")}
    job = render.RenderJob(name, d, tracks, p, dt, integrator, t_end, video=name in VIDEOS,
                           video_seconds=VIDEO_SECONDS, title=render.video_title(name, sc.figure, "MuJoCo (solid) "
                                                                                 "vs the analytic models"))
    _render(job, renders, timer, images, files)
    progress.step(f"{name}: plots and renders")
    with timer("logging"):
        from ..outputs import compare_entries, write_log

        mcap = write_log(d / "run.mcap", res, entries=compare_entries(res))
        from ..mcaplog import write_layout_for_log

        files += [mcap, write_layout_for_log(mcap, writer=write_atomic)]
    progress.step(f"{name}: MCAP log")

    agreement = []
    judged = {c.name: c for c in res.checks}          # the experiment's own checks: tolerance and verdict
    for model in ("rigid", "paper"):
        mm = res.metrics["models"][model]
        for s in SIGNALS:
            e = mm["signals"][s]
            c = judged[f"agreement with rigid model: {s}"] if model == "rigid" else None
            agreement.append({"signal": s, "model": model, "max_abs": e["max_abs"] or float("nan"),
                              "max_rel": e["max_rel"] if e["max_rel"] is not None else float("nan"),
                              "tol": c.tolerance if c else None, "passed": c.passed if c else True})
        for k in ("B", "L", "P", "K"):
            e = mm["points"][k]
            c = judged[f"agreement with rigid model: point {k}"] if model == "rigid" else None
            agreement.append({"signal": f"{k} final distance [m]", "model": model,
                              "max_abs": e["final"] if e["final"] is not None else float("nan"),
                              "max_rel": float("nan"), "tol": c.tolerance if c else None,
                              "passed": c.passed if c else True})
    findings = [f"[{'ok' if f['ok'] else 'FAIL'}] {f['assumption']}: {f['message']}"
                for f in res.metrics["feasibility"]["findings"]]
    findings += [f"note: {m}" for m in res.metrics.get("notes", [])]
    return ScenarioResult(name, sc.figure, res.ok, list(res.failures), agreement, findings, images, files,
                          status=res.status, status_reason=res.status_reason)


def run_case(name: str, out: Path, params: Params, fast: bool, timer: Timer, progress: Progress,
             dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR, motor: str = DEFAULT_MOTOR,
             csv_hz: float | None = None, renders: tuple | None = None) -> SteadyResult:
    """One steady-state case into ``out/caseNAME``, with MuJoCo's final sample beside both analytic steady states.

    MuJoCo's load torques come from (12a,b) on its own currents and speeds, dw/dt by the backward
    difference of the last two samples.

    Args:
        name: the case's name (A-D).
        out: the job's folder.
        params: the base parameters.
        fast: 8 s runs, not settled: the steady-state checks are shown, not judged.
        timer: the job's phase clock.
        progress: the job's progress lines.
        dt: the MuJoCo step [s].
        integrator: MuJoCo's integrator.
        motor: the motor model.
        csv_hz: rows per simulated second of the CSV [Hz]; None: :func:`steady_rows`.
        renders: (render pool, pending list) to queue the render on the worker; None: done here.

    Returns:
        The case's result for the report (values by model, verdict, failures, files).
    """
    c = analytic.get_case(name)
    p = c.params(params)
    with timer("simulation"):
        # fast: 8 s is ~2 time constants, not settled: the steady-state checks are shown, not judged (compare)
        res = run_experiment(name, params, dt=dt, integrator=integrator, motor=motor, t_end=8.0 if fast else None)
        d = out / f"case{name}"
        write_compare_outputs(res, d, dt, csv_hz, p)
    values = {"paper": res.steady_states["paper"], "rigid": res.steady_states["rigid"]}   # compare's, not again
    mjv = dict(res.metrics["final_sample"])
    # MuJoCo's load torques by (12a,b) from its own currents and speeds:
    # M = K i - k_r w - J dw/dt, dw/dt by the backward difference of the last two samples.
    tr = res.trajectory
    h = tr.t[-1] - tr.t[-2]
    for side in ("L", "P"):
        wdot = (tr[f"omega_{side}"][-1] - tr[f"omega_{side}"][-2]) / h
        mjv[f"M_{side}"] = p.K * tr[f"i_{side}"][-1] - p.k_r * tr[f"omega_{side}"][-1] - p.J * wdot
    values["mujoco (final sample)"] = mjv
    failures = list(res.failures)
    progress.step(f"case {name}: {'ok' if not failures else 'FAILED'}")
    files = [d / "metrics.json", d / "trajectory.csv"]
    _render(render.RenderJob(f"case{name}", d, {"mujoco": render.Track.from_trajectory(res.trajectory, p)}, p, dt,
                             integrator, float(res.trajectory.t[-1]), video=False), renders, timer, [], files)
    return SteadyResult(name, c.table, values, not failures, failures, files, status=res.status,
                        status_reason=res.status_reason)


def run_all(out: Path, params: Params = analytic.PAPER, fast: bool = False, csv_hz: float | None = None,
            shown_as: Path | None = None, only: tuple[str, ...] | None = None, reference_csv: bool = False) -> int:
    """Run everything into ``out``; return the exit status (0: every check passed).

    Args:
        out: the folder written into.
        params: the base parameters.
        fast: short runs (for tests).
        csv_hz: rows per simulated second of every CSV (the sample rate divided by a
            whole number); None: the MCAP plot rate for the scenarios, :func:`steady_rows`
            for the steady-state cases.
        shown_as: the directory named in messages (the final ``--out`` when ``out`` is the
            transaction's temporary directory); None: ``out``.
        only: run just these experiments (case names A-D, scenario names, ``holds``, ``closed-loop``),
            default all.
        reference_csv: also write each scenario's ``trajectory_rigid.csv`` and ``trajectory_paper.csv``
            (:func:`write_scenario_outputs`).

    Returns:
        0 when every check passed, 1 otherwise (the failures are printed).

    Raises:
        CsvRateError: ``csv_hz`` is not the sample rate divided by a whole number (before anything runs).
    """
    out = Path(out)
    shown = Path(shown_as) if shown_as is not None else out
    csv_stride(1e-3, csv_hz)                 # a bad rate fails before anything runs
    out.mkdir(parents=True, exist_ok=True)
    timer = Timer()
    t0 = time.perf_counter()
    cases = [c for c in CASES if only is None or c in only]
    scenarios = [s for s in MAIN_JOB_SCENARIOS if only is None or s in only]
    with_holds = only is None or "holds" in only
    with_closed = only is None or "closed-loop" in only
    with Progress(len(cases) + 3 * len(scenarios) + 1 + (5 if with_holds else 0) + (4 if with_closed else 0)) as progress:
        return _run_all(out, params, fast, csv_hz, shown, cases, scenarios, with_holds, with_closed, reference_csv,
                        timer, t0, progress)


def _run_all(out, params, fast, csv_hz, shown, cases, scenarios, with_holds, with_closed, reference_csv, timer, t0,
             progress) -> int:
    # renders run in a worker process while this one simulates, plots and logs (the holds section included)
    with render.RenderPool() as pool:
        renders = (pool, [])
        steady = [run_case(c, out, params, fast, timer, progress, csv_hz=csv_hz, renders=renders) for c in cases]
        analytic_runs = {}
        scen = [run_scenario(s, out, params, fast, timer, progress, csv_hz=csv_hz, renders=renders,
                             reference_csv=reference_csv, analytic_runs=analytic_runs) for s in scenarios]

        # the paper reproduction needs nothing but the scenarios' analytic references (those that are its own
        # runs, scenario_final_states checks: not simulated twice), so the worker writes it while this process
        # goes on
        reproduction = pool.call(write_reproduction, out / "paper-reproduction.md", analytic_runs)
        closed = None
        if with_closed:
            # before the holds section: the square's video then renders while the holds studies run, instead of
            # after everything else with this process waiting for it (the report keeps its order)
            closed = run_closed_loop(out, params, fast, timer, progress, renders=renders)
        holds = run_holds(out, params, fast, timer, progress, renders=renders) if with_holds else None
        _collect_renders(renders[1], timer, progress)
        progress.now("writing the report")
        with timer("report"):
            reproduction.get()        # the worker wrote it (or this raises its error)
    with timer("report"):
        # the report links the layout; a copy keeps the folder self-contained

        write_atomic(out / LAYOUT_NAME, layout_path().read_text())
    with timer("report"):
        timings = dict(timer.phases)
        timings["total"] = time.perf_counter() - t0
        extra = []
        if holds is not None:
            for r in holds.real:
                first = next((e for e in r.events if e.get("first")), None)
                extra.append(f"{r.name} on the robot of real parts (--physics real): "
                             + ("no event, the paper's model holds over the run" if first is None else
                                f"the paper's model holds until its first event, {first['kind']} {first['contact']} "
                                f"(predicted {_s(first['predicted_t'])}, MuJoCo {_s(first['mujoco_t'])}: "
                                f"{first_event_status(r.events) or 'compared'})")
                             + ("; the run can be trusted" if not r.failures else f"; **FAIL**: {r.failures[0]}"))
        md = render_markdown(out, scen, steady, params.as_dict(), timings, fast, summary_extra=extra)
        if holds is not None:
            md = md.rstrip("\n") + "\n\n" + holds_markdown(holds, out)
        if closed is not None:
            md = md.rstrip("\n") + "\n\n" + closed_loop_markdown(closed, out)

        md = with_contents(md)
        write_atomic(out / "report.md", md)
        write_atomic(out / "report.html", markdown_to_html(md))
        failures = [f"case {s.case}: {f}" for s in steady for f in s.failures]
        failures += [f"{s.name}: {f}" for s in scen for f in s.failures]
        if holds is not None:
            failures += holds.failures
        if closed is not None:
            failures += [f"closed loop {f}" for f in closed.failures]
        summary = {"ok": not failures, "failures": failures, "timings_s": timings, "fast": fast,
                   "scenarios": {s.name: s.ok for s in scen}, "cases": {s.case: s.ok for s in steady}}
        if closed is not None:
            summary["closed_loop"] = {"ok": not closed.failures, "failures": closed.failures}
        if holds is not None:
            summary["holds"] = {
                "real": {r.name: {"events": r.events, "findings": r.findings, "trusted": not r.failures,
                                  "first_event": first_event_status(r.events)}
                         for r in holds.real},
                "verdicts": {k: [{"quantity": v.quantity, "value": v.value, "changes": v.changes,
                                  "tolerance": v.tolerance, "converged": v.converged} for v in vs]
                             for k, vs in holds.verdicts.items()},
                "three_way": holds.three_way}

        write_atomic(out / "summary.json", json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    progress.step("report")
    print(f"\nrun-all: {shown}/report.md, report.html, summary.json")
    print("  " + "  ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    for s in steady:
        print(f"  case {s.case} ({s.table}): {'pass' if s.ok else 'FAIL'}")
    for s in scen:
        print(f"  {s.name} ({s.figure}): {'pass' if s.ok else 'FAIL'}")
    if holds is not None:
        for r in holds.real:
            first = next((e for e in r.events if e.get("first")), None)
            what = ("no event" if first is None else
                    f"first event {first['kind']} {first['contact']} predicted {_s(first['predicted_t'])}, MuJoCo "
                    f"{_s(first['mujoco_t'])} ({first_event_status(r.events)})")
            print(f"  holds: {r.name} on --physics real: {what}; {'trusted' if not r.failures else 'FAIL'}")
        for name, v in holds.three_way.items():
            print(f"  holds: {name} at the contact law (prediction, {', '.join(v['law']) or 'no simulator'}): "
                  f"{v['label']}" + (" (second opinion missing: Drake not installed)" if v.get("second_opinion")
                                     else ""))
    if closed is not None:
        print(f"  closed loop (steps, square on paper and real parts): {'pass' if not closed.failures else 'FAIL'}")
    if failures:
        print(f"\n{len(failures)} check(s) failed:")
        for f in failures:
            print(f"  - {f}")
        return 1
    print("\nall checks passed")
    return 0


def _s(t) -> str:
    return "none" if t is None else f"{t:.4g} s"
