"""The ``diffbot`` command line.

Exit codes, for every subcommand: 0 ran and every check passed; 1 ran and a
physics, agreement or feasibility check failed (named); 2 bad input, usage or
environment (named: what, which value, what is allowed); 128 + N on signal N.
No traceback for a user's mistake (``--debug`` shows one).

Analytic commands import no MuJoCo; MuJoCo is imported only by the commands
that need it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import sys
from pathlib import Path

import analytic
from analytic.conventions import (ANALYTIC_MODELS, DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR, INTEGRATORS, MOTORS,
                                  PHYSICS)
from analytic.params import (ParameterError, Params, check_ignored, check_used, describe,
                             explicit_overrides, resolve)
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, IDENTIFICATION_SCENARIOS, check_overrides
from analytic.trajectory import csv_stride

from .budget import (BASE_BYTES as _BASE_BYTES, DEFAULT_MAX_MEMORY_GB, DEFAULT_MAX_STEPS, STEPS_PER_S,
                     add_limit_args as _limit_args, add_memory_arg, check_info, check_memory, check_params_file,
                     check_recover,
                     check_steps as _check_steps)
from .computable import probe_analytic, probe_mujoco
from .errors import regular_input
from .errors import CheckFailed, DiffbotError, Interrupted, UsageError
from .outdir import OutputDir, json_safe, signals_raise, write_atomic


__all__ = ["run_one", "DEFAULT_MAX_MEMORY_GB", "DEFAULT_MAX_STEPS", "STEPS_PER_S", "version_text", "cmd_params",
           "cmd_steady_state", "cmd_simulate", "cmd_compare", "cmd_info", "cmd_recover", "cmd_sweep", "cmd_reproduce",
           "cmd_run_all", "build_parser", "main", "VIDEO_LENGTH", "video_seconds"]


log = logging.getLogger("diffbot_mj")

#: MuJoCo runs per step of the run itself: compare and --converge rerun the convergence variants (dt/2
#: counts twice, the halved contact time constant and the other cone once each) after the run
_CONVERGE_RUNS = 1 + 2 + 1 + 1

#: measured peak memory per recorded sample [bytes] (fig9, dt 1e-3 vs 1e-4, /usr/bin/time):
#: compare (MuJoCo row + both analytic references + CSV) 1.05 kB; an analytic simulate 0.7 kB
_BYTES_PER_SAMPLE = {"mujoco": 1100, "analytic": 800}
_CSV_BYTES_PER_SAMPLE = 18 * 24


# ---------------------------------------------------------------------------- shared options


def _params_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE.toml",
                   help="parameter overrides from a TOML file (top-level name = value, or one [params] table)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (SI units), repeatable; see 'diffbot params'")


def _out_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--out", required=required, metavar="DIR",
                   help="output directory, written as a whole when the run ends")
    p.add_argument("--overwrite", action="store_true", help="replace an --out that holds earlier results")


def _run_args(p: argparse.ArgumentParser, mujoco_only_note: str = "") -> None:
    p.add_argument("--dt", type=float, default=DEFAULT_DT,
                   help=f"output step (and MuJoCo timestep) [s] (default {DEFAULT_DT:g})")
    p.add_argument("--motor", default=None, choices=MOTORS,
                   help=f"MuJoCo motor model (default {DEFAULT_MOTOR}){mujoco_only_note}")
    p.add_argument("--integrator", default=None, choices=INTEGRATORS,
                   help=f"MuJoCo integrator (default {DEFAULT_INTEGRATOR}){mujoco_only_note}")
    p.add_argument("--physics", default=None, choices=PHYSICS,
                   help="MuJoCo world: paper (the paper's assumptions forced: mu 20, outrigger caster, rotors "
                        "without reaction; broken assumptions fail the run) or real (rotor bodies, mu 1, the stated "
                        f"contact law of the parameters k_wheel ... mu_caster; slip, lift-off, tipping are findings) (default paper){mujoco_only_note}")
    p.add_argument("--no-log", action="store_true", help="do not write DIR/run.mcap")
    _limit_args(p)


def _live_args(p: argparse.ArgumentParser) -> None:
    from .live import DEFAULT_HOST, DEFAULT_PORT      # no foxglove import: only LiveSink needs it

    p.add_argument("--live", nargs="?", type=int, const=DEFAULT_PORT, default=None, metavar="PORT",
                   help=f"also stream the run to Foxglove (Open connection, Foxglove WebSocket) on this port "
                        f"(default: off; --live alone: {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--live-host", default=None, metavar="ADDR",
                   help=f"--live: the address to listen on (default {DEFAULT_HOST}, this machine only; "
                        "0.0.0.0 lets any host that reaches this one watch the run)")
    p.add_argument("--speed", type=float, default=None, metavar="X",
                   help="--live: simulated time at X times real time, finite > 0 (default 1)")
    p.add_argument("--live-wait", nargs="?", type=float, const=math.inf, default=None, metavar="SECONDS",
                   help="--live: before the first sample, wait until a client subscribes (at most SECONDS > 0; "
                        "--live-wait alone: as long as it takes; Ctrl-C ends the wait and the run)")


def _start_live(args) -> tuple[contextlib.AbstractContextManager, tuple]:
    """(context that stops the live stream, the run log's sinks); the server listens from here on."""
    if args.live_host is not None and not args.live_host.strip():
        raise UsageError("--live-host is empty: give an address to listen on, e.g. 127.0.0.1 (the default), "
                         "or drop the option")
    given = [o for o, v in (("--live-host", args.live_host), ("--speed", args.speed),
                            ("--live-wait", args.live_wait)) if v is not None]
    if args.live is None:
        if given:
            raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to --live only "
                             "(add --live [PORT], or drop the option)")
        return contextlib.nullcontext(), ()
    from .live import DEFAULT_HOST, LiveSink, check_port, check_speed, check_wait

    speed = check_speed(1.0 if args.speed is None else args.speed)
    check_port(args.live)
    wait = check_wait(args.live_wait)
    if args.no_log:
        raise UsageError("--live streams the run's log: it cannot go with --no-log (drop one of them)")
    sink = LiveSink(args.live, host=args.live_host or DEFAULT_HOST, speed=speed, wait_s=wait)
    print(f"live: {sink.url} (Foxglove: Open connection, Foxglove WebSocket; {speed:g} times real time)",
          flush=True)
    return sink, (sink,)


def _csv_hz_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--csv-hz", type=float, default=None, metavar="HZ",
                   help="rows per simulated second of the CSVs: the sample rate 1/dt divided by a whole number "
                        "(--csv-hz 1000 at dt 1 ms: every sample); default: the MCAP plot rate, and for a "
                        "steady-state case dense during its transient, sparse once settled")


