"""The run commands: ``diffbot simulate`` (one model, its CSV and MCAP) and ``diffbot compare`` (MuJoCo
against both analytic models, and Drake with ``--simulators``; metrics, plots, the log and the video)."""

from __future__ import annotations

import contextlib
import logging
import sys
from pathlib import Path

import analytic
from analytic.overrides import check_used
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, check_overrides
from analytic.trajectory import csv_stride
from analytic import COLUMNS

import diffbot_mj

from ..budget import check_steps
from ._common import (CONVERGE_RUNS, case_scenario_of, check_dt, check_open_loop_use, check_run_memory, debug_checks,
                      finite_check, layout_hint, mujoco_options, physics_of, preflight_mujoco, preflight_numbers,
                      resolve_params, route_mujoco_warnings, stage)
from ._options import explicit, simulators_of, start_live, video_seconds
from ..errors import CheckFailed, UsageError
from ..outdir import OutputDir
from . import _closedloop as closedloop_cli
from ..checks import timed
from ..outputs import csv_rows, write_compare_outputs

__all__ = ["cmd_simulate", "cmd_compare"]

log = logging.getLogger("diffbot_mj")


def cmd_simulate(args) -> int:
    """``diffbot simulate``: one model's run of a scenario into ``--out`` (a closed-loop scenario's in its own module).

    Args:
        args: the parsed command line (``scenario``, ``model`` and the run, parameter and output options).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad option, value or parameter, or work beyond the limits (exit 2).
        CheckFailed: a check of the run failed (exit 1).
    """
    if args.scenario in CLOSED_LOOP_SCENARIOS:
        return closedloop_cli.cmd_simulate(args)
    closedloop_cli.check_not_given(args, args.scenario)
    sc = analytic.get_scenario(args.scenario)
    check_overrides(f"scenario {sc.name}", sc.fixed(), explicit(args))
    params = resolve_params(args)
    motor, integrator = mujoco_options(args, args.model)
    if args.model != "mujoco" or physics_of(args) != "real":
        check_used(explicit(args), f"--model {args.model}" if args.model != "mujoco" else "--physics paper")
    check_open_loop_use(explicit(args), f"simulate {sc.name} --model {args.model} --physics {physics_of(args)}")
    n = check_dt(args.dt, sc.t_end)
    check_run_memory(n + 1, "mujoco" if args.model in ("mujoco", "drake") else "analytic", args.max_memory_gb,
                  f"simulate {sc.name} at dt = {args.dt:g} s")
    check_steps(float(n) if args.model == "mujoco" else 0.0, args.max_steps,
                 f"simulate {sc.name} at dt = {args.dt:g} s")
    csv_stride(args.dt, args.csv_hz)         # a bad --csv-hz fails before anything runs
    physics = physics_of(args)
    preflight_numbers(args, sc, params)
    if args.model == "mujoco":
        route_mujoco_warnings()
        with stage("preflight (the model compiles and steps)"):
            preflight_mujoco(sc, params, args.dt, integrator, motor, physics)
    live, sinks = start_live(args)
    with live, OutputDir(args.out, overwrite=args.overwrite) as od, contextlib.ExitStack() as log_stack:
        od.manifest.update(params=sc.params(params).as_dict(), scenario=sc.name, model=args.model, dt=args.dt,
                           motor=motor if args.model == "mujoco" else None,
                           integrator=integrator if args.model == "mujoco" else None,
                           physics=physics if args.model in ("mujoco", "drake") else None,
                           seeds={"note": "deterministic: no random numbers are drawn"})
        out, final = od.path, od.out
        findings: list[tuple[float | None, str]] = []
        failures: list[tuple[float | None, str]] = []      # (first time [s], what failed)
        if args.model == "mujoco":
            from diffbot_mj.outputs import streaming_log

            with stage("analytic references for the log"):
                slog = None if args.no_log else log_stack.enter_context(
                    streaming_log(out / "run.mcap", sc, params, args.dt, integrator, motor, physics, sinks=sinks))
            with stage(f"MuJoCo run of {sc.t_end:g} s" + ("" if slog is None else ", logged as it runs")):
                tr = diffbot_mj.simulate_scenario(sc, params, dt=args.dt, integrator=integrator, motor=motor,
                                                  on_chunk=None if slog is None else slog.on_chunk,
                                                  model_kwargs={"physics": physics})
            from diffbot_mj.comparison import judge_run
            from diffbot_mj.outputs import check_entries

            with stage("checks"):
                checks, feas = judge_run(tr, sc.params(params), physics)
                failures, findings = timed(checks)
            od.manifest["feasibility"] = feas.as_dict()
            od.manifest["findings"] = [{"t_first": t, "finding": m} for t, m in findings]
            entries = check_entries(feas.as_dict()["findings"], [m for _, m in failures], [m for _, m in findings])
            debug_checks(entries)
            if slog is not None:
                slog.outcome(entries, failed=bool(failures), status_reason=failures[0][1] if failures else None)
        elif args.model == "drake":
            from diffbot_mj.drake import simulate_drake
            from diffbot_mj.comparison import judge_run

            tr = simulate_drake(sc, params, dt=args.dt, physics=physics)
            checks, feas = judge_run(tr, sc.params(params), physics)
            failures, findings = timed(checks)
            od.manifest["feasibility"] = feas.as_dict()
            od.manifest["findings"] = [{"t_first": t, "finding": m} for t, m in findings]
            if not args.no_log:
                from diffbot_mj import mcaplog

                # the analytic models beside it as ghosts, as beside MuJoCo's robot (errors Drake - each)
                refs = {m: analytic.simulate_scenario(sc, params, model=m, dt=args.dt) for m in ("paper", "rigid")}
                mcaplog.write_run(out / "run.mcap", {"drake": tr, **refs}, sc.params(params),
                                  {"scenario": sc.name, "dt": args.dt, "physics": physics}, reference="drake",
                                  run_end=("failed", failures[0][1]) if failures else None)
        else:
            tr = analytic.simulate_scenario(sc, params, model=args.model, dt=args.dt)
            try:
                finite_check(tr, ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "x_B", "y_B"),
                              f"{args.model} model")
            except CheckFailed as e:
                failures.append((None, str(e)))
            if not args.no_log:
                from diffbot_mj import mcaplog

                mcaplog.write_run(out / "run.mcap", {args.model: tr}, sc.params(params),
                                  {"scenario": sc.name, "dt": args.dt}, reference=None,
                                  run_end=("failed", failures[0][1]) if failures else None,
                                  sinks=sinks, handle_signals=not sinks)   # live: the CLI's Interrupted ends the pacing
        log_stack.close()          # the MCAP is finished before the folder is committed

        rows = csv_rows(tr, args.dt, args.csv_hz)
        tr.write_csv(out / "trajectory.csv", rows=rows)
        every = f", one row per {(rows[1] - rows[0]) * args.dt:g} s" if len(rows) > 1 else ""
        print(f"wrote {final / 'trajectory.csv'} ({len(rows)} rows, t = 0 .. {tr.t[-1]:g} s{every} of dt = "
              f"{args.dt:g} s, model {args.model}, scenario {sc.name})")
        if not args.no_log:
            print(f"wrote {final / 'run.mcap'} ({layout_hint(out / 'run.mcap', final)})")
        if args.model in ("mujoco", "drake"):
            extra = ("t",) + tuple(c for c in tr.columns if c not in COLUMNS)
            tr.write_csv(out / "contacts.csv", columns=extra, rows=rows)
            print(f"wrote {final / 'contacts.csv'} (contact normal loads N_*, friction demand fd_*, slip speeds "
                  "slip_*, tilt)")
        for _, f in findings:
            print(f"FINDING: {f}")
        if failures:
            for _, f in failures:
                print(f"FAIL: {f}", file=sys.stderr)
            raise CheckFailed(f"simulate {sc.name}: {len(failures)} check(s) failed (listed above), the first: "
                              f"{failures[0][1]}")
    return 0


