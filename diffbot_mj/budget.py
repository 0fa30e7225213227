"""Up-front estimates of a command's work and memory, refused beyond ``--max-steps`` and ``--max-memory-gb``.

One mechanism for every command: the command estimates what it will need from its input before anything
runs or is written (steps from the run's length and dt, memory from the samples it will hold or the size
of the file it will read), and :func:`check_steps` / :func:`check_memory` refuse beyond the limits with the
estimate and what to change (exit 2). The per-unit costs are measured (next to each constant: how).
"""

from __future__ import annotations

import argparse
import logging
import math
import os

from .errors import UsageError

__all__ = ["DEFAULT_MAX_MEMORY_GB", "DEFAULT_MAX_STEPS", "STEPS_PER_S", "BASE_BYTES", "add_limit_args",
           "add_memory_arg", "check_limit", "check_steps", "check_memory", "duration", "input_bytes", "check_params_file", "check_recover",
           "check_info"]

log = logging.getLogger("diffbot_mj")

DEFAULT_MAX_MEMORY_GB = 4.0
#: a recorded MuJoCo run goes at about 12,500 steps/s on this 2-core machine (README "Speed": fig9's 20,000
#: steps in 1.6 s); the default --max-steps is an hour of that
STEPS_PER_S = 12_500
DEFAULT_MAX_STEPS = float(3600 * STEPS_PER_S)
#: the interpreter with numpy, scipy, mujoco, matplotlib loaded [bytes]
BASE_BYTES = 0.3e9


def add_memory_arg(p: argparse.ArgumentParser) -> None:
    """``--max-memory-gb`` (every command that estimates its memory).

    Args:
        p: the command's argument parser, to which the option is added.
    """
    p.add_argument("--max-memory-gb", type=float, default=DEFAULT_MAX_MEMORY_GB,
                   help=f"refuse a run estimated to need more memory (default {DEFAULT_MAX_MEMORY_GB:g})")


def add_limit_args(p: argparse.ArgumentParser) -> None:
    """``--max-memory-gb`` and ``--max-steps`` (the commands that run MuJoCo).

    Args:
        p: the command's argument parser, to which the options are added.
    """
    add_memory_arg(p)
    p.add_argument("--max-steps", type=float, default=DEFAULT_MAX_STEPS, metavar="N",
                   help=f"refuse a run estimated to take more MuJoCo steps (default {DEFAULT_MAX_STEPS:g}: about "
                        f"an hour at the {STEPS_PER_S:,} recorded steps/s of this 2-core machine)")


def check_limit(value, option: str, what: str = "number") -> float:
    """A limit option's value: a finite number > 0 (exit 2 naming the option otherwise).

    Args:
        value: the option's value (an int is taken as a float; a bool is refused).
        option: the option's name, for the message, e.g. ``--max-steps``.
        what: what the value counts, for the message.

    Returns:
        The value as a float.

    Raises:
        UsageError: not a finite number > 0.
    """
    if isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not (isinstance(value, float) and math.isfinite(value) and value > 0):
        raise UsageError(f"{option} = {value!r}: must be a finite {what} > 0")
    return value


def duration(s: float) -> str:
    """``s`` seconds in the largest unit that is at least one.

    Args:
        s: a duration [s].

    Returns:
        E.g. ``"1.5 hours"`` (3 significant digits); seconds below a minute.
    """
    for unit, n in (("years", 3.15e7), ("days", 86400), ("hours", 3600), ("minutes", 60)):
        if s >= n:
            return f"{s / n:.3g} {unit}"
    return f"{s:.3g} s"


def check_steps(steps: float, max_steps: float, what: str, hint: str = "use a larger --dt or a shorter run") -> None:
    """Refuse work estimated beyond ``--max-steps`` (exit 2, with the estimate).

    Args:
        steps: the estimated number of MuJoCo steps.
        max_steps: the ``--max-steps`` value.
        what: the command and its input, for the message.
        hint: what makes the run smaller, for the message.

    Raises:
        UsageError: ``max_steps`` is not a finite number > 0, or ``steps`` exceeds it.
    """
    max_steps = check_limit(max_steps, "--max-steps", "number of steps")
    log.debug("%s: estimated %.3g MuJoCo steps (about %.3g s at %d steps/s)", what, steps, steps / STEPS_PER_S,
              STEPS_PER_S)
    if steps > max_steps:
        raise UsageError(f"{what}: estimated {steps:.3g} MuJoCo steps, about {duration(steps / STEPS_PER_S)} at "
                         f"{STEPS_PER_S:,} steps/s; over --max-steps {max_steps:.3g}. {hint[0].upper() + hint[1:]}, "
                         "or raise --max-steps if it is meant")