class _Version(argparse.Action):
    """--version: computed only when asked (no MuJoCo import for the other commands)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit(0)


def version_text() -> str:
    """``diffbot-mj X (mujoco Y)``: the installed distributions' versions (provenance.versions: MuJoCo's
    is mujoco-core's)."""
    from .provenance import versions

    v = versions(("diffbot-mj", "mujoco"), missing="not installed")
    return f"diffbot-mj {v['diffbot-mj']} (mujoco {v['mujoco']})"


def _explicit(args) -> dict[str, float]:
    return explicit_overrides(args.params, args.sets)


_T_S_WHY = f"the controller's sample period, used by the closed-loop scenarios only ({', '.join(sorted(CLOSED_LOOP_SCENARIOS))})"


def _check_open_loop_use(explicit, world: str) -> None:
    """An open-loop run ignores T_s (exit 2). (The contact law's parameters are all real-only: a run without the
    law is one without the robot of real parts, and ``check_used`` refuses them there first.)"""
    check_ignored(explicit, ("T_s",), world, _T_S_WHY)


def _physics(args) -> str:
    return getattr(args, "physics", None) or "paper"


def _resolve(args) -> Params:
    """The parameters: the physics variant's preset, then --params, then --set."""
    from analytic.limits import base_params

    return resolve(args.params, args.sets, base=base_params(_physics(args)))


def _check_dt(dt: float, t_end: float, option: str = "--dt") -> int:
    """The number of steps of a run of ``t_end`` at ``dt`` (exit 2 for a dt that does not fit)."""
    if not (isinstance(dt, float) and math.isfinite(dt) and dt > 0):
        raise UsageError(f"{option} = {dt!r}: must be a finite number of seconds > 0 (e.g. {option} 0.001)")
    if dt > t_end:
        raise UsageError(f"{option} = {dt!r} s is longer than the run (t_end = {t_end:g} s); allowed: 0 < {option} "
                         f"<= {t_end:g}")
    n = round(t_end / dt)
    if abs(n * dt - t_end) > 1e-9 * max(dt, t_end):
        lo, hi = t_end / math.ceil(t_end / dt), t_end / max(1, math.floor(t_end / dt))
        raise UsageError(f"{option} = {dt!r} s: the run's {t_end:g} s is not a whole number of steps; "
                         f"nearest valid values: {lo:.6g} s or {hi:.6g} s")
    return int(n)


def _check_memory(n_samples: int, kind: str, max_gb: float, what: str) -> None:
    """A run's memory: its recorded samples (and the references beside them) over the interpreter's own."""
    check_memory(_BASE_BYTES + n_samples * _BYTES_PER_SAMPLE[kind], max_gb, what,
                 f"{n_samples} samples x {_BYTES_PER_SAMPLE[kind] / 1e3:.1f} kB, plus {_BASE_BYTES / 1e9:.1f} GB; "
                 f"CSV about {n_samples * _CSV_BYTES_PER_SAMPLE / 1e9:.2f} GB", "use a larger --dt")


def _drake_options(args) -> None:
    """``--model drake``: the extra is installed (else exit 2 with the install command); no MuJoCo-only option."""
    given = [o for o, v in (("--motor", args.motor), ("--integrator", args.integrator)) if v is not None]
    if given:
        raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to --model mujoco only; "
                         "--model drake runs the paper's motors as its own Drake system and steps with SAP "
                         "(drop the option)")
    from diffbot_mj.drake_sim import DrakeMissing, require_drake

    try:
        require_drake()
    except DrakeMissing as e:
        raise UsageError(f"--model drake: {e}") from None


def _mujoco_options(args, model: str) -> tuple[str, str]:
    """(motor, integrator); refused when given for a model they do not apply to."""
    if model == "drake":
        _drake_options(args)
        return DEFAULT_MOTOR, DEFAULT_INTEGRATOR
    if model != "mujoco":
        given = [o for o, v in (("--motor", args.motor), ("--integrator", args.integrator),
                                ("--physics", getattr(args, "physics", None))) if v is not None]
        if given:
            raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to --model mujoco only; --model {model} is analytic "
                             "(drop the option, or use --model mujoco)")
    return args.motor or DEFAULT_MOTOR, args.integrator or DEFAULT_INTEGRATOR


def _preflight_numbers(args, sc, params: Params) -> None:
    """The parameters checked against the range of a double before anything runs: the analytic steady
    state at full duty and the motor's electrical time constant must be finite numbers (exit 2 naming the
    parameters the user set), else the run would end in an overflow blamed on something else."""
    p = sc.params(params)
    given = _explicit(args)
    named = ", ".join(f"{k} = {v!r}" for k, v in given.items()) or "the defaults"
    tau = p.L / (p.R + 2 * p.R_z)
    if not (math.isfinite(p.R + 2 * p.R_z) and tau > 0 and math.isfinite(tau)):
        raise UsageError(f"R = {p.R!r}, R_z = {p.R_z!r}, L = {p.L!r}: the motor's electrical time constant "
                         f"L / (R + 2 R_z) = {tau!r} s is not a positive finite number; the parameters set "
                         f"({named}) leave the range of numbers (see 'diffbot params')")
    try:
        ss = analytic.steady_state(p, 1.0, 1.0)
    except Exception as e:  # noqa: BLE001 - the model cannot even be solved: the parameters are the cause
        raise UsageError(f"the analytic model's steady state at full duty cannot be computed with {named}: {e}") \
            from None
    bad = {k: v for k, v in ss.items() if not math.isfinite(v)}
    if bad:
        raise UsageError(f"with {named} the analytic model's steady state at full duty is not finite ("
                         + ", ".join(f"{k} = {v!r}" for k, v in bad.items()) + "): the parameters leave the range "
                         "of numbers a run can hold (see 'diffbot params' for the defaults)")
    model = "rigid" if getattr(args, "model", "paper") == "rigid" else "paper"
    _check_computable(sc, params, _physics(args), probe_analytic((model,), args.dt, _inputs(sc)),
                      f"the analytic {model} model at --dt {args.dt:g}")


def _case_scenario(case, params: Params, physics: str, dt: float):
    """A steady-state case's run (its length from the model's slowest time constant); parameters whose time
    constants cannot be computed are probed, and named (exit 2)."""
    from diffbot_mj.comparison import case_scenario

    try:
        return case_scenario(case, params)
    except (ArithmeticError, ValueError):
        from analytic.inputs import Constant
        from analytic.scenarios import Scenario

        sc = Scenario(f"case{case.name}", Constant(case.u_L), Constant(case.u_P), 1.0, l_L=case.l_L, l_P=case.l_P)
        _check_computable(sc, params, physics, probe_analytic(("paper",), dt, _inputs(sc)),
                          f"case {case.name}: the analytic paper model at --dt {dt:g}")

        def settles(p: Params) -> str | None:
            try:
                t = case_scenario(case, p).t_end
            except (ArithmeticError, ValueError) as e:
                return f"its run's length (until the slowest mode settles) cannot be computed ({type(e).__name__}: {e})"
            return None if math.isfinite(t) else f"its run's length is {t!r} s"

        _check_computable(sc, params, physics, settles, f"case {case.name}")
        raise


