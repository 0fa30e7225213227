"""The other commands: ``params``, ``steady-state``, ``info``, ``recover``, ``sweep``, ``reproduce`` and
``run-all`` (the main job), each with the checks it makes before it starts."""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path

import analytic
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR
from analytic.overrides import check_used
from analytic.params import Params, describe
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, check_overrides
from analytic.trajectory import csv_stride

from ..budget import BASE_BYTES, check_info, check_memory, check_recover, check_steps
from ._common import (BYTES_PER_SAMPLE, CONVERGE_RUNS, case_scenario_of, check_changed_computable, check_open_loop_use,
                      fmt_state, inputs_of, physics_of, resolve_params, route_mujoco_warnings)
from ._options import explicit, simulators_of
from ..computable import probe_analytic, probe_mujoco
from ..errors import CheckFailed, Interrupted, UsageError, regular_input
from ..outdir import OutputDir, json_safe, write_atomic
from ..report import reproduction_markdown, write_reproduction
from .. import sweep as sw
from .. import closedloop as cls
from ..sweep import CSV_NAME, SETTLE_S, usable_cores

__all__ = ["cmd_params", "cmd_steady_state", "cmd_info", "cmd_recover", "cmd_sweep", "cmd_reproduce", "cmd_run_all"]

log = logging.getLogger("diffbot_mj")


def cmd_params(args) -> int:
    """``diffbot params``: every parameter's resolved value, unit, meaning, source and allowed range, one a line.

    Args:
        args: the parsed command line (``params``, ``sets``, ``physics``).

    Returns:
        The exit status, 0.
    """
    p = resolve_params(args)
    for row in describe():
        print(f"{row['name']:8s} = {getattr(p, row['name']):<10.6g} [{row['unit']}]  {row['doc']}  "
              f"({row['source']}; allowed {row['range']})")
    return 0


def cmd_steady_state(args) -> int:
    """``diffbot steady-state --case NAME``: the analytic model's steady state of a case, as text or ``--json``.

    Args:
        args: the parsed command line (``case``, ``model``, ``json`` and the parameter options).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a parameter the case fixes, or one this run ignores or cannot compute with (exit 2).
        CheckFailed: a steady-state value is not finite (exit 1; printed first, with ``errors`` in the JSON).
    """
    case = analytic.get_case(args.case)
    check_overrides(f"case {case.name}", case.fixed(), explicit(args))
    check_used(explicit(args), f"the analytic {args.model} model")
    check_open_loop_use(explicit(args), f"steady-state --case {case.name}")
    params = resolve_params(args)

    def steady(q: Params) -> str | None:
        try:
            bad = [k for k, v in analytic.steady_state(q, case.u_L, case.u_P, model=args.model).items()
                   if not math.isfinite(v)]
        except (ArithmeticError, ValueError, RuntimeError, analytic.ModelError) as e:   # the rigid solver's
            return f"the {args.model} model's steady state cannot be computed ({type(e).__name__}: {e})"
        return f"the {args.model} model's steady state is not finite ({', '.join(bad)})" if bad else None

    # a value the steady state cannot be computed with is named, with the range that computes (exit 2)
    check_changed_computable(case, params, "paper", steady, f"steady-state --case {case.name}")
    p = case.params(params)
    ss = analytic.steady_state(p, case.u_L, case.u_P, model=args.model)
    bad = {k: f"not finite ({v!r}): the parameters leave the model's range of numbers"
           for k, v in ss.items() if not math.isfinite(v)}
    if args.json:
        out = json_safe(dict(ss))
        if bad:
            out["errors"] = bad
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        print(f"steady state {case.name} ({case.table}; u = ({case.u_L:g}, {case.u_P:g}), "
              f"l_L = {p.l_L:g} m, l_P = {p.l_P:g} m), model {args.model}:")
        print(fmt_state(ss))
    if bad:
        raise CheckFailed("steady state: " + "; ".join(f"{k} {v}" for k, v in bad.items()))
    return 0



