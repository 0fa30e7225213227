"""The errors a run can end with, and the exit code each maps to.

One contract for every ``diffbot`` subcommand (README "Exit codes"):

* 0: it ran and every check passed;
* 1: it ran, and a physics, agreement or feasibility check failed (:class:`CheckFailed`);
* 2: bad input, usage or environment (:class:`UsageError`): the message names what,
  which value, and what is allowed;
* 128 + N: ended by signal N (:class:`Interrupted`).

These live in their own leaf module (no MuJoCo, no numpy) so every layer, the
analytic side's callers, the MCAP logger and the CLI, can raise and catch them.
"""

from __future__ import annotations

__all__ = ["DiffbotError", "UsageError", "CheckFailed", "Diverged", "Interrupted", "EXIT_OK", "EXIT_CHECK_FAILED",
           "EXIT_USAGE"]

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_USAGE = 2


class DiffbotError(Exception):
    """Base class; ``exit_code`` is what the CLI exits with."""

    exit_code = EXIT_USAGE


class UsageError(DiffbotError, ValueError):
    """Bad input, usage or environment: nothing was run (exit 2)."""

    exit_code = EXIT_USAGE


class CheckFailed(DiffbotError):
    """The run finished but a named check failed (exit 1)."""

    exit_code = EXIT_CHECK_FAILED


class Diverged(CheckFailed):
    """The simulation cannot be trusted past ``t`` [s]: a MuJoCo warning, a non-finite value or a jump."""

    def __init__(self, message: str, t: float | None = None, warning: str | None = None):
        super().__init__(message)
        self.t = t
        self.warning = warning


class Interrupted(BaseException):
    """SIGINT / SIGTERM arrived: finish what can be finished, then exit 128 + signum.

    A BaseException like KeyboardInterrupt, so no ``except Exception`` on the way up swallows it.
    """

    def __init__(self, signum: int):
        import signal as _signal

        try:
            name = _signal.Signals(signum).name
        except ValueError:
            name = f"signal {signum}"
        super().__init__(f"interrupted by {name}")
        self.signum = signum
        self.exit_code = 128 + signum