def _inputs(sc) -> tuple | None:
    """An open-loop experiment's inputs (u_L, u_P); None for a closed loop's (its controller sets them)."""
    return (sc.u_L, sc.u_P) if hasattr(sc, "u_L") else None


def _check_computable(sc, params: Params, physics: str, probe, what: str) -> None:
    """The parameters the user changed from the preset, probed where they run (diffbot_mj.computable)."""
    from analytic.limits import base_params

    from .computable import check_computable

    base = base_params(physics)
    changed = [f for f in Params.__dataclass_fields__ if getattr(params, f) != getattr(base, f)]
    check_computable(sc.params(params), sc.params(base), changed, probe, what)


def _preflight_mujoco(sc, params: Params, dt: float, integrator: str, motor: str, physics: str = "paper") -> None:
    """Compile the robot once before anything is written: a configuration MuJoCo or the
    plugin refuses (e.g. an inductance whose current loop is unstable at this dt) is bad
    input (exit 2), not a failed run."""
    import mujoco

    from diffbot_mj import build_model

    settings = f"--dt {dt:g}, --integrator {integrator}, --motor {motor}, --physics {physics}"
    import warnings

    if physics == "real":
        from .contact_law import law_range_violations

        outside = law_range_violations(sc.params(params))
        if outside:
            raise UsageError(f"the robot of real parts ({settings}): " + "; ".join(outside))

    with warnings.catch_warnings(record=True) as compiler_said:
        warnings.simplefilter("always")
        try:
            build_model(sc.params(params), dt=dt, integrator=integrator, motor=motor, physics=physics)
        except (ValueError, mujoco.FatalError) as e:
            msg = str(e).replace("Error: engine error: ", "")
        else:
            msg = None
    # a value the user set that the robot cannot be computed with is named, with the range that computes
    _check_computable(sc, params, physics, probe_mujoco(dt, integrator, motor, physics, _inputs(sc)),
                      f"the MuJoCo robot ({settings})")
    for w in compiler_said:
        log.warning("MuJoCo's compiler: %s", w.message)
    if msg is not None:
        raise UsageError(f"the MuJoCo robot cannot be built for these settings ({settings}): {msg}") from None


def _finite_check(tr, columns, what: str) -> None:
    """A named failure (exit 1) for non-finite values in the model's signals."""
    import numpy as np

    for c in columns:
        bad = ~np.isfinite(tr[c])
        if np.any(bad):
            k = int(np.argmax(bad))
            raise CheckFailed(f"{what}: {c} is not finite from t = {tr.t[k]:g} s on "
                              f"({int(bad.sum())} of {bad.size} samples); the result cannot be used")


def _route_mujoco_warnings() -> None:
    """MuJoCo's warnings to stderr (the diffbot_mj logger) for the whole command, not to MUJOCO_LOG.TXT.

    Each run does the same for itself (``diffbot_mj.runner.mujoco_warnings``); this
    covers what the command compiles and steps outside a run (the preflight build).
    """
    import mujoco

    from diffbot_mj.runner import log_mujoco_warning

    mujoco.set_mju_user_warning(log_mujoco_warning)


def _fmt_state(ss: dict[str, float]) -> str:
    from analytic.trajectory import UNITS

    return "\n".join(f"  {k:8s} {v: .7g} {UNITS.get(k, '')}" for k, v in ss.items())


@contextlib.contextmanager
def _stage(what: str):
    """A stage of a command: with -v, its start and its wall time on stderr."""
    import time

    t0 = time.perf_counter()
    log.debug("stage: %s ...", what)
    yield
    log.debug("stage: %s: %.2f s", what, time.perf_counter() - t0)


def _debug_checks(entries) -> None:
    """With -v, every check with its value and tolerance, the findings and the verdict (as on /log)."""
    for e in entries:
        log.debug("%s%s", e.message, "" if e.t_s is None or e.name == "events" else f" [t = {e.t_s:.6g} s]")


def _layout_hint(mcap: Path, final: Path) -> str:
    """Write the log's own layout beside it (built from its channels) and say how to open both."""
    from diffbot_mj.mcaplog.layout import write_layout_for_log

    lay = write_layout_for_log(mcap, writer=write_atomic)
    return f"open it in Foxglove with its layout {final / lay.name}"


# ---------------------------------------------------------------------------- commands


def cmd_params(args) -> int:
    p = _resolve(args)
    for row in describe():
        print(f"{row['name']:8s} = {getattr(p, row['name']):<10.6g} [{row['unit']}]  {row['doc']}  "
              f"({row['source']}; allowed {row['range']})")
    return 0


def cmd_steady_state(args) -> int:
    case = analytic.get_case(args.case)
    check_overrides(f"case {case.name}", case.fixed(), _explicit(args))
    check_used(_explicit(args), f"the analytic {args.model} model")
    _check_open_loop_use(_explicit(args), f"steady-state --case {case.name}")
    params = _resolve(args)

    def steady(q: Params) -> str | None:
        try:
            bad = [k for k, v in analytic.steady_state(q, case.u_L, case.u_P, model=args.model).items()
                   if not math.isfinite(v)]
        except (ArithmeticError, ValueError, RuntimeError, analytic.ModelError) as e:   # the rigid solver's
            return f"the {args.model} model's steady state cannot be computed ({type(e).__name__}: {e})"
        return f"the {args.model} model's steady state is not finite ({', '.join(bad)})" if bad else None

    # a value the steady state cannot be computed with is named, with the range that computes (exit 2)
    _check_computable(case, params, "paper", steady, f"steady-state --case {case.name}")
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
        print(_fmt_state(ss))
    if bad:
        raise CheckFailed("steady state: " + "; ".join(f"{k} {v}" for k, v in bad.items()))
    return 0