def cmd_info(args) -> int:
    """``diffbot info FILE``: what a run's MCAP holds, with its Foxglove layout.

    With ``--layout FILE.json`` the log's own layout is written there; else a layout file beside the log is named.

    Args:
        args: the parsed command line (``file``, ``layout``, ``max_memory_gb``).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a missing, unreadable or cut file, a file too large for the memory limit, or a ``--layout``
            that is not a .json file in an existing folder (exit 2).
    """
    from diffbot_mj.mcaplog import LAYOUT_FILE, format_info, layout_for_log, log_info

    check_info(regular_input(args.file, "FILE", "a run's .mcap, e.g. OUT/run.mcap"), args.max_memory_gb)
    info = log_info(args.file)        # UsageError (exit 2) naming a missing, unreadable or cut file
    layout = None
    if args.layout is not None:
        target = Path(args.layout)
        if target.suffix != ".json" or target.is_dir():
            raise UsageError(f"--layout {args.layout!r}: must name a .json file to write (e.g. --layout layout.json)")
        if not target.parent.is_dir():
            raise UsageError(f"--layout {args.layout!r}: the folder {str(target.parent)!r} does not exist")
        write_atomic(target, json.dumps(layout_for_log(info.path), indent=2, allow_nan=False) + "\n")
        layout = target
    elif (info.path.parent / LAYOUT_FILE).is_file():
        layout = info.path.parent / LAYOUT_FILE
    print(format_info(info, layout))
    return 0


def cmd_recover(args) -> int:
    """``diffbot recover SRC DST``: the intact part of a damaged or cut MCAP written to DST, and what was lost.

    Args:
        args: the parsed command line (``src``, ``dst``, ``max_memory_gb``).

    Returns:
        The exit status: 0 when SRC was recovered whole, 1 when anything was lost (said on stderr).

    Raises:
        UsageError: a bad SRC or DST, or a SRC too large for the memory limit (exit 2).
    """
    from diffbot_mj import mcaplog

    src, dst = Path(args.src), Path(args.dst)
    check_recover(regular_input(src, "SRC", "an MCAP file on disk"), args.max_memory_gb)
    rep = mcaplog.recover(src, dst)  # UsageError (exit 2) naming a bad SRC or DST
    if rep.intact:
        state = "was complete, copied"
    elif rep.stopped_because.startswith("cut short"):
        state = f"was cut short ({rep.stopped_because})"
    elif rep.altered and not rep.chunks_lost and not rep.skipped:
        state = "was altered"
    else:
        state = f"was damaged ({rep.stopped_because})"
    lost = "" if rep.messages_lost is None else f", {rep.messages_lost} message(s) lost"
    print(f"{args.src} {state}: wrote {args.dst} with {rep.chunks} intact chunk(s), {rep.messages} message(s), "
          f"{rep.metadata} metadata and {rep.attachments} attachment record(s); {rep.chunks_lost} chunk(s) lost"
          f"{lost}, {rep.bytes_dropped} byte(s) skipped"
          + ("" if rep.last_log_time_ns is None else f"; last log time {rep.last_log_time_ns * 1e-9:.3f} s"))
    for a in rep.altered:
        print(f"ALTERED: {a}")
    for m in rep.metadata_lost:
        print(f"LOST: metadata record {m!r} (in the source's index, not kept intact)")
    for m in rep.attachments_lost:
        print(f"LOST: attachment {m!r} (in the source's index, not kept intact)")
    if rep.messages_unknown_channel:
        print(f"LOST: {rep.messages_unknown_channel} message(s) whose channel record survives nowhere")
    for u in rep.unverified:
        print(f"UNVERIFIED: {u}")
    if not rep.intact:
        why = [f"{rep.chunks_lost} chunk(s) lost"] if rep.chunks_lost else []
        why += [f"{len(rep.altered)} CRC check(s) failed"] if rep.altered else []
        why += [f"{rep.bytes_dropped} byte(s) unreadable"] if rep.bytes_dropped and not rep.chunks_lost else []
        why += [f"{len(rep.metadata_lost) + len(rep.attachments_lost)} indexed record(s) lost"] if (
            rep.metadata_lost or rep.attachments_lost) else []
        why += ["the source ends before its DataEnd, summary and footer"] if not why and not rep.complete else []
        why += [f"{rep.messages_lost} message(s) lost"] if rep.messages_lost and not rep.chunks_lost else []
        print(f"diffbot recover: check failed: {args.src} was not recovered whole: {'; '.join(why) or 'see above'}"
              + (f" (skipped byte ranges {list(rep.skipped)})" if rep.skipped else ""), file=sys.stderr)
        return 1
    return 0


