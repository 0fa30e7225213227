"""What the ``diffbot`` commands share beyond their options (:mod:`diffbot_mj.cli._options`): the parameters
they resolve, the checks made before anything runs or is written (dt, memory, the simulators, the analytic
models and the MuJoCo robot probed with the user's values). Every refusal is a :class:`~diffbot_mj.errors.UsageError` (exit 2)
naming the option, its value and what is allowed."""

from __future__ import annotations

import contextlib
import logging
import math
from pathlib import Path

import numpy as np

import analytic
from analytic.conventions import DEFAULT_INTEGRATOR, DEFAULT_MOTOR
from analytic.overrides import check_ignored, resolve
from analytic.params import Params
from analytic.inputs import Constant
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, Scenario
from analytic.limits import base_params
from analytic.trajectory import UNITS

from ..budget import BASE_BYTES, check_memory
from ..computable import probe_analytic, probe_mujoco, check_computable
from ..errors import CheckFailed, UsageError
from ..outdir import write_atomic
from ._options import explicit

__all__ = ["CONVERGE_RUNS", "BYTES_PER_SAMPLE", "check_open_loop_use", "physics_of", "resolve_params", "check_dt",
           "check_run_memory", "drake_options", "mujoco_options", "preflight_numbers", "case_scenario_of",
           "inputs_of", "check_changed_computable", "preflight_mujoco", "finite_check", "route_mujoco_warnings",
           "fmt_state", "stage", "debug_checks", "layout_hint"]

log = logging.getLogger("diffbot_mj")


#: MuJoCo runs per step of the run itself: compare and --converge rerun the convergence variants (dt/2
#: counts twice, the halved contact time constant and the other cone once each) after the run
CONVERGE_RUNS = 1 + 2 + 1 + 1

#: measured peak memory per recorded sample [bytes] (fig9, dt 1e-3 vs 1e-4, /usr/bin/time):
#: compare (MuJoCo row + both analytic references + CSV) 1.05 kB; an analytic simulate 0.7 kB
BYTES_PER_SAMPLE = {"mujoco": 1100, "analytic": 800}
_CSV_BYTES_PER_SAMPLE = 18 * 24


# ---------------------------------------------------------------------------- shared options


_T_S_WHY = f"the controller's sample period, used by the closed-loop scenarios only ({', '.join(sorted(CLOSED_LOOP_SCENARIOS))})"


def check_open_loop_use(explicit, world: str) -> None:
    """An open-loop run ignores T_s (exit 2).

    (The contact law's parameters are all real-only: a run without the law is one without the robot of real
    parts, and ``check_used`` refuses them there first.)

    Args:
        explicit: the parameters the user set explicitly (name -> value), as from :func:`explicit`.
        world: the run's world, named in the refusal.

    Raises:
        UsageError: T_s was set for an open-loop run (exit 2).
    """
    check_ignored(explicit, ("T_s",), world, _T_S_WHY)


def physics_of(args) -> str:
    """The MuJoCo world a command's options ask for.

    Args:
        args: the parsed command line; one without a ``physics`` option, or without a value for it, is "paper".

    Returns:
        "paper" or "real".
    """
    return getattr(args, "physics", None) or "paper"


def resolve_params(args) -> Params:
    """The parameters: the physics variant's preset, then --params, then --set.

    Args:
        args: the parsed command line (``params``, ``sets`` and, where the command has it, ``physics``).

    Returns:
        The resolved parameters.
    """
    return resolve(args.params, args.sets, base=base_params(physics_of(args)))


def check_dt(dt: float, t_end: float, option: str = "--dt") -> int:
    """The number of steps of a run of ``t_end`` at ``dt`` (exit 2 for a dt that does not fit).

    Args:
        dt: the step [s]; a finite float > 0, at most ``t_end``, that divides ``t_end`` into a whole number of steps.
        t_end: the run's length [s].
        option: the option named in a refusal.

    Returns:
        The number of steps, ``round(t_end / dt)``.

    Raises:
        UsageError: a dt that is not a finite number > 0, is longer than the run, or does not give a whole number
            of steps (the refusal names the nearest valid values).
    """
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


def check_run_memory(n_samples: int, kind: str, max_gb: float, what: str) -> None:
    """A run's memory: its recorded samples (and the references beside them) over the interpreter's own.

    Args:
        n_samples: the samples the run records.
        kind: "mujoco" or "analytic", the key of :data:`BYTES_PER_SAMPLE`.
        max_gb: the memory limit [GB].
        what: the run, as named in a refusal.
    """
    check_memory(BASE_BYTES + n_samples * BYTES_PER_SAMPLE[kind], max_gb, what,
                 f"{n_samples} samples x {BYTES_PER_SAMPLE[kind] / 1e3:.1f} kB, plus {BASE_BYTES / 1e9:.1f} GB; "
                 f"CSV about {n_samples * _CSV_BYTES_PER_SAMPLE / 1e9:.2f} GB", "use a larger --dt")