def cmd_simulate(args) -> int:
    from diffbot_mj import closedloop_cli

    if args.scenario in CLOSED_LOOP_SCENARIOS:
        return closedloop_cli.cmd_simulate(args, sys.modules[__name__])
    closedloop_cli.check_not_given(args, args.scenario)
    sc = analytic.get_scenario(args.scenario)
    check_overrides(f"scenario {sc.name}", sc.fixed(), _explicit(args))
    params = _resolve(args)
    motor, integrator = _mujoco_options(args, args.model)
    if args.model != "mujoco" or _physics(args) != "real":
        check_used(_explicit(args), f"--model {args.model}" if args.model != "mujoco" else "--physics paper")
    _check_open_loop_use(_explicit(args), f"simulate {sc.name} --model {args.model} --physics {_physics(args)}")
    n = _check_dt(args.dt, sc.t_end)
    _check_memory(n + 1, "mujoco" if args.model in ("mujoco", "drake") else "analytic", args.max_memory_gb,
                  f"simulate {sc.name} at dt = {args.dt:g} s")
    _check_steps(float(n) if args.model == "mujoco" else 0.0, args.max_steps,
                 f"simulate {sc.name} at dt = {args.dt:g} s")
    csv_stride(args.dt, args.csv_hz)         # a bad --csv-hz fails before anything runs
    physics = _physics(args)
    _preflight_numbers(args, sc, params)
    if args.model == "mujoco":
        _route_mujoco_warnings()
        with _stage("preflight (the model compiles and steps)"):
            _preflight_mujoco(sc, params, args.dt, integrator, motor, physics)
    live, sinks = _start_live(args)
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
            import diffbot_mj
            from diffbot_mj.runlog import streaming_log

            with _stage("analytic references for the log"):
                slog = None if args.no_log else log_stack.enter_context(
                    streaming_log(out / "run.mcap", sc, params, args.dt, integrator, motor, physics, sinks=sinks))
            with _stage(f"MuJoCo run of {sc.t_end:g} s" + ("" if slog is None else ", logged as it runs")):
                tr = diffbot_mj.simulate_scenario(sc, params, dt=args.dt, integrator=integrator, motor=motor,
                                                  on_chunk=None if slog is None else slog.on_chunk,
                                                  model_kwargs={"physics": physics})
            from diffbot_mj.checks import timed
            from diffbot_mj.comparison import judge_run
            from diffbot_mj.runlog import check_entries

            with _stage("checks"):
                checks, feas = judge_run(tr, sc.params(params), physics)
                failures, findings = timed(checks)
            od.manifest["feasibility"] = feas.as_dict()
            od.manifest["findings"] = [{"t_first": t, "finding": m} for t, m in findings]
            entries = check_entries(feas.as_dict()["findings"], [m for _, m in failures], [m for _, m in findings])
            _debug_checks(entries)
            if slog is not None:
                slog.outcome(entries, failed=bool(failures), status_reason=failures[0][1] if failures else None)
        elif args.model == "drake":
            from diffbot_mj.drake_sim import simulate_drake
            from diffbot_mj.checks import timed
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
                _finite_check(tr, ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "x_B", "y_B"),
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
        from diffbot_mj.run_all import csv_rows

        rows = csv_rows(tr, args.dt, args.csv_hz)
        tr.write_csv(out / "trajectory.csv", rows=rows)
        every = f", one row per {(rows[1] - rows[0]) * args.dt:g} s" if len(rows) > 1 else ""
        print(f"wrote {final / 'trajectory.csv'} ({len(rows)} rows, t = 0 .. {tr.t[-1]:g} s{every} of dt = "
              f"{args.dt:g} s, model {args.model}, scenario {sc.name})")
        if not args.no_log:
            print(f"wrote {final / 'run.mcap'} ({_layout_hint(out / 'run.mcap', final)})")
        if args.model in ("mujoco", "drake"):
            from analytic import COLUMNS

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


def _simulators(text: str) -> tuple[str, ...]:
    """``--simulators``: a comma list of mujoco (always, first) and drake."""
    from diffbot_mj.verdicts import SIMULATORS

    names = [t.strip() for t in str(text).split(",")]
    bad = [n for n in names if n not in SIMULATORS]
    if bad or not names:
        raise UsageError(f"--simulators {text!r}: unknown simulator(s) {bad}; allowed: a comma list of "
                         f"{', '.join(SIMULATORS)} (e.g. mujoco,drake)")
    if len(set(names)) != len(names):
        raise UsageError(f"--simulators {text!r}: a simulator is named twice; allowed: mujoco or mujoco,drake")
    if "mujoco" not in names:
        raise UsageError(f"--simulators {text!r}: compare always runs MuJoCo; allowed: mujoco or mujoco,drake")
    return tuple(names)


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
    from diffbot_mj import closedloop_cli

    if args.scenario in CLOSED_LOOP_SCENARIOS:
        return closedloop_cli.cmd_compare(args, sys.modules[__name__])
    closedloop_cli.check_not_given(args, args.scenario)
    tgt = _target(args.scenario)
    what = f"case {tgt.name}" if tgt.name in analytic.CASES else f"scenario {tgt.name}"
    check_overrides(what, tgt.fixed(), _explicit(args))
    params = _resolve(args)
    motor, integrator = _mujoco_options(args, "mujoco")
    physics = _physics(args)
    sims = _simulators(args.simulators)
    if "drake" in sims:
        from diffbot_mj.drake_sim import DrakeMissing, require_drake

        try:
            require_drake()
        except DrakeMissing as e:
            raise UsageError(f"--simulators {args.simulators}: {e}") from None
    if physics != "real":
        check_used(_explicit(args), "--physics paper")
    _check_open_loop_use(_explicit(args), f"compare {args.scenario} --physics {physics} --simulators "
                         f"{','.join(sims)}")
    from diffbot_mj.comparison import case_scenario
    from diffbot_mj.experiment import run_experiment
    from diffbot_mj.runlog import streaming_log

    _route_mujoco_warnings()
    sc = _case_scenario(tgt, params, physics, args.dt) if tgt.name in analytic.CASES else tgt
    n = _check_dt(args.dt, sc.t_end)
    _check_memory(n + 1, "mujoco", args.max_memory_gb, f"compare {args.scenario} at dt = {args.dt:g} s")
    _check_steps(float(n) * (1 + _CONVERGE_RUNS), args.max_steps, f"compare {args.scenario} at dt = {args.dt:g} s "
                 "(the run and its first event's convergence reruns)")
    csv_stride(args.dt, args.csv_hz)         # a bad --csv-hz fails before anything runs
    video_seconds(args)                      # and a bad --video length
    _preflight_numbers(args, sc, params)
    with _stage("preflight (the model compiles and steps)"):
        _preflight_mujoco(sc, params, args.dt, integrator, motor, physics)
    live, sinks = _start_live(args)
    with live, OutputDir(args.out, overwrite=args.overwrite) as od, contextlib.ExitStack() as log_stack:
        od.manifest.update(params=sc.params(params).as_dict(), target=args.scenario, dt=args.dt, motor=motor,
                           integrator=integrator, physics=physics,
                           seeds={"note": "deterministic: no random numbers are drawn"})
        drake = None
        if "drake" in sims:
            from diffbot_mj.verdicts import drake_run

            # first, so that the streamed log draws Drake's robot beside MuJoCo's as MuJoCo runs
            with _stage(f"Drake run of {sc.t_end:g} s"):
                drake = drake_run(sc, params, args.dt, physics)
        with _stage("analytic references" + ("" if args.no_log else ", the log opened")):
            slog = None if args.no_log else log_stack.enter_context(
                streaming_log(od.path / "run.mcap", sc, params, args.dt, integrator, motor, physics, sinks=sinks,
                              simulations=None if drake is None else {"drake": drake}))
        # the world of real parts runs the stated contact law in every simulator (docs/limits.md section 9)
        with _stage(f"MuJoCo run of {sc.t_end:g} s, its checks and events" + (", Drake beside it" if "drake" in sims
                                                                               else "")):
            res = run_experiment(args.scenario, params, dt=args.dt, integrator=integrator, motor=motor,
                                 physics=physics, simulators=sims,
                                 on_chunk=None if slog is None else slog.on_chunk,
                                 references=None if slog is None else slog.references, drake=drake)
        log.debug("timings: %s", ", ".join(f"{k} {v:.2f} s" for k, v in res.timings.items()))
        from diffbot_mj.run_all import write_compare_outputs

        case_p = tgt.params(params) if tgt.name in analytic.CASES else None
        write_compare_outputs(res, od.path, args.dt, args.csv_hz, case_p)
        videos = _compare_video(args, res, tgt, od.path, integrator, physics)
        from diffbot_mj.runlog import compare_entries

        entries = compare_entries(res)
        _debug_checks(entries)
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
              + ("" if args.no_log else f", {final / 'run.mcap'} ({_layout_hint(od.path / 'run.mcap', final)})"))
        if not res.ok:
            for f in res.failures:
                print(f"FAIL: {f}", file=sys.stderr)
            raise CheckFailed(f"compare {args.scenario}: {len(res.failures)} check(s) failed (listed above)")
    return 0