def cmd_sweep(args) -> int:
    """``diffbot sweep``: a scenario over a grid of parameter values, into ``--out`` (``--resume`` continues one).

    Args:
        args: the parsed command line (``scenario``, ``grid``, the run, engine and output options).

    Returns:
        The exit status: 0; CheckFailed's when a point is not ok; an interrupted sweep's own (said on stderr,
        with how to continue it).

    Raises:
        UsageError: a bad option, grid or parameter, the drake extra missing for ``--simulators``, or work beyond
            the step or memory limits (exit 2).
    """
    sc = CLOSED_LOOP_SCENARIOS.get(args.scenario) or analytic.get_scenario(args.scenario)
    fixed = {k: v for k, v in sc.fixed().items() if not any(g.partition("=")[0].strip() == k for g in args.grid)}
    # the scenario fixes its geometry: a --set of it would be replaced at every point (a gridded one is swept)
    check_overrides(f"scenario {sc.name}", fixed, explicit(args))
    if physics_of(args) != "real":
        check_used(set(explicit(args)) | {g.partition("=")[0].strip() for g in args.grid}, "--physics paper")
    if args.scenario not in CLOSED_LOOP_SCENARIOS:
        check_open_loop_use(set(explicit(args)) | {g.partition("=")[0].strip() for g in args.grid},
                             f"sweep {args.scenario} --physics {physics_of(args)} --simulators {args.simulators}")
    try:
        grid = sw.parse_grid(args.grid)
        spec = sw.make_spec(args.scenario, grid, resolve_params(args), dt=args.dt, t_end=args.t_end,
                            integrator=args.integrator, physics=physics_of(args), converge=args.converge,
                            simulators=simulators_of(args.simulators))
        if "drake" in spec.simulators:
            from diffbot_mj.drake import DrakeMissing, require_drake

            try:
                require_drake()
            except DrakeMissing as e:
                raise UsageError(f"--simulators {args.simulators}: {e}") from None
        if args.resume and args.overwrite:
            raise UsageError("--resume and --overwrite exclude each other: continue the sweep in --out, or replace it")
        _check_sweep_work(spec, args)
        engine = sw.make_engine(args.engine, threads=args.threads, address=args.address, workers=args.workers)
        oc = sw.run_to_folder(spec, args.out, engine, resume=args.resume, overwrite=args.overwrite, chunk=args.chunk)
    except sw.SweepInterrupted as e:
        if e.kept is None:
            print(f"diffbot sweep: {e}; no point was kept", file=sys.stderr)
        else:
            print(f"diffbot sweep: {e}; the points done so far are in {e.kept / CSV_NAME}: continue with "
                  f"--resume --out {e.resume_out}"
                  + (f" (the previous sweep in {args.out} is unchanged)" if e.kept != Path(args.out) else ""),
                  file=sys.stderr)
        return e.exit_code
    except Interrupted as e:
        print(f"diffbot sweep: {e}; no point was kept", file=sys.stderr)
        return e.exit_code
    if oc.already_complete:
        print(f"{args.out}: the sweep is already complete ({oc.summary()}); nothing to do")
    else:
        print((Path(args.out) / "sweep.md").read_text())
        print(f"{oc.summary()}; computed {oc.computed} point(s) in {oc.seconds:.2f} s on the {oc.engine} engine "
              f"(start-up {oc.startup_s:.2f} s)" + (f", resumed at point {oc.resumed_from}" if oc.resumed_from else ""))
        if oc.throughput is not None:
            print(oc.throughput.line())
        maps = ", validity.png, validity.svg" if len(spec.names) <= 2 else ""
        print(f"wrote {args.out}/sweep.csv, sweep.md, sweep.png{maps}, sweep.manifest.json")
    if not oc.ok:
        print(f"diffbot sweep: check failed: {oc.failure()}", file=sys.stderr)
        return CheckFailed.exit_code
    return 0