def _target(name: str):
    if name in analytic.CASES:
        return analytic.get_case(name)
    return analytic.get_scenario(name)


def _print_drake(metrics: dict) -> None:
    d = metrics.get("simulators", {}).get("drake", {})
    if "signals" in d:
        worst = max(d["signals"].items(), key=lambda kv: -1 if kv[1]["max_rel"] is None else kv[1]["max_rel"])
        print(f"Drake vs rigid model: worst signal {worst[0]} max relative error {worst[1]['max_rel']:.3g}; "
              f"final contact points within {max(d['points'].values()) * 1e3:.4g} mm ({d['contact']} contact, SAP)")
    if d.get("stalled_at") is not None:
        print(f"Drake: SAP stalled from t = {d['stalled_at']:g} s (the speeds stop changing; docs/limits.md section 10)")
    if "steady_rel" in d:
        print(f"Drake final sample vs rigid steady state: worst relative {max(d['steady_rel'].values()):.3g}")
    v = metrics.get("first_event_verdict")
    if v:
        print(f"first event verdict: {v['label']}: {v['note']}")


def cmd_compare(args) -> int:
    """``diffbot compare``: MuJoCo against the analytic models on a scenario or case, into ``--out``.

    A closed-loop scenario is compared in its own module (:mod:`diffbot_mj.cli._closedloop`).

    Args:
        args: the parsed command line (``scenario`` and the run, parameter, simulator, video and output options).

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad option, value or parameter, or work beyond the limits (exit 2).
        CheckFailed: a check of the comparison failed (exit 1).
    """
    if args.scenario in CLOSED_LOOP_SCENARIOS:
        return closedloop_cli.cmd_compare(args)
    closedloop_cli.check_not_given(args, args.scenario)
    tgt = _target(args.scenario)
    what = f"case {tgt.name}" if tgt.name in analytic.CASES else f"scenario {tgt.name}"
    check_overrides(what, tgt.fixed(), explicit(args))
    params = resolve_params(args)
    motor, integrator = mujoco_options(args, "mujoco")
    physics = physics_of(args)
    sims = simulators_of(args.simulators)
    if "drake" in sims:
        from diffbot_mj.drake import DrakeMissing, require_drake

        try:
            require_drake()
        except DrakeMissing as e:
            raise UsageError(f"--simulators {args.simulators}: {e}") from None
    if physics != "real":
        check_used(explicit(args), "--physics paper")
    check_open_loop_use(explicit(args), f"compare {args.scenario} --physics {physics} --simulators "
                         f"{','.join(sims)}")
    from diffbot_mj.experiment import run_experiment
    from diffbot_mj.outputs import streaming_log

    route_mujoco_warnings()
    sc = case_scenario_of(tgt, params, physics, args.dt) if tgt.name in analytic.CASES else tgt
    n = check_dt(args.dt, sc.t_end)
    check_run_memory(n + 1, "mujoco", args.max_memory_gb, f"compare {args.scenario} at dt = {args.dt:g} s")
    check_steps(float(n) * (1 + CONVERGE_RUNS), args.max_steps, f"compare {args.scenario} at dt = {args.dt:g} s "
                 "(the run and its first event's convergence reruns)")
    csv_stride(args.dt, args.csv_hz)         # a bad --csv-hz fails before anything runs
    video_seconds(args)                      # and a bad --video length
    preflight_numbers(args, sc, params)
    with stage("preflight (the model compiles and steps)"):
        preflight_mujoco(sc, params, args.dt, integrator, motor, physics)
    live, sinks = start_live(args)
    with live, OutputDir(args.out, overwrite=args.overwrite) as od, contextlib.ExitStack() as log_stack:
        od.manifest.update(params=sc.params(params).as_dict(), target=args.scenario, dt=args.dt, motor=motor,
                           integrator=integrator, physics=physics,
                           seeds={"note": "deterministic: no random numbers are drawn"})
        drake = None
        if "drake" in sims:
            from diffbot_mj.experiment import drake_run

            # first, so that the streamed log draws Drake's robot beside MuJoCo's as MuJoCo runs
            with stage(f"Drake run of {sc.t_end:g} s"):
                drake = drake_run(sc, params, args.dt, physics)
        with stage("analytic references" + ("" if args.no_log else ", the log opened")):
            slog = None if args.no_log else log_stack.enter_context(
                streaming_log(od.path / "run.mcap", sc, params, args.dt, integrator, motor, physics, sinks=sinks,
                              simulations=None if drake is None else {"drake": drake}))
        # the world of real parts runs the stated contact law in every simulator (docs/limits.md section 9)
        with stage(f"MuJoCo run of {sc.t_end:g} s, its checks and events" + (", Drake beside it" if "drake" in sims
                                                                               else "")):
            res = run_experiment(args.scenario, params, dt=args.dt, integrator=integrator, motor=motor,
                                 physics=physics, simulators=sims,
                                 on_chunk=None if slog is None else slog.on_chunk,
                                 references=None if slog is None else slog.references, drake=drake)
        log.debug("timings: %s", ", ".join(f"{k} {v:.2f} s" for k, v in res.timings.items()))

        case_p = tgt.params(params) if tgt.name in analytic.CASES else None
        write_compare_outputs(res, od.path, args.dt, args.csv_hz, case_p)
        videos = _compare_video(args, res, tgt, od.path, integrator, physics)
        from diffbot_mj.outputs import compare_entries

        entries = compare_entries(res)
        debug_checks(entries)
        if slog is not None:
            slog.outcome(entries, failed=bool(res.failures), status_reason=res.failures[0] if res.failures else None)
        log_stack.close()
        print(res.table)
        for f in res.metrics.get("findings", []):
            print(f"FINDING: {f}")
        for e in res.metrics["events"]:
            print(f"event {e['kind']} {e['contact']}: predicted t = {e['predicted_t']}, MuJoCo t = {e['mujoco_t']}"
                  + (f", Drake t = {e['drake_t']}" if "drake_t" in e else "") + f"; {e['note']}")
        if "drake" in sims:
            _print_drake(res.metrics)
        final = od.out
        print(f"wrote {final / 'metrics.json'}, {final / 'trajectory.csv'}"
              + "".join(f", {final / f.name}" for f in videos)
              + ("" if args.no_log else f", {final / 'run.mcap'} ({layout_hint(od.path / 'run.mcap', final)})"))
        if not res.ok:
            for f in res.failures:
                print(f"FAIL: {f}", file=sys.stderr)
            raise CheckFailed(f"compare {args.scenario}: {len(res.failures)} check(s) failed (listed above)")
    return 0


#: allowed lengths of ``compare --video SECONDS`` [s of video]

def _compare_video(args, res, tgt, out: Path, integrator: str, physics: str) -> list[Path]:
    """``compare --video``: the chase video, its poster and the top-down still into ``out``; [] without it."""
    seconds = video_seconds(args)
    if seconds is None:
        return []
    from diffbot_mj import render

    figure = getattr(tgt, "figure", "") or getattr(tgt, "table", "")
    name = f"case{tgt.name}" if tgt.name in analytic.CASES else tgt.name
    with stage("video (render and encode)"):
        r = render.render_experiment(render.compare_job(res, name, figure, out, args.dt, integrator, physics,
                                                        video_seconds=seconds))
    log.debug("video: %d frames in %.1f s", r.frames, r.seconds)
    return r.files + r.images