#: allowed lengths of ``compare --video SECONDS`` [s of video]
VIDEO_LENGTH = (1.0, 60.0)


def video_seconds(args) -> tuple[float, float] | None:
    """``--video [SECONDS]`` as the (min, max) video length [s] of render.video; None without ``--video``
    (exit 2 for a length that is not a number in :data:`VIDEO_LENGTH`)."""
    v = getattr(args, "video", None)
    if v is None:
        return None
    from diffbot_mj import render

    if v == "auto":
        return render.VIDEO_SECONDS
    try:
        x = float(v)
    except ValueError:
        x = math.nan
    if not VIDEO_LENGTH[0] <= x <= VIDEO_LENGTH[1]:
        raise UsageError(f"--video {v!r}: the video's length in seconds; allowed {VIDEO_LENGTH[0]:g} <= SECONDS <= "
                         f"{VIDEO_LENGTH[1]:g} (or no value: the run's length clamped to 10-20 s)")
    return (x, x)


def _compare_video(args, res, tgt, out: Path, integrator: str, physics: str) -> list[Path]:
    """``compare --video``: the chase video, its poster and the top-down still into ``out``; [] without it."""
    seconds = video_seconds(args)
    if seconds is None:
        return []
    from diffbot_mj import render

    figure = getattr(tgt, "figure", "") or getattr(tgt, "table", "")
    name = f"case{tgt.name}" if tgt.name in analytic.CASES else tgt.name
    with _stage("video (render and encode)"):
        r = render.render_experiment(render.compare_job(res, name, figure, out, args.dt, integrator, physics,
                                                        video_seconds=seconds))
    log.debug("video: %d frames in %.1f s", r.frames, r.seconds)
    return r.files + r.images