def _check_sweep_work(spec, args) -> None:
    """A sweep's physics steps and memory, estimated before anything starts (exit 2 beyond the limits)."""
    def count(n: int) -> str:
        return f"{n:,}" if n < 10**12 else f"{n:.3g}"

    what = f"sweep of {count(spec.n_points)} point(s) x {count(spec.n_steps)} steps (dt = {spec.dt:g} s)"
    per_point = (spec.n_steps + SETTLE_S / spec.dt) * (1 + (CONVERGE_RUNS if spec.converge else 0))
    check_steps(spec.n_points * per_point, args.max_steps, what, "use fewer grid values, a larger --dt or a "
                 "shorter --t-end")

    workers = args.threads or args.workers or usable_cores()
    # each worker records its point's trajectory; the sweep keeps ~26 bytes a point (the summary) and a
    # chunk list (~100 bytes a chunk of >= 1 point)
    need = (BASE_BYTES + workers * (spec.n_steps + 1) * BYTES_PER_SAMPLE["mujoco"]
            + spec.n_points * (26 + 100))
    check_memory(need, args.max_memory_gb, what, f"{workers} worker(s) x {count(spec.n_steps + 1)} samples x "
                 f"{BYTES_PER_SAMPLE['mujoco'] / 1e3:.1f} kB, plus {count(spec.n_points)} points x 126 bytes, plus "
                 f"{BASE_BYTES / 1e9:.1f} GB", "use fewer points or a shorter --t-end")


def cmd_reproduce(args) -> int:
    """``diffbot reproduce``: the reproduction Markdown, on stdout or written to ``--out``.

    Args:
        args: the parsed command line (``out``: the Markdown file to write; None: stdout).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: ``--out`` is a directory (exit 2).
    """
    if args.out is None:               # never a file the user did not name (no ./docs/ in the cwd)
        sys.stdout.write(reproduction_markdown())
        return 0
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out {out} is a directory; name the Markdown file to write, e.g. {out / 'reproduction.md'}")
    path = write_reproduction(out)
    print(f"wrote {path}")
    return 0


def _check_gl_environment() -> None:
    """MUJOCO_GL checked before anything runs (MuJoCo's renderer reads it when the first frame is drawn)."""
    import os

    try:
        import mujoco.rendering.classic.gl_context  # noqa: F401 - it validates MUJOCO_GL on import
    except ImportError:
        return                                    # another MuJoCo layout: render names the problem itself
    except RuntimeError as e:
        if "MUJOCO_GL" not in str(e):
            raise
        raise UsageError(f"environment: MUJOCO_GL = {os.environ.get('MUJOCO_GL')!r} is not a value MuJoCo "
                         "accepts (on Linux: osmesa or egl for off-screen renders, glx or glfw with a display); "
                         "e.g. MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa") from None


def cmd_run_all(args) -> int:
    """``diffbot run-all``: every section of the main job into ``--out``, its run logs included.

    Args:
        args: the parsed command line (``out``, ``overwrite``, ``fast``, ``only``, ``csv_hz``, ``reference_csv`` and
            the parameter and limit options).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad MUJOCO_GL, option or parameter, or work beyond the limits (exit 2).
        CheckFailed: a check failed (exit 1; listed above and in summary.json).
    """
    _check_gl_environment()                   # before run_all's imports, which load the renderer
    from diffbot_mj.mainjob import run_all

    route_mujoco_warnings()
    params = resolve_params(args)
    csv_stride(DEFAULT_DT, args.csv_hz)      # a bad --csv-hz fails before anything runs
    if args.reference_csv and args.only and not any(n in analytic.SCENARIOS for n in args.only):
        raise UsageError(f"--reference-csv: --only {' '.join(args.only)} runs no scenario, so there is no reference "
                         f"trajectory to write (allowed with: {', '.join(sorted(analytic.SCENARIOS))}; a case's "
                         "analytic steady states are in its metrics.json)")
    _probe_run_all(args, params)              # first: the plan's case lengths need computable parameters
    _check_run_all_work(args, params)
    with OutputDir(args.out, overwrite=args.overwrite) as od:
        od.manifest.update(params=params.as_dict(), fast=args.fast,
                           seeds={"note": "deterministic: no random numbers are drawn"})
        rc = run_all(od.path, params, fast=args.fast, csv_hz=args.csv_hz, shown_as=od.out,
                     only=tuple(args.only) if args.only else None, reference_csv=args.reference_csv)
        print(f"run logs: {od.out}/*/run.mcap (open one in Foxglove with the layout.json beside it)")
        if rc:
            raise CheckFailed("run-all: checks failed (listed above and in summary.json)")
    return 0