def check_memory(need: float, max_gb: float, what: str, breakdown: str, hint: str) -> None:
    """Refuse a memory need estimated beyond ``--max-memory-gb`` (exit 2, with the estimate and its parts).

    Args:
        need: the estimate [bytes].
        max_gb: the ``--max-memory-gb`` value [GB].
        what: the command and its input, e.g. ``"identify of a.csv"``.
        breakdown: how the estimate is made, e.g. ``"1,000 samples x 1.1 kB, plus 0.3 GB"``.
        hint: what makes it smaller, e.g. ``"use a larger --dt"``.
    """
    max_gb = check_limit(max_gb, "--max-memory-gb", "number")
    log.debug("%s: estimated %.3g GB of memory (%s)", what, need / 1e9, breakdown)
    if need > max_gb * 1e9:
        raise UsageError(f"{what}: estimated {need / 1e9:.3g} GB of memory ({breakdown}); over --max-memory-gb "
                         f"{max_gb:g}. {hint[0].upper() + hint[1:]}, or raise --max-memory-gb if the machine has "
                         "the memory")


def input_bytes(path) -> int:
    """The size of an input file [bytes] (0 when it cannot be read: the reader names why).

    Args:
        path: the file.

    Returns:
        Its size [bytes], or 0.
    """
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


#: measured: tomllib holds 4.7 bytes per byte of a TOML file (a 19 MB file of a million keys: 88 MB more
#: peak RSS, 5.6 s of CPU); a parameter file is a few hundred bytes, so this refuses only a file that is not one
_TOML_BYTES_PER_BYTE = 4.7
#: measured: recover holds the source and one copy of it, 2 bytes per byte (1.86 measured: 132 and 197 MB peak
#: for 4.0 and 39 MB MCAP files) over 0.125 GB, and takes 69 ms of CPU per MB (1.5 and 3.9 s)
_RECOVER_BYTES_PER_BYTE = 2.0
_RECOVER_BASE_BYTES = 0.125e9
_RECOVER_S_PER_BYTE = 69e-3 / 1e6


def check_params_file(path, max_gb: float = DEFAULT_MAX_MEMORY_GB) -> None:
    """A ``--params`` file's parse, estimated from its size before it is read (exit 2 beyond the memory).

    Args:
        path: the ``--params`` file; None, empty or not a regular file: nothing to check (the reader names why).
        max_gb: the ``--max-memory-gb`` value [GB].

    Raises:
        UsageError: the estimate exceeds ``max_gb``, or ``max_gb`` is not a finite number > 0.
    """
    if path is None or str(path) == "" or not os.path.isfile(path):
        return                              # the reader names a missing file, a folder, a FIFO
    n = input_bytes(path)
    check_memory(BASE_BYTES + n * _TOML_BYTES_PER_BYTE, max_gb, f"--params {path}",
                 f"{n:,} bytes of TOML x {_TOML_BYTES_PER_BYTE:g}, plus {BASE_BYTES / 1e9:.1f} GB; a parameter "
                 "file is a few hundred bytes", "give a parameter file (top-level name = value lines)")


def check_recover(path, max_gb: float) -> None:
    """``recover``'s memory, estimated from the source's size before it is read (exit 2 beyond the limit).

    Args:
        path: the source file to recover.
        max_gb: the ``--max-memory-gb`` value [GB].

    Raises:
        UsageError: the estimate exceeds ``max_gb``, or ``max_gb`` is not a finite number > 0.
    """
    n = input_bytes(path)
    log.debug("recover of %s: about %s of CPU", path, duration(n * _RECOVER_S_PER_BYTE))
    check_memory(_RECOVER_BASE_BYTES + n * _RECOVER_BYTES_PER_BYTE, max_gb, f"recover of SRC {str(path)!r}",
                 f"{n:,} bytes x {_RECOVER_BYTES_PER_BYTE:g} (the file and a copy), plus "
                 f"{_RECOVER_BASE_BYTES / 1e9:.3g} GB", "recover on a machine with more memory")


#: measured: ``diffbot info`` holds about 5 bytes per byte of the log over 0.12 GB (peak RSS 119, 181 and 214 MB for
#: MCAP files of 0.001, 11.6 and 19.8 MB: 5.4 and 4.8 bytes per byte) and takes about 70 ms of CPU per MB (0.82 and
#: 1.29 s more than for the small file)
_INFO_BYTES_PER_BYTE = 5.5
_INFO_BASE_BYTES = 0.125e9
_INFO_S_PER_BYTE = 70e-3 / 1e6


def check_info(path, max_gb: float) -> None:
    """``info``'s memory, estimated from the log's size before it is read (exit 2 beyond the limit).

    Args:
        path: the log to read.
        max_gb: the ``--max-memory-gb`` value [GB].

    Raises:
        UsageError: the estimate exceeds ``max_gb``, or ``max_gb`` is not a finite number > 0.
    """
    n = input_bytes(path)
    log.debug("info of %s: about %s of CPU", path, duration(n * _INFO_S_PER_BYTE))
    check_memory(_INFO_BASE_BYTES + n * _INFO_BYTES_PER_BYTE, max_gb, f"info of FILE {str(path)!r}",
                 f"{n:,} bytes x {_INFO_BYTES_PER_BYTE:g} (the reader's buffers), plus {_INFO_BASE_BYTES / 1e9:.3g} GB",
                 "read the log on a machine with more memory")