def drake_options(args) -> None:
    """``--model drake``: the extra is installed (else exit 2 with the install command); no MuJoCo-only option.

    Args:
        args: the parsed command line (``motor``, ``integrator``).

    Raises:
        UsageError: ``--motor`` or ``--integrator`` was given, or the drake extra is not installed (exit 2).
    """
    given = [o for o, v in (("--motor", args.motor), ("--integrator", args.integrator)) if v is not None]
    if given:
        raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to --model mujoco only; "
                         "--model drake runs the paper's motors as its own Drake system and steps with SAP "
                         "(drop the option)")
    from diffbot_mj.drake import DrakeMissing, require_drake

    try:
        require_drake()
    except DrakeMissing as e:
        raise UsageError(f"--model drake: {e}") from None


def mujoco_options(args, model: str) -> tuple[str, str]:
    """(motor, integrator); refused when given for a model they do not apply to.

    Args:
        args: the parsed command line (``motor``, ``integrator`` and, where the command has it, ``physics``).
        model: the ``--model``: "mujoco", "drake" (checked by :func:`drake_options`, runs the defaults) or an
            analytic model.

    Returns:
        (motor, integrator): the options' values, or the defaults for those not given and for drake.

    Raises:
        UsageError: a MuJoCo-only option given for another model (exit 2).
    """
    if model == "drake":
        drake_options(args)
        return DEFAULT_MOTOR, DEFAULT_INTEGRATOR
    if model != "mujoco":
        given = [o for o, v in (("--motor", args.motor), ("--integrator", args.integrator),
                                ("--physics", getattr(args, "physics", None))) if v is not None]
        if given:
            raise UsageError(f"{' and '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to --model mujoco only; --model {model} is analytic "
                             "(drop the option, or use --model mujoco)")
    return args.motor or DEFAULT_MOTOR, args.integrator or DEFAULT_INTEGRATOR


def preflight_numbers(args, sc, params: Params) -> None:
    """The parameters checked against the range of a double before anything runs.

    The analytic steady state at full duty and the motor's electrical time constant must be finite numbers (exit 2
    naming the parameters the user set), else the run would end in an overflow blamed on something else.

    Args:
        args: the parsed command line (``params``, ``sets``, ``dt`` and, where the command has them, ``model`` and
            ``physics``).
        sc: the scenario to run; its ``params`` method gives the run's parameters.
        params: the resolved parameters.

    Raises:
        UsageError: the parameters leave the range of numbers a run can hold (exit 2).
    """
    p = sc.params(params)
    given = explicit(args)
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
    check_changed_computable(sc, params, physics_of(args), probe_analytic((model,), args.dt, inputs_of(sc)),
                      f"the analytic {model} model at --dt {args.dt:g}")


def case_scenario_of(case, params: Params, physics: str, dt: float):
    """A steady-state case's run (its length from the model's slowest time constant).

    Parameters whose time constants cannot be computed are probed, and named (exit 2).

    Args:
        case: the steady-state case (``name``, ``u_L``, ``u_P``, ``l_L``, ``l_P``).
        params: the resolved parameters.
        physics: the MuJoCo world, "paper" or "real" (the preset the changed parameters are found against).
        dt: the step the analytic model is probed at [s].

    Returns:
        The case's scenario.

    Raises:
        UsageError: a changed parameter the run cannot be computed with (exit 2).
        ArithmeticError, ValueError: re-raised when no changed parameter is found to blame.
    """
    from diffbot_mj.comparison import case_scenario

    try:
        return case_scenario(case, params)
    except (ArithmeticError, ValueError):
        sc = Scenario(f"case{case.name}", Constant(case.u_L), Constant(case.u_P), 1.0, l_L=case.l_L, l_P=case.l_P)
        check_changed_computable(sc, params, physics, probe_analytic(("paper",), dt, inputs_of(sc)),
                          f"case {case.name}: the analytic paper model at --dt {dt:g}")

        def settles(p: Params) -> str | None:
            try:
                t = case_scenario(case, p).t_end
            except (ArithmeticError, ValueError) as e:
                return f"its run's length (until the slowest mode settles) cannot be computed ({type(e).__name__}: {e})"
            return None if math.isfinite(t) else f"its run's length is {t!r} s"

        check_changed_computable(sc, params, physics, settles, f"case {case.name}")
        raise


def inputs_of(sc) -> tuple | None:
    """An open-loop experiment's inputs (u_L, u_P); None for a closed loop's (its controller sets them).

    Args:
        sc: the scenario.

    Returns:
        (u_L, u_P), or None for a closed-loop scenario.
    """
    return (sc.u_L, sc.u_P) if hasattr(sc, "u_L") else None