def _run_all_plan(params: Params, fast: bool, only) -> list[tuple[str, float, int]]:
    """The main job's MuJoCo runs, section by section: (what, simulated seconds of one run, how many runs).

    Read from the constants the sections run with (durations, the convergence reruns of a first event, the
    validity map's grid, the contact stiffnesses of the three-way verdicts); Drake's runs are not MuJoCo steps.
    """
    from diffbot_mj import mainjob as holds
    from diffbot_mj.comparison import case_scenario
    from diffbot_mj.mainjob import FAST_T_END, MAIN_JOB_SCENARIOS
    from diffbot_mj.experiment import STIFFNESS_SCALES

    plan = []
    for c in sorted(analytic.CASES):
        if not only or c in only:
            plan.append((f"case {c}", 8.0 if fast else case_scenario(analytic.get_case(c), params).t_end,
                         1 + CONVERGE_RUNS))
    for n in MAIN_JOB_SCENARIOS:
        if not only or n in only:
            plan.append((n, FAST_T_END[n] if fast else analytic.get_scenario(n).t_end, 1 + CONVERGE_RUNS))
    if not only or "holds" in only:
        for n in ("fig9", "C"):
            plan.append((f"holds {n} (real)", 1.0 if fast else holds.REAL_T_END[n], 1))
        plan.append(("holds: convergence verdicts", 0.3 if fast else holds.VERDICT_T_END, 2 * (1 + CONVERGE_RUNS)))
        plan.append(("holds: three-way verdicts", holds.THREE_WAY_T_END, 2 * (1 + CONVERGE_RUNS + len(STIFFNESS_SCALES))))
        grid = math.prod(len(v) for v in holds.MAP_GRID.values())
        plan.append(("holds: validity map", 2.0 if fast else analytic.get_scenario("fig9").t_end, grid))
    if not only or "closed-loop" in only:
        for n in ("step_v", "step_w", "square"):
            t = cls.FAST_T_END[n] if fast else cls.T_END[n]
            plan.append((f"closed loop {n}", CLOSED_LOOP_SCENARIOS[n].t_end if t is None else t, 1))
        plan.append(("closed loop square (real)", cls.FAST_T_END["square"] if fast else cls.REAL_T_END, 1))
    return plan


def _probe_run_all(args, params: Params) -> None:
    """The parameters the user changed, probed in each experiment run-all runs open loop (its geometry and
    inputs; the analytic reference, then the MuJoCo robot): a value they cannot compute with is exit 2 before
    anything runs (diffbot_mj.computable). Nothing runs for the preset."""
    from diffbot_mj.mainjob import MAIN_JOB_SCENARIOS

    only = args.only
    exps = [case_scenario_of(analytic.get_case(c), params, "paper", DEFAULT_DT) for c in sorted(analytic.CASES)
            if not only or c in only]
    exps += [analytic.get_scenario(n) for n in MAIN_JOB_SCENARIOS if not only or n in only or "holds" in only]
    for sc in exps:
        what = f"run-all ({sc.name}): the analytic paper model at --dt {DEFAULT_DT:g}"
        check_changed_computable(sc, params, "paper", probe_analytic(("paper",), DEFAULT_DT, inputs_of(sc)), what)
        check_changed_computable(sc, params, "paper", probe_mujoco(DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR, "paper",
                                                            inputs_of(sc)), f"run-all ({sc.name}): the MuJoCo robot")


def _check_run_all_work(args, params: Params) -> None:
    """run-all's MuJoCo steps and memory, estimated from its plan before anything runs (exit 2 beyond the limits;
    with -v, the estimate)."""
    plan = _run_all_plan(params, args.fast, args.only)
    steps = sum(round(t / DEFAULT_DT) * k for _, t, k in plan)
    what = f"run-all{' --fast' if args.fast else ''}" + "".join(f" --only {o}" for o in args.only)
    log.debug("%s: %s", what, ", ".join(f"{w} {t:g} s x {k}" for w, t, k in plan))
    check_steps(float(steps), args.max_steps, f"{what} ({len(plan)} run group(s) at dt = {DEFAULT_DT:g} s; the convergence reruns counted at full length, so an upper bound)",
                 "run fewer experiments (--only) or --fast")
    longest = max((t for _, t, _ in plan), default=0.0)
    n = round(longest / DEFAULT_DT) + 1
    # one run's samples are held at a time; the render worker is an interpreter of its own
    check_memory(2 * BASE_BYTES + n * BYTES_PER_SAMPLE["mujoco"], args.max_memory_gb, what,
                 f"the longest run's {n:,} samples x {BYTES_PER_SAMPLE['mujoco'] / 1e3:.1f} kB, plus "
                 f"{BASE_BYTES / 1e9:.1f} GB each for this process and its render worker",
                 "run fewer experiments (--only) or --fast")
