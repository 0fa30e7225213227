"""``diffbot simulate`` and ``diffbot compare`` of a closed-loop scenario (step_v, step_w, square, lemniscate).

The closed-loop options (``--controller``, ``--pose-source``, ``--encoder-cpr``) are refused for the
paper's open-loop scenarios and bad values exit 2, named. Outputs in ``--out``: ``metrics.json``
(compare), ``trajectory.csv`` (every dt, the plant's columns), ``controller.csv`` (every T_s: reference,
odometry, commands, duties, integrators, saturation; :data:`analytic.closedloop.LOG_COLUMNS`) and
``run.mcap`` (the models' runs).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from analytic.conventions import POSE_SOURCES
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, check_overrides
from analytic.control import check_sample_period
from analytic import Trajectory
from analytic.closedloop import LOG_COLUMNS, simulate_closed_loop as simulate_analytic_closed_loop

from . import _common as cli_common
from . import _options as cli_options
from ..computable import probe_analytic
from ..errors import CheckFailed, UsageError
from ..resources import closed_loop_layout_path
from ..outdir import OutputDir, write_json
from ..drake import simulate_closed_loop_drake
from ..checks import failures_of, findings_of
from ..outputs import csv_rows
from ..closedloop import write_controller_csv


__all__ = ["CONTROLLERS", "CONTROLLER_GROUPS", "CONTROLLER_UNITS", "log_trajectories", "add_arguments",
           "check_not_given", "controller_options", "cmd_simulate", "cmd_compare"]


#: The inner-loop variants: the designed LQR with conditional-integration anti-windup, or without it.
CONTROLLERS = ("lqr", "lqr-no-antiwindup")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The closed-loop options of ``simulate`` and ``compare``.

    Args:
        p: the command's parser, given ``--controller``, ``--pose-source`` and ``--encoder-cpr``.
    """
    p.add_argument("--controller", default=None, choices=CONTROLLERS,
                   help="closed-loop scenarios only: the velocity loop designed on (16)-(18) with anti-windup "
                        "(lqr, default) or without it")
    p.add_argument("--pose-source", default=None, choices=POSE_SOURCES,
                   help="closed-loop scenarios only: the pose the path follower steers by: wheel odometry "
                        "(default) or ground truth")
    p.add_argument("--encoder-cpr", type=int, default=None, metavar="N",
                   help="closed-loop scenarios only: quantise the motor angles to N counts per motor revolution "
                        "and estimate the speeds from them (default 0: exact speeds)")


def check_not_given(args, scenario: str) -> None:
    """Exit 2 if a closed-loop option was given for an open-loop scenario.

    Args:
        args: the parsed command line.
        scenario: the scenario's name, named in the refusal.

    Raises:
        UsageError: ``--controller``, ``--pose-source`` or ``--encoder-cpr`` was given.
    """
    given = [o for o, v in (("--controller", getattr(args, "controller", None)),
                            ("--pose-source", getattr(args, "pose_source", None)),
                            ("--encoder-cpr", getattr(args, "encoder_cpr", None))) if v is not None]
    if given:
        raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to the closed-loop scenarios "
                         f"({', '.join(CLOSED_LOOP_SCENARIOS)}) only; scenario {scenario} is open loop")


def controller_options(args) -> dict:
    """The closed loop's keyword options from the command line.

    Args:
        args: the parsed command line (``encoder_cpr``, ``pose_source``, ``controller``).

    Returns:
        ``pose_source`` (default "odometry"), ``encoder_cpr`` (default 0: exact speeds) and ``anti_windup``
        (True for ``--controller lqr``, the default).

    Raises:
        UsageError: a negative ``--encoder-cpr`` (exit 2).
    """
    cpr = 0 if args.encoder_cpr is None else args.encoder_cpr
    if cpr < 0:
        raise UsageError(f"--encoder-cpr = {cpr}: must be an integer >= 0 (0: exact speeds)")
    return {"pose_source": args.pose_source or "odometry", "encoder_cpr": cpr,
            "anti_windup": (args.controller or "lqr") == "lqr"}