def check_changed_computable(sc, params: Params, physics: str, probe, what: str) -> None:
    """The parameters the user changed from the preset, probed where they run (diffbot_mj.computable).

    Args:
        sc: the scenario; its ``params`` method gives the run's parameters.
        params: the resolved parameters.
        physics: the MuJoCo world, "paper" or "real", whose preset the parameters are compared with.
        probe: the probe of :mod:`diffbot_mj.computable` that runs the parameters.
        what: the run, as named in a refusal.
    """
    base = base_params(physics)
    changed = [f for f in Params.__dataclass_fields__ if getattr(params, f) != getattr(base, f)]
    check_computable(sc.params(params), sc.params(base), changed, probe, what)


def preflight_mujoco(sc, params: Params, dt: float, integrator: str, motor: str, physics: str = "paper") -> None:
    """Compile the robot once before anything is written.

    A configuration MuJoCo or the plugin refuses (e.g. an inductance whose current loop is unstable at this dt) is
    bad input (exit 2), not a failed run.

    Args:
        sc: the scenario; its ``params`` method gives the run's parameters.
        params: the resolved parameters.
        dt: the MuJoCo timestep [s].
        integrator: the MuJoCo integrator.
        motor: the MuJoCo motor model.
        physics: the MuJoCo world, "paper" or "real" (whose contact law's ranges are checked first).

    Raises:
        UsageError: the robot cannot be built for these settings, or a value set is outside its law's range or
            cannot be computed (exit 2).
    """
    import mujoco

    from diffbot_mj import build_model

    settings = f"--dt {dt:g}, --integrator {integrator}, --motor {motor}, --physics {physics}"
    import warnings

    if physics == "real":
        from ..contact_law import law_range_violations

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
    check_changed_computable(sc, params, physics, probe_mujoco(dt, integrator, motor, physics, inputs_of(sc)),
                      f"the MuJoCo robot ({settings})")
    for w in compiler_said:
        log.warning("MuJoCo's compiler: %s", w.message)
    if msg is not None:
        raise UsageError(f"the MuJoCo robot cannot be built for these settings ({settings}): {msg}") from None


def finite_check(tr, columns, what: str) -> None:
    """A named failure (exit 1) for non-finite values in the model's signals.

    Args:
        tr: the trajectory; ``tr[c]`` is a signal's samples and ``tr.t`` their times [s].
        columns: the signals to check.
        what: the run, as named in the failure.

    Raises:
        CheckFailed: a signal is not finite, named with the time it stops being so (exit 1).
    """

    for c in columns:
        bad = ~np.isfinite(tr[c])
        if np.any(bad):
            k = int(np.argmax(bad))
            raise CheckFailed(f"{what}: {c} is not finite from t = {tr.t[k]:g} s on "
                              f"({int(bad.sum())} of {bad.size} samples); the result cannot be used")


def route_mujoco_warnings() -> None:
    """MuJoCo's warnings to stderr (the diffbot_mj logger) for the whole command, not to MUJOCO_LOG.TXT.

    Each run does the same for itself (``diffbot_mj.simulation.mujoco_warnings``); this
    covers what the command compiles and steps outside a run (the preflight build).
    """
    import mujoco

    from diffbot_mj.simulation import log_mujoco_warning

    mujoco.set_mju_user_warning(log_mujoco_warning)


def fmt_state(ss: dict[str, float]) -> str:
    """A steady state as indented lines, one ``name value unit`` per signal.

    Args:
        ss: signal name -> value [the signal's unit in ``analytic.trajectory.UNITS``].

    Returns:
        The lines, joined by newlines.
    """
    return "\n".join(f"  {k:8s} {v: .7g} {UNITS.get(k, '')}" for k, v in ss.items())


@contextlib.contextmanager
def stage(what: str):
    """A stage of a command: with -v, its start and its wall time on stderr.

    Args:
        what: the stage, as logged.

    Yields:
        Nothing; the stage's time is logged when the block ends without an error.
    """
    import time

    t0 = time.perf_counter()
    log.debug("stage: %s ...", what)
    yield
    log.debug("stage: %s: %.2f s", what, time.perf_counter() - t0)


def debug_checks(entries) -> None:
    """With -v, every check with its value and tolerance, the findings and the verdict (as on /log).

    Args:
        entries: the log's entries (``message``, ``name``, ``t_s``: the time it refers to [s], or None).
    """
    for e in entries:
        log.debug("%s%s", e.message, "" if e.t_s is None or e.name == "events" else f" [t = {e.t_s:.6g} s]")


def layout_hint(mcap: Path, final: Path) -> str:
    """Write the log's own layout beside it (built from its channels) and say how to open both.

    Args:
        mcap: the log written (its layout is written into the same directory).
        final: the directory the results end up in, named in the hint.

    Returns:
        The hint, naming the layout's final path.
    """
    from diffbot_mj.mcaplog import write_layout_for_log

    lay = write_layout_for_log(mcap, writer=write_atomic)
    return f"open it in Foxglove with its layout {final / lay.name}"