def cmd_info(args) -> int:
    from diffbot_mj.mcaplog.info import format_info, log_info
    from diffbot_mj.mcaplog.layout import LAYOUT_FILE, layout_for_log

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
    from diffbot_mj import sweep_engines as engines
    from diffbot_mj import sweep as sw
    from diffbot_mj.errors import CheckFailed, Interrupted, UsageError

    sc = CLOSED_LOOP_SCENARIOS.get(args.scenario) or analytic.get_scenario(args.scenario)
    fixed = {k: v for k, v in sc.fixed().items() if not any(g.partition("=")[0].strip() == k for g in args.grid)}
    # the scenario fixes its geometry: a --set of it would be replaced at every point (a gridded one is swept)
    check_overrides(f"scenario {sc.name}", fixed, _explicit(args))
    if _physics(args) != "real":
        check_used(set(_explicit(args)) | {g.partition("=")[0].strip() for g in args.grid}, "--physics paper")
    if args.scenario not in CLOSED_LOOP_SCENARIOS:
        _check_open_loop_use(set(_explicit(args)) | {g.partition("=")[0].strip() for g in args.grid},
                             f"sweep {args.scenario} --physics {_physics(args)} --simulators {args.simulators}")
    try:
        grid = sw.parse_grid(args.grid)
        spec = sw.make_spec(args.scenario, grid, _resolve(args), dt=args.dt, t_end=args.t_end,
                            integrator=args.integrator, physics=_physics(args), converge=args.converge,
                            simulators=_simulators(args.simulators))
        if "drake" in spec.simulators:
            from diffbot_mj.drake_sim import DrakeMissing, require_drake

            try:
                require_drake()
            except DrakeMissing as e:
                raise UsageError(f"--simulators {args.simulators}: {e}") from None
        if args.resume and args.overwrite:
            raise UsageError("--resume and --overwrite exclude each other: continue the sweep in --out, or replace it")
        _check_sweep_work(spec, args)
        engine = engines.make_engine(args.engine, threads=args.threads, address=args.address, workers=args.workers)
        oc = sw.run(spec, args.out, engine, resume=args.resume, overwrite=args.overwrite, chunk=args.chunk)
    except sw.SweepInterrupted as e:
        if e.kept is None:
            print(f"diffbot sweep: {e}; no point was kept", file=sys.stderr)
        else:
            print(f"diffbot sweep: {e}; the points done so far are in {e.kept / sw.CSV_NAME}: continue with "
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
    from diffbot_mj.sweep import SETTLE_S

    def count(n: int) -> str:
        return f"{n:,}" if n < 10**12 else f"{n:.3g}"

    what = f"sweep of {count(spec.n_points)} point(s) x {count(spec.n_steps)} steps (dt = {spec.dt:g} s)"
    per_point = (spec.n_steps + SETTLE_S / spec.dt) * (1 + (_CONVERGE_RUNS if spec.converge else 0))
    _check_steps(spec.n_points * per_point, args.max_steps, what, "use fewer grid values, a larger --dt or a "
                 "shorter --t-end")
    from diffbot_mj.sweep_engines import usable_cores

    workers = args.threads or args.workers or usable_cores()
    # each worker records its point's trajectory; the sweep keeps ~26 bytes a point (the summary) and a
    # chunk list (~100 bytes a chunk of >= 1 point)
    need = (_BASE_BYTES + workers * (spec.n_steps + 1) * _BYTES_PER_SAMPLE["mujoco"]
            + spec.n_points * (26 + 100))
    check_memory(need, args.max_memory_gb, what, f"{workers} worker(s) x {count(spec.n_steps + 1)} samples x "
                 f"{_BYTES_PER_SAMPLE['mujoco'] / 1e3:.1f} kB, plus {count(spec.n_points)} points x 126 bytes, plus "
                 f"{_BASE_BYTES / 1e9:.1f} GB", "use fewer points or a shorter --t-end")


def cmd_reproduce(args) -> int:
    from diffbot_mj.report import reproduction_markdown, write_reproduction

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
    _check_gl_environment()                   # before run_all's imports, which load the renderer
    from diffbot_mj.run_all import run_all

    _route_mujoco_warnings()
    params = _resolve(args)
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
    from diffbot_mj import closedloop_section as cls
    from diffbot_mj import holds
    from diffbot_mj.comparison import case_scenario
    from diffbot_mj.run_all import FAST_T_END, MAIN_JOB_SCENARIOS
    from diffbot_mj.verdicts import STIFFNESS_SCALES

    plan = []
    for c in sorted(analytic.CASES):
        if not only or c in only:
            plan.append((f"case {c}", 8.0 if fast else case_scenario(analytic.get_case(c), params).t_end,
                         1 + _CONVERGE_RUNS))
    for n in MAIN_JOB_SCENARIOS:
        if not only or n in only:
            plan.append((n, FAST_T_END[n] if fast else analytic.get_scenario(n).t_end, 1 + _CONVERGE_RUNS))
    if not only or "holds" in only:
        for n in ("fig9", "C"):
            plan.append((f"holds {n} (real)", 1.0 if fast else holds.REAL_T_END[n], 1))
        plan.append(("holds: convergence verdicts", 0.3 if fast else holds.VERDICT_T_END, 2 * (1 + _CONVERGE_RUNS)))
        plan.append(("holds: three-way verdicts", holds.THREE_WAY_T_END, 2 * (1 + _CONVERGE_RUNS + len(STIFFNESS_SCALES))))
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
    from diffbot_mj.run_all import MAIN_JOB_SCENARIOS

    only = args.only
    exps = [_case_scenario(analytic.get_case(c), params, "paper", DEFAULT_DT) for c in sorted(analytic.CASES)
            if not only or c in only]
    exps += [analytic.get_scenario(n) for n in MAIN_JOB_SCENARIOS if not only or n in only or "holds" in only]
    for sc in exps:
        what = f"run-all ({sc.name}): the analytic paper model at --dt {DEFAULT_DT:g}"
        _check_computable(sc, params, "paper", probe_analytic(("paper",), DEFAULT_DT, _inputs(sc)), what)
        _check_computable(sc, params, "paper", probe_mujoco(DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR, "paper",
                                                            _inputs(sc)), f"run-all ({sc.name}): the MuJoCo robot")


def _check_run_all_work(args, params: Params) -> None:
    """run-all's MuJoCo steps and memory, estimated from its plan before anything runs (exit 2 beyond the limits;
    with -v, the estimate)."""
    plan = _run_all_plan(params, args.fast, args.only)
    steps = sum(round(t / DEFAULT_DT) * k for _, t, k in plan)
    what = f"run-all{' --fast' if args.fast else ''}" + "".join(f" --only {o}" for o in args.only)
    log.debug("%s: %s", what, ", ".join(f"{w} {t:g} s x {k}" for w, t, k in plan))
    _check_steps(float(steps), args.max_steps, f"{what} ({len(plan)} run group(s) at dt = {DEFAULT_DT:g} s; the convergence reruns counted at full length, so an upper bound)",
                 "run fewer experiments (--only) or --fast")
    longest = max((t for _, t, _ in plan), default=0.0)
    n = round(longest / DEFAULT_DT) + 1
    # one run's samples are held at a time; the render worker is an interpreter of its own
    check_memory(2 * _BASE_BYTES + n * _BYTES_PER_SAMPLE["mujoco"], args.max_memory_gb, what,
                 f"the longest run's {n:,} samples x {_BYTES_PER_SAMPLE['mujoco'] / 1e3:.1f} kB, plus "
                 f"{_BASE_BYTES / 1e9:.1f} GB each for this process and its render worker",
                 "run fewer experiments (--only) or --fast")


# ---------------------------------------------------------------------------- parser


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option's default in its help, unless the help already says it; flags and required options have none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if ("default" in text or not action.option_strings or action.required or d is None or d is False
                or d is argparse.SUPPRESS or d == [] or isinstance(action, argparse._CountAction)):
            return text
        return f"{text} (default {d:g})" if isinstance(d, float) else f"{text} (default {d})"


class _Once(argparse._StoreAction):
    """A single-valued option given twice is refused (argparse would keep the last one silently)."""

    def __call__(self, parser, namespace, values, option_string=None):
        seen = namespace.__dict__.setdefault("_given_once", {})
        if self.dest in seen:
            parser.error(f"{option_string} is given twice ({seen[self.dest]!r} and {values!r}); give it once")
        seen[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


def _plain_help(ap: argparse.ArgumentParser) -> None:
    """The formatter on every (sub)parser; a subcommand without a description gets its one-line help;
    every single-valued option refuses to be given twice."""
    ap.formatter_class = _HelpFormatter
    for a in ap._actions:
        if type(a) is argparse._StoreAction and a.option_strings:
            a.__class__ = _Once
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            for name, sp in a.choices.items():
                if not sp.description:
                    sp.description = helps.get(name)
                _plain_help(sp)


def _setup_logging(verbose: int, quiet: bool) -> None:
    """Diagnostics (progress, notes, warnings) on stderr through ``logging``; results stay on stdout."""
    level = logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("diffbot: %(message)s"))
    for name in ("diffbot_mj", "analytic"):
        lg = logging.getLogger(name)
        lg.handlers[:] = [handler]
        lg.setLevel(level)
        lg.propagate = False


def _cmd_identify(args) -> int:
    # imported when the command runs: its scipy.stats and scipy.signal cost every other command 0.5 s of CPU
    from diffbot_mj.identify import cmd_identify

    return cmd_identify(args)


