"""The options the ``diffbot`` commands share, and the values they parse to: the parameters (``--params``,
``--set``), the output folder, the run (scenario, dt, integrator, motor, physics), the live stream, the CSV rate,
``--simulators`` and ``--video``. A value no command can use is a :class:`~diffbot_mj.errors.UsageError`
(exit 2) naming the option, its value and what is allowed."""

from __future__ import annotations

import argparse
import contextlib
import math

from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR, INTEGRATORS, MOTORS, PHYSICS
from analytic.overrides import explicit_overrides

from ..budget import add_limit_args
from ..errors import UsageError

__all__ = ["params_args", "out_args", "run_args", "live_args", "start_live", "csv_hz_arg", "explicit",
           "simulators_of", "VIDEO_LENGTH", "video_seconds"]


def params_args(p: argparse.ArgumentParser) -> None:
    """Add the parameter options ``--params FILE.toml`` and ``--set NAME=VALUE`` (repeatable) to a command.

    Args:
        p: the command's parser, given the two options.
    """
    p.add_argument("--params", metavar="FILE.toml",
                   help="parameter overrides from a TOML file (top-level name = value, or one [params] table)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (SI units), repeatable; see 'diffbot params'")


def out_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    """Add ``--out DIR`` (written as a whole when the run ends) and ``--overwrite`` to a command.

    Args:
        p: the command's parser, given the two options.
        required: whether ``--out`` must be given.
    """
    p.add_argument("--out", required=required, metavar="DIR",
                   help="output directory, written as a whole when the run ends")
    p.add_argument("--overwrite", action="store_true", help="replace an --out that holds earlier results")


def run_args(p: argparse.ArgumentParser, mujoco_only_note: str = "") -> None:
    """Add a run's options: ``--dt``, ``--motor``, ``--integrator``, ``--physics``, ``--no-log`` and the limits.

    Args:
        p: the command's parser, given the options.
        mujoco_only_note: appended to the help of the MuJoCo-only options (``--motor``, ``--integrator``,
            ``--physics``); empty: nothing appended.
    """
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
    add_limit_args(p)


def live_args(p: argparse.ArgumentParser) -> None:
    """Add the live-stream options ``--live [PORT]``, ``--live-host``, ``--speed`` and ``--live-wait`` to a command.

    Args:
        p: the command's parser, given the options.
    """
    from ..live import DEFAULT_HOST, DEFAULT_PORT      # no foxglove import: only LiveSink needs it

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


def start_live(args) -> tuple[contextlib.AbstractContextManager, tuple]:
    """Start the live stream the options ask for; the server listens from here on.

    Args:
        args: the parsed command line (``live``, ``live_host``, ``speed``, ``live_wait``, ``no_log``).

    Returns:
        (context that stops the live stream, the run log's sinks): a null context and no sinks without ``--live``.

    Raises:
        UsageError: an empty ``--live-host``; ``--live-host``, ``--speed`` or ``--live-wait`` without ``--live``;
            ``--live`` with ``--no-log``; a port, speed or wait that is not allowed (exit 2).
    """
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
    from ..live import DEFAULT_HOST, LiveSink, check_port, check_speed, check_wait

    speed = check_speed(1.0 if args.speed is None else args.speed)
    check_port(args.live)
    wait = check_wait(args.live_wait)
    if args.no_log:
        raise UsageError("--live streams the run's log: it cannot go with --no-log (drop one of them)")
    sink = LiveSink(args.live, host=args.live_host or DEFAULT_HOST, speed=speed, wait_s=wait)
    print(f"live: {sink.url} (Foxglove: Open connection, Foxglove WebSocket; {speed:g} times real time)",
          flush=True)
    return sink, (sink,)


def csv_hz_arg(p: argparse.ArgumentParser) -> None:
    """Add ``--csv-hz HZ``, the rows per simulated second of the CSVs, to a command.

    Args:
        p: the command's parser, given the option.
    """
    p.add_argument("--csv-hz", type=float, default=None, metavar="HZ",
                   help="rows per simulated second of the CSVs: the sample rate 1/dt divided by a whole number "
                        "(--csv-hz 1000 at dt 1 ms: every sample); default: the MCAP plot rate, and for a "
                        "steady-state case dense during its transient, sparse once settled")


def explicit(args) -> dict[str, float]:
    """The parameter overrides the user gave explicitly, from ``--params`` and then ``--set``.

    Args:
        args: the parsed command line (``params``, ``sets``).

    Returns:
        Parameter name -> value given [SI units].
    """
    return explicit_overrides(args.params, args.sets)


def simulators_of(text: str) -> tuple[str, ...]:
    """``--simulators``: a comma list of mujoco (always, first) and drake.

    Args:
        text: the option's value.

    Returns:
        The simulators' names, in the order given.

    Raises:
        UsageError: an unknown simulator, one named twice, or a list without mujoco (exit 2).
    """
    from diffbot_mj.experiment import SIMULATORS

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


VIDEO_LENGTH = (1.0, 60.0)


def video_seconds(args) -> tuple[float, float] | None:
    """``--video [SECONDS]`` as the (min, max) video length [s] of render.video; None without ``--video``.

    Args:
        args: the parsed command line; its ``video`` is None (no ``--video``), "auto" (``render.VIDEO_SECONDS``)
            or the length in seconds.

    Returns:
        (min, max) length [s], or None without ``--video``.

    Raises:
        UsageError: a length that is not a number in :data:`VIDEO_LENGTH` (exit 2).
    """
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
