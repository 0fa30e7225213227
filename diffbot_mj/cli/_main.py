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
import logging
import sys

import analytic
from analytic.conventions import ANALYTIC_MODELS, DEFAULT_DT, DEFAULT_INTEGRATOR, INTEGRATORS, PHYSICS
from analytic.params import ParameterError
from analytic.scenarios import CLOSED_LOOP_SCENARIOS, IDENTIFICATION_SCENARIOS
from analytic import SolverError

from ..budget import (DEFAULT_MAX_MEMORY_GB, DEFAULT_MAX_STEPS, STEPS_PER_S, add_limit_args, add_memory_arg,
                      check_params_file)
from ._commands import cmd_info, cmd_params, cmd_recover, cmd_reproduce, cmd_run_all, cmd_steady_state, cmd_sweep
from ._options import VIDEO_LENGTH, csv_hz_arg, live_args, out_args, params_args, run_args, video_seconds
from ._runs import cmd_compare, cmd_simulate
from ..errors import CheckFailed, DiffbotError, Interrupted, interrupt_in
from ..outdir import signals_raise, command_line
from ..provenance import versions
from . import _closedloop as closedloop_cli
from ..identify import add_parser as add_identify_parser

# the commands and the shared names are re-exported: ``diffbot_mj.cli`` is where a script finds them
__all__ = ["run_one", "DEFAULT_MAX_MEMORY_GB", "DEFAULT_MAX_STEPS", "STEPS_PER_S", "version_text", "cmd_params",
           "cmd_steady_state", "cmd_simulate", "cmd_compare", "cmd_info", "cmd_recover", "cmd_sweep", "cmd_reproduce",
           "cmd_run_all", "build_parser", "main", "VIDEO_LENGTH", "video_seconds"]


log = logging.getLogger("diffbot_mj")


class _Version(argparse.Action):
    """--version: computed only when asked (no MuJoCo import for the other commands)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit(0)


def version_text() -> str:
    """``diffbot-mj X (mujoco Y)``: the installed distributions' versions.

    (provenance.versions: MuJoCo's is mujoco-core's.)

    Returns:
        The line.
    """
    v = versions(("diffbot-mj", "mujoco"), missing="not installed")
    return f"diffbot-mj {v['diffbot-mj']} (mujoco {v['mujoco']})"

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
    """The ``diffbot`` argument parser: the global options and every subcommand with its options.

    Each subcommand's parser carries its handler as the ``fn`` default.

    Returns:
        The parser (``prog="diffbot"``).
    """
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
    params_args(p)
    p.set_defaults(fn=cmd_params)

    p = sub.add_parser("steady-state", help="the 8 steady-state values of a case of Tables III-VI")
    p.add_argument("--case", required=True, choices=sorted(analytic.CASES), help="the case (Tables III-VI)")
    p.add_argument("--model", default="paper", choices=("paper", "rigid"), help="analytic model")
    p.add_argument("--json", action="store_true", help="JSON with keys i_L i_P omega_L omega_P M_L M_P v_B omega_B")
    params_args(p)
    p.set_defaults(fn=cmd_steady_state)

    p = sub.add_parser("simulate", help="run a scenario, write DIR/trajectory.csv and DIR/run.mcap")
    p.add_argument("--scenario", required=True,
                   choices=sorted(analytic.SCENARIOS) + sorted(IDENTIFICATION_SCENARIOS) + sorted(CLOSED_LOOP_SCENARIOS),
                   help="the experiment (Figs. 8-11), prbs (an input for 'diffbot identify', chosen by its Fisher "
                        "information), or a closed-loop one (the controller designed on (16)-(18))")
    p.add_argument("--model", default="paper", choices=ANALYTIC_MODELS + ("mujoco", "drake"),
                   help="which model runs: an analytic one, the MuJoCo robot, or the same robot in Drake "
                        "(optional extra diffbot-mj[drake])")
    out_args(p)
    run_args(p, "; --model mujoco only")
    live_args(p)
    csv_hz_arg(p)
    params_args(p)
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
    out_args(p)
    run_args(p)
    live_args(p)
    csv_hz_arg(p)
    p.add_argument("--video", nargs="?", const="auto", default=None, metavar="SECONDS",
                   help="also write DIR/NAME_chase.mp4 (960x544 at 30 fps: a camera following the MuJoCo robot, "
                        "the analytic models or the closed loop's reference as outlined ghosts, an overview of the "
                        "path), its last frame NAME_chase.png and, open loop, a top-down still NAME_topdown.png; "
                        f"SECONDS: its length, {VIDEO_LENGTH[0]:g}-{VIDEO_LENGTH[1]:g} (default: the run's length "
                        "clamped to 10-20 s)")
    params_args(p)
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
    add_limit_args(p)
    params_args(p)
    p.set_defaults(fn=cmd_sweep)

    p = sub.add_parser("reproduce", help="regenerate the paper-reproduction document")
    p.add_argument("--out", default=None, metavar="FILE.md",
                   help="the Markdown file to write (default: printed; the repository keeps it as "
                        "docs/paper-reproduction.md)")
    p.set_defaults(fn=cmd_reproduce)

    p = sub.add_parser("run-all", help="the main job: every paper experiment, plots and a report")
    out_args(p)
    p.add_argument("--fast", action="store_true", help="short runs, for tests")
    p.add_argument("--only", action="append", default=[], metavar="EXP",
                   choices=sorted(analytic.CASES) + sorted(analytic.SCENARIOS) + ["holds", "closed-loop"],
                   help="run only this experiment (a case A-D, a scenario, 'holds': the section where the "
                        "paper's model holds, or 'closed-loop': the designed controller's section), repeatable; "
                        "default: all")
    csv_hz_arg(p)
    p.add_argument("--reference-csv", action="store_true",
                   help="also write each scenario's trajectory_rigid.csv and trajectory_paper.csv (the analytic "
                        "models on trajectory.csv's rows, 14 digits); default: only in run.mcap (/rigid/state, "
                        "/paper/state) at the same rate, as float32 (7 digits)")
    add_limit_args(p)
    params_args(p)
    p.set_defaults(fn=cmd_run_all)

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
    """Run one ``diffbot`` command and return its exit code (see the module doc).

    Every error becomes an exit code here, never a traceback for a user's mistake (``--debug`` shows one).
    A failing write to stdout (a full device) is reported once the command is done; a closed pipe is not an
    error.

    Args:
        argv: the command line without the program name; ``None`` reads ``sys.argv[1:]``.

    Returns:
        The exit code: 0 ran and every check passed, 1 a check failed (``CheckFailed``), 2 bad input, usage or
        environment (``UsageError``), 128 + N ended by signal N.
    """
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
    """Command-line entry of one experiment (``comparisons/<experiment>.py``), exactly as run-all runs it.

    The same command as ``diffbot run-all --only NAME`` (its options, exit codes and output transaction).

    Args:
        name: the experiment: a scenario (fig8, fig9, fig10) or a steady-state case (A-D).
        argv: the further options of ``run-all``; ``None`` reads ``sys.argv[1:]``.

    Returns:
        The exit code of :func:`main`.
    """
    return main(["run-all", "--only", name] + list(sys.argv[1:] if argv is None else argv))