def build_parser() -> argparse.ArgumentParser:
    from diffbot_mj import closedloop_cli

    ap = argparse.ArgumentParser(prog="diffbot", description=__doc__.splitlines()[0].replace("``", ""),
                                 epilog="exit codes: 0 ran and passed, 1 a check failed (named), "
                                        "2 bad input or environment (named), 128+N ended by signal N")
    ap.add_argument("--version", action=_Version, help="print the diffbot-mj and MuJoCo versions and exit")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    talk = ap.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="count", default=0,
                      help="more diagnostics on stderr (debug messages); results stay on stdout")
    talk.add_argument("-q", "--quiet", action="store_true",
                      help="only warnings and errors on stderr; results stay on stdout")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    p = sub.add_parser("params", help="list the parameters (SI), their source and allowed range")
    _params_args(p)
    p.set_defaults(fn=cmd_params)

    p = sub.add_parser("steady-state", help="the 8 steady-state values of a case of Tables III-VI")
    p.add_argument("--case", required=True, choices=sorted(analytic.CASES), help="the case (Tables III-VI)")
    p.add_argument("--model", default="paper", choices=("paper", "rigid"), help="analytic model")
    p.add_argument("--json", action="store_true", help="JSON with keys i_L i_P omega_L omega_P M_L M_P v_B omega_B")
    _params_args(p)
    p.set_defaults(fn=cmd_steady_state)

    p = sub.add_parser("simulate", help="run a scenario, write DIR/trajectory.csv and DIR/run.mcap")
    p.add_argument("--scenario", required=True,
                   choices=sorted(analytic.SCENARIOS) + sorted(IDENTIFICATION_SCENARIOS) + sorted(CLOSED_LOOP_SCENARIOS),
                   help="the experiment (Figs. 8-11), prbs (an input for 'diffbot identify', chosen by its Fisher "
                        "information), or a closed-loop one (the controller designed on (16)-(18))")
    p.add_argument("--model", default="paper", choices=ANALYTIC_MODELS + ("mujoco", "drake"),
                   help="which model runs: an analytic one, the MuJoCo robot, or the same robot in Drake "
                        "(optional extra diffbot-mj[drake])")
    _out_args(p)
    _run_args(p, "; --model mujoco only")
    _live_args(p)
    _csv_hz_arg(p)
    _params_args(p)
    closedloop_cli.add_arguments(p)
    p.set_defaults(fn=cmd_simulate)

    p = sub.add_parser("compare", help="MuJoCo against both analytic models; DIR/metrics.json")
    p.add_argument("--scenario", required=True,
                   choices=sorted(analytic.SCENARIOS) + sorted(analytic.CASES) + sorted(CLOSED_LOOP_SCENARIOS),
                   help="a scenario, a steady-state case A-D, or a closed-loop scenario")
    p.add_argument("--simulators", default="mujoco", metavar="LIST",
                   help="mujoco, or mujoco,drake: also run the same robot in Drake (optional extra "
                        "diffbot-mj[drake]) against the rigid model and, on --physics real, give the first event "
                        "a verdict from both simulators and the prediction (default mujoco)")
    _out_args(p)
    _run_args(p)
    _live_args(p)
    _csv_hz_arg(p)
    p.add_argument("--video", nargs="?", const="auto", default=None, metavar="SECONDS",
                   help="also write DIR/NAME_chase.mp4 (960x544 at 30 fps: a camera following the MuJoCo robot, "
                        "the analytic models or the closed loop's reference as outlined ghosts, an overview of the "
                        "path), its last frame NAME_chase.png and, open loop, a top-down still NAME_topdown.png; "
                        f"SECONDS: its length, {VIDEO_LENGTH[0]:g}-{VIDEO_LENGTH[1]:g} (default: the run's length "
                        "clamped to 10-20 s)")
    _params_args(p)
    closedloop_cli.add_arguments(p)
    p.set_defaults(fn=cmd_compare)

    p = sub.add_parser("recover", help="restore every complete chunk of a cut MCAP log into a valid file")
    p.add_argument("src", help="the cut .mcap file")
    p.add_argument("dst", help="the file to write")
    add_memory_arg(p)
    p.set_defaults(fn=cmd_recover)

    p = sub.add_parser("info", help="what a run log holds: channels, message counts, time range, parameters, "
                                    "how it ended, how to open it")
    p.add_argument("file", metavar="FILE.mcap", help="a run's MCAP log")
    p.add_argument("--layout", default=None, metavar="PATH.json",
                   help="also write the Foxglove layout built from this log's channels to PATH.json")
    add_memory_arg(p)
    p.set_defaults(fn=cmd_info)

    p = sub.add_parser("sweep", help="rollouts of a scenario over a parameter grid (native plugin; threads or Ray)")
    p.add_argument("--scenario", required=True, choices=sorted(analytic.SCENARIOS) + sorted(CLOSED_LOOP_SCENARIOS),
                   help="the experiment (a closed-loop one: where the controller designed on the paper's model "
                        "stops working, e.g. --grid T_s=0.01,0.05 or mu=0.3,1)")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...", required=True,
                   help="a parameter and its values, repeatable (the grid is their product); u_L and u_P "
                        "replace the scenario's input by a constant duty in -1..1")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory: sweep.csv, sweep.md, sweep.png, validity.png/svg")
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help="timestep [s], > 0")
    p.add_argument("--t-end", type=float, default=None, help="rollout length [s], a whole multiple of --dt "
                   "(default: the scenario's)")
    p.add_argument("--integrator", default=DEFAULT_INTEGRATOR, choices=INTEGRATORS, help="MuJoCo integrator")
    p.add_argument("--physics", default=None, choices=PHYSICS,
                   help="MuJoCo world and base parameters: paper (the paper's assumptions forced) or real (rotor "
                        "bodies, mu 1, the stated contact law) (default paper); every point gets the predicted and the "
                        "emergent verdict (valid, slip, lift_off, tip)")
    p.add_argument("--simulators", default="mujoco", metavar="LIST",
                   help="mujoco, or mujoco,drake: also Drake's first event at every point (columns emergent_drake, "
                        "first_event_t_drake; with --converge on --physics real the three-way verdict) (default mujoco)")
    p.add_argument("--converge", action="store_true",
                   help="also time MuJoCo's first event at every ok point with one at dt, dt/2, ... until it moves "
                        "less than max(5 ms, 2 %%) (at most 3 halvings of the event's window); fills the converged "
                        "column (true/false)")
    p.add_argument("--engine", default="threads", choices=("threads", "ray"),
                   help="threads: this process, this machine's cores; ray: a local Ray instance or --address")
    p.add_argument("--threads", type=int, default=None, help="--engine threads: pool size (default: cores)")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="--engine ray: an existing cluster (default: a local instance on 127.0.0.1)")
    p.add_argument("--workers", type=int, default=None, help="--engine ray: CPUs (default: cores / the cluster's)")
    p.add_argument("--chunk", type=int, default=None, help="points per chunk (default: auto, at most 64)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out (same grid and parameters)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier sweep in --out")
    _limit_args(p)
    _params_args(p)
    p.set_defaults(fn=cmd_sweep)

    p = sub.add_parser("reproduce", help="regenerate the paper-reproduction document")
    p.add_argument("--out", default=None, metavar="FILE.md",
                   help="the Markdown file to write (default: printed; the repository keeps it as "
                        "docs/paper-reproduction.md)")
    p.set_defaults(fn=cmd_reproduce)

    p = sub.add_parser("run-all", help="the main job: every paper experiment, plots and a report")
    _out_args(p)
    p.add_argument("--fast", action="store_true", help="short runs, for tests")
    p.add_argument("--only", action="append", default=[], metavar="EXP",
                   choices=sorted(analytic.CASES) + sorted(analytic.SCENARIOS) + ["holds", "closed-loop"],
                   help="run only this experiment (a case A-D, a scenario, 'holds': the section where the "
                        "paper's model holds, or 'closed-loop': the designed controller's section), repeatable; "
                        "default: all")
    _csv_hz_arg(p)
    p.add_argument("--reference-csv", action="store_true",
                   help="also write each scenario's trajectory_rigid.csv and trajectory_paper.csv (the analytic "
                        "models on trajectory.csv's rows, 14 digits); default: only in run.mcap (/rigid/state, "
                        "/paper/state) at the same rate, as float32 (7 digits)")
    _limit_args(p)
    _params_args(p)
    p.set_defaults(fn=cmd_run_all)

    from diffbot_mj.identify_cli import add_parser as add_identify_parser

    add_identify_parser(sub).set_defaults(fn=_cmd_identify)
    _plain_help(ap)
    return ap