def _prepare(args):
    sc = CLOSED_LOOP_SCENARIOS[args.scenario]

    check_overrides(f"scenario {sc.name}", sc.fixed(), cli_options.explicit(args))
    params = cli_common.resolve_params(args)
    p = sc.params(params)
    cli_common.check_dt(args.dt, sc.t_end)
    # the controller is designed on the paper model: a value it cannot compute with is named before the design
    model = "rigid" if getattr(args, "model", "paper") == "rigid" else "paper"
    cli_common.check_changed_computable(sc, params, cli_common.physics_of(args), probe_analytic((model,), args.dt),
                          f"the analytic {model} model at --dt {args.dt:g}")
    try:
        check_sample_period(p.T_s, args.dt)
    except ValueError as e:
        raise UsageError(str(e)) from None
    n_samp = round(sc.t_end / p.T_s)
    if abs(n_samp * p.T_s - sc.t_end) > 1e-9 * sc.t_end:
        raise UsageError(f"parameter T_s = {p.T_s!r} s: the scenario's {sc.t_end:g} s is not a whole number of "
                         "samples (allowed: T_s = t_end / n, a whole multiple of --dt)")
    live = [o for o, v in (("--live", getattr(args, "live", None)), ("--live-host", getattr(args, "live_host", None)),
                           ("--speed", getattr(args, "speed", None))) if v is not None]
    if live:
        raise UsageError(f"{' and '.join(live)}: a closed-loop run is not streamed live yet; drop the option and open "
                         "DIR/run.mcap in Foxglove after the run")
    if args.motor not in (None, "plugin"):
        raise UsageError(f"--motor {args.motor}: the closed loop runs on the native plugin motor only "
                         "(its control input is written between blocks of steps); drop --motor")
    return sc, params, p, controller_options(args)


#: The controller's signals as the numbers-only robot ``controller`` of run.mcap (``/controller/state``), by
#: group (the name ends with the unit), and their units.
CONTROLLER_GROUPS = {"command_m_s": ("v_cmd", "v_meas"), "command_rad_s": ("omega_cmd", "omega_meas"),
                     "duty_1": ("u_L_free", "u_P_free", "saturated"),
                     "integrator_m": ("z_v",), "integrator_rad": ("z_omega",),
                     "path_error_m": ("e_x", "e_y"), "path_error_rad": ("e_alpha",)}
CONTROLLER_UNITS = {"v_cmd": "m/s", "v_meas": "m/s", "omega_cmd": "rad/s", "omega_meas": "rad/s", "u_L_free": "1",
                    "u_P_free": "1", "saturated": "1", "z_v": "m", "z_omega": "rad", "e_x": "m", "e_y": "m",
                    "e_alpha": "rad"}