def _error_line(cmd: str, msg: str) -> None:
    print(f"diffbot {cmd}: error: {msg}", file=sys.stderr)


class _Stdout:
    """stdout for one command: a closed pipe (``diffbot params | head``) or a full device does not end the run.

    Results are committed before they are reported, so a failing write to stdout is remembered and
    reported once the command is done (a closed pipe is the reader's choice, not an error); an
    unencodable character prints escaped.
    """

    def __init__(self, stream):
        self._stream = stream
        self.error: OSError | None = None
        self.closed_pipe = False

    def write(self, text: str) -> int:
        if self.closed_pipe or self.error is not None:
            return len(text)
        try:
            return self._stream.write(text)
        except UnicodeEncodeError:
            enc = getattr(self._stream, "encoding", None) or "ascii"
            return self._stream.write(text.encode(enc, "backslashreplace").decode(enc))
        except BrokenPipeError:
            self.closed_pipe = True
        except OSError as e:
            self.error = e
        return len(text)

    def flush(self) -> None:
        if self.closed_pipe or self.error is not None:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            self.closed_pipe = True
        except OSError as e:
            self.error = e

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _escape_stderr() -> None:
    """Unencodable characters on stderr print escaped (a message must never fail on the path it names)."""
    for s in (sys.stderr,):
        try:
            s.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):
            pass


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit code (see the module doc)."""
    from .outdir import command_line

    argv = list(sys.argv[1:] if argv is None else argv)
    _escape_stderr()
    real_stdout = sys.stdout
    out = _Stdout(real_stdout)
    sys.stdout = out
    try:
        with command_line(["diffbot", *argv]):
            rc = _main(argv)
    finally:
        sys.stdout = real_stdout
    if out.closed_pipe and real_stdout is sys.__stdout__:
        # the reader went away: nothing more can reach it, and Python's own flush at exit must not complain
        import os

        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, real_stdout.fileno())
        except (OSError, ValueError):
            pass
    if out.error is not None:
        _error_line(argv[0] if argv and not argv[0].startswith("-") else "",
                    f"could not write to stdout ({out.error.strerror or out.error})"
                    + ("; the results were written to --out before" if any(a == "--out" or a.startswith("--out=")
                                                                            for a in argv) else ""))
        return rc or 2
    return rc


def _main(argv: list[str]) -> int:
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:                     # argparse: --help (0) or a usage error (2), already printed
        return int(e.code or 0)
    cmd = args.cmd
    _setup_logging(args.verbose, args.quiet)
    if not args.debug:
        # numpy's overflow warnings are not for the user: a non-finite result is a named failure
        import warnings

        warnings.simplefilter("ignore", RuntimeWarning)
    try:
        with signals_raise():
            # every command that reads --params: its parse estimated before anything reads it
            check_params_file(getattr(args, "params", None), getattr(args, "max_memory_gb", DEFAULT_MAX_MEMORY_GB))
            return int(args.fn(args) or 0)
    except (Interrupted, KeyboardInterrupt) as e:
        code = e.exit_code if isinstance(e, Interrupted) else 130
        print(f"diffbot {cmd}: {e if isinstance(e, Interrupted) else 'interrupted by SIGINT'}", file=sys.stderr)
        return code
    except BaseException as e:                  # noqa: BLE001 - every error gets a named exit code
        from .errors import interrupt_in

        sig = interrupt_in(e)
        if sig is not None:                     # a signal during a lazy import surfaces as an ImportError
            print(f"diffbot {cmd}: {sig}", file=sys.stderr)
            return sig.exit_code
        if args.debug:
            raise
        return _report(cmd, e)


def _address_limit() -> str:
    """``; the address-space limit ...`` when one is set (ulimit -v), else empty."""
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return ""
    return f"; the address-space limit (ulimit -v) is {soft / 1e6:.0f} MB: raise it, or run a smaller job"


def _report(cmd: str, e: BaseException) -> int:
    from analytic import SolverError

    if isinstance(e, SystemExit):
        return int(e.code or 0) if isinstance(e.code, int) or e.code is None else 1
    if isinstance(e, CheckFailed):
        _error_line(cmd, f"check failed: {e}")
        return e.exit_code
    if isinstance(e, SolverError):
        _error_line(cmd, f"check failed: {e}")
        return 1
    if isinstance(e, (DiffbotError, ParameterError, analytic.inputs.InputError, analytic.ModelError, ValueError,
                      KeyError)):
        msg = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
        _error_line(cmd, msg)
        return 2
    if isinstance(e, MemoryError):
        _error_line(cmd, "out of memory; use a larger --dt or a shorter run" + _address_limit())
        return 2
    if isinstance(e, SystemError) and _address_limit():
        # a C extension whose allocation failed under the limit returns an error without saying so
        _error_line(cmd, f"a library failed ({e}), most likely for memory{_address_limit()}")
        return 2
    if isinstance(e, OSError):
        where = f"{e.filename}: " if e.filename else ""
        _error_line(cmd, f"{where}{e.strerror or e}")
        return 2
    _error_line(cmd, f"internal error: {type(e).__name__}: {e} (a bug: please report it; --debug shows where)")
    return 1


def run_one(name: str, argv: list[str] | None = None) -> int:
    """Command-line entry of one experiment (``comparisons/<experiment>.py``): a scenario
    (fig8, fig9, fig10) or a steady-state case (A-D), exactly as run-all runs it.

    The same command as ``diffbot run-all --only NAME`` (its options, exit codes and
    output transaction).
    """
    return main(["run-all", "--only", name] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