def log_trajectories(trajectory, log: np.ndarray, dt: float) -> dict:
    """What a closed-loop run adds to its log, on the robot's grid.

    ``controller`` (the controller's signals, held between samples as the robot saw them: numbers only,
    ``/controller/state``), and the ``reference`` and ``odometry`` poses as robots of their own (drawn as ghosts
    with their traces: the paths in the 3D scene; ``/reference/state``, ``/odometry/state``, and the errors
    ``/error/<robot>_minus_reference``, ``..._odometry``).

    Args:
        trajectory: the robot's run (its sample times ``t`` [s] are the grid).
        log: (n_samples, len(LOG_COLUMNS)) the controller's log, one row per sample period T_s
            (:data:`analytic.closedloop.LOG_COLUMNS`, time first).
        dt: the robot's step [s].

    Returns:
        "controller", "reference" and "odometry" -> its :class:`analytic.Trajectory`.
    """
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    n = len(trajectory.t)
    sub = max(1, int(round((log[1, 0] - log[0, 0]) / dt))) if len(log) > 1 else 1
    held = np.minimum(np.arange(n) // sub, len(log) - 1)
    controller = Trajectory(np.column_stack([trajectory.t] + [log[held, c[k]] for k in CONTROLLER_UNITS]),
                            ("t",) + tuple(CONTROLLER_UNITS), {"model": "controller"})
    t = log[:, 0]

    def pose(prefix, v, w):
        return Trajectory(np.column_stack([t, log[:, c[f"x_{prefix}"]], log[:, c[f"y_{prefix}"]],
                                           np.unwrap(log[:, c[f"alpha_{prefix}"]]), log[:, c[v]], log[:, c[w]]]),
                          ("t", "x_B", "y_B", "alpha", "v_B", "omega_B"), {"model": prefix})

    return {"controller": controller, "reference": pose("ref", "v_ref", "omega_ref"),
            "odometry": pose("odo", "v_meas", "omega_meas")}


def _write_log(args, out, trajectories: dict, p, sc, failures, log: np.ndarray | None = None,
               robot: str | None = None) -> None:
    if args.no_log:
        return
    from .. import mcaplog

    trajs = dict(trajectories)
    if log is not None:
        trajs.update(log_trajectories(trajs[robot], log, args.dt))
    mcaplog.write_run(out / "run.mcap", trajs, p, {"scenario": sc.name, "dt": args.dt},
                      reference=robot, solid=(robot,) if robot else None, units=CONTROLLER_UNITS,
                      groups={"controller": CONTROLLER_GROUPS}, numbers_only=("controller",),
                      run_end=("failed", failures[0]) if failures else None)


def _layout_hint() -> str:
    return f"open run.mcap in Foxglove with the layout {closed_loop_layout_path()}"


def cmd_simulate(args) -> int:
    """``diffbot simulate --scenario <closed-loop> --model paper|rigid|mujoco|drake``.

    Args:
        args: the parsed command line.

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad option or value (exit 2).
        CheckFailed: a check of the run failed (exit 1).
    """
    sc, params, p, opts = _prepare(args)
    if args.model == "paper-dae":
        raise UsageError("--model paper-dae has no closed loop; use paper, rigid, mujoco or drake")
    physics = cli_common.physics_of(args)
    if args.model not in ("mujoco", "drake") and args.physics is not None:
        raise UsageError("--physics applies to --model mujoco or drake only")
    if args.model == "drake":
        cli_common.drake_options(args)          # the extra installed, no MuJoCo-only option
    integrator = args.integrator or "rk4"
    if args.model == "mujoco":
        cli_common.route_mujoco_warnings()
        cli_common.preflight_mujoco(sc, params, args.dt, integrator, "plugin", physics)
    with OutputDir(args.out, overwrite=args.overwrite) as od:
        od.manifest.update(params=p.as_dict(), scenario=sc.name, model=args.model, dt=args.dt, controller=opts,
                           seeds={"note": "deterministic: no random numbers are drawn"})
        out, final = od.path, od.out
        if args.model == "mujoco":
            from ..closedloop import scores, simulate_closed_loop

            res = simulate_closed_loop(sc, params, dt=args.dt, integrator=integrator, physics=physics, **opts)
        elif args.model == "drake":
            from ..closedloop import scores

            res = simulate_closed_loop_drake(sc, params, dt=args.dt, physics=physics, **opts)
        else:
            from ..closedloop import scores

            res = simulate_analytic_closed_loop(sc, params, model=args.model, dt=args.dt, **opts)
        failures, findings = [], []
        if args.model not in ("mujoco", "drake") and res.trajectory.meta.get("diverged_at") is not None:
            # a simulator's run that stopped is judge_run's "no divergence" (below), named once
            failures.append(f"the run stopped at t = {res.trajectory.meta['diverged_at']:g} s: "
                            f"{res.trajectory.meta['diverged_why']}")
        if args.model in ("mujoco", "drake"):
            # the paper's assumptions on the run, as for an open-loop simulate: failures in the paper's world,
            # findings on real parts (only the trust checks fail there)
            from ..comparison import judge_run

            run_checks, feas = judge_run(res.trajectory, p, physics)
            failures += failures_of(run_checks)
            findings += findings_of(run_checks)
            od.manifest["feasibility"] = feas.as_dict()
        sc_ = scores(res, sc, p)
        write_json(out / "scores.json", {"scenario": sc.name, "model": args.model, "controller": res.meta,
                                         "scores": sc_, "prediction": res.design.predictions()})

        rows = csv_rows(res.trajectory, args.dt, args.csv_hz)
        res.trajectory.write_csv(out / "trajectory.csv", rows=rows)

        write_controller_csv(out / "controller.csv", res.log)
        _write_log(args, out, {args.model: res.trajectory}, p, sc, failures, res.log, args.model)
        t = sc_.get("tracking")
        print(f"wrote {final / 'trajectory.csv'}, {final / 'controller.csv'}, {final / 'scores.json'}"
              + ("" if args.no_log else f", {final / 'run.mcap'}") + f" (closed loop {sc.name}, model {args.model})")
        if not args.no_log:
            print(_layout_hint())
        if t:
            print(f"tracking: position RMS {t['position_rms'] * 1e3:.3f} mm, max {t['position_max'] * 1e3:.3f} mm; "
                  f"heading max {t['heading_max'] * 1e3:.3f} mrad; saturated {sc_['saturation']['time']:.2f} s")
        for f in findings:
            print(f"FINDING: {f}")
        if failures:
            for f in failures:
                print(f"FAIL: {f}", file=sys.stderr)
            raise CheckFailed(f"simulate {sc.name}: {len(failures)} check(s) failed (listed above), the first: "
                              f"{failures[0]}")
    return 0


def cmd_compare(args) -> int:
    """``diffbot compare --scenario <closed-loop>``: MuJoCo, rigid and paper closed loops, scored.

    Args:
        args: the parsed command line.

    Returns:
        The exit status, 0.

    Raises:
        UsageError: a bad option or value (exit 2).
        CheckFailed: a check of the comparison failed (exit 1).
    """
    from ..closedloop import compare_closed_loop

    sc, params, p, opts = _prepare(args)
    cli_options.video_seconds(args)                  # a bad --video length fails before anything runs
    physics = cli_common.physics_of(args)
    integrator = args.integrator or "rk4"
    sims = cli_options.simulators_of(args.simulators)
    if "drake" in sims:
        from ..drake import DrakeMissing, require_drake

        try:
            require_drake()
        except DrakeMissing as e:
            raise UsageError(f"--simulators {args.simulators}: {e}") from None
    cli_common.route_mujoco_warnings()
    cli_common.preflight_mujoco(sc, params, args.dt, integrator, "plugin", physics)
    with OutputDir(args.out, overwrite=args.overwrite) as od:
        od.manifest.update(params=p.as_dict(), target=sc.name, dt=args.dt, motor="plugin", integrator=integrator,
                           physics=physics, controller=opts, simulators=list(sims),
                           seeds={"note": "deterministic: no random numbers are drawn"})
        out, final = od.path, od.out
        res = compare_closed_loop(sc, params, dt=args.dt, integrator=integrator, physics=physics, simulators=sims,
                                  **opts)
        write_json(out / "metrics.json", res.metrics)

        rows = csv_rows(res.trajectory, args.dt, args.csv_hz)
        res.trajectory.write_csv(out / "trajectory.csv", columns=res.trajectory.columns, rows=rows)

        write_controller_csv(out / "controller.csv", res.logs["mujoco"])
        if res.drake is not None:
            write_controller_csv(out / "controller_drake.csv", res.logs["drake"])
        _write_log(args, out, {"mujoco": res.trajectory, **res.references,
                               **({"drake": res.drake} if res.drake is not None else {})}, p, sc, res.failures,
                   res.logs["mujoco"], "mujoco")
        videos = []
        seconds = cli_options.video_seconds(args)
        if seconds is not None:
            from .. import render

            with cli_common.stage("video (render and encode)"):
                job = render.closed_loop_job(sc.name, out, res.trajectory, res.logs["mujoco"], p, args.dt, integrator,
                                             title=render.video_title(sc.name, sc.figure, f"MuJoCo (--physics {physics})"),
                                             video_seconds=seconds, physics=physics)
                r = render.render_closed_loop(job)
            videos = r.files + r.images
        print(res.table)
        print(f"wrote {final / 'metrics.json'}, {final / 'trajectory.csv'}, {final / 'controller.csv'}"
              + "".join(f", {final / f.name}" for f in videos)
              + ("" if args.no_log else f", {final / 'run.mcap'}"))
        if not args.no_log:
            print(_layout_hint())
        if not res.ok:
            for f in res.failures:
                print(f"FAIL: {f}", file=sys.stderr)
            raise CheckFailed(f"compare {sc.name}: {len(res.failures)} check(s) failed (listed above)")
    return 0
