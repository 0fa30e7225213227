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


__all__ = ["DiffbotError", "UsageError", "CheckFailed", "Interrupted", "EXIT_OK", "EXIT_CHECK_FAILED",
           "EXIT_USAGE", "deliver_signal", "critical_enter", "critical_leave", "signal_pending", "hold_swallowed", "raise_pending",
           "interrupt_in", "regular_input"]


EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_USAGE = 2


def regular_input(path, option: str, want: str = "a file on disk"):
    """``path`` checked to be a non-empty regular file before it is read: the one check of every input file.

    Every input file: ``info FILE``, ``identify --log``, ``recover SRC``, ``--params``.

    A FIFO or a device would block or never end (``/dev/null`` reads as an empty log), a folder is not a
    log. A symbolic link is followed: reading through one changes nothing, but what it points at must
    itself be a regular file (the message names the target).

    Args:
        path: the path the user gave.
        option: how the user gave it, e.g. ``"--log"`` or ``"FILE"`` (named in the message).
        want: what the file should be, e.g. ``"a run's .mcap, e.g. OUT/run.mcap"``.

    Returns:
        pathlib.Path: ``path``.

    Raises:
        UsageError: empty string, missing, unreadable, a directory, a FIFO, device or socket, or 0 bytes.
    """
    import os
    import stat
    from pathlib import Path

    if str(path) == "":
        raise UsageError(f"{option} is empty: name {want}")
    p = Path(path)
    shown = repr(str(path))
    if p.is_symlink():
        shown += f" (a symbolic link to {os.path.realpath(p)!r})"
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise UsageError(f"{option} {shown}: no such file (want {want})") from None
    except OSError as e:
        raise UsageError(f"{option} {shown}: cannot be read: {e.strerror} (want {want})") from None
    mode = st.st_mode
    if not stat.S_ISREG(mode):
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket"
                if stat.S_ISSOCK(mode) else "not a regular file")
        raise UsageError(f"{option} {shown} is {kind}, not a regular file (want {want})")
    if st.st_size == 0:
        raise UsageError(f"{option} {shown} is empty (0 bytes; want {want})")
    if not os.access(p, os.R_OK):
        raise UsageError(f"{option} {shown}: cannot be read: permission denied (want {want})")
    return p


class DiffbotError(Exception):
    """Base class; ``exit_code`` is what the CLI exits with."""

    exit_code = EXIT_USAGE


class UsageError(DiffbotError, ValueError):
    """Bad input, usage or environment: nothing was run (exit 2)."""

    exit_code = EXIT_USAGE


class CheckFailed(DiffbotError):
    """The run finished but a named check failed (exit 1)."""

    exit_code = EXIT_CHECK_FAILED


class Interrupted(BaseException):
    """SIGINT / SIGTERM arrived: finish what can be finished, then exit 128 + signum.

    A BaseException like KeyboardInterrupt, so no ``except Exception`` on the way up swallows it.

    Args:
        signum: the signal's number; the exit code is 128 + signum and the message names the signal.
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


# ---------------------------------------------------------------------------- deferred signals
#
# The CLI turns SIGINT/SIGTERM into Interrupted (diffbot_mj.outdir.signals_raise).
# Code that must not be cut in the middle (the MCAP logger between a batch of
# samples and its index entries) marks itself critical: a signal arriving there
# is held and raised when the outermost critical section ends.

_critical_depth = 0
_pending_signal: int | None = None


def signal_pending() -> bool:
    """Whether a signal arrived inside a critical section and waits to be raised at its end.

    Returns:
        True while a signal is held.
    """
    return _pending_signal is not None


def deliver_signal(signum: int) -> None:
    """Raise :class:`Interrupted` now, or at the end of the current critical section.

    Args:
        signum: the signal's number.

    Raises:
        Interrupted: at once when no critical section is open.
    """
    global _pending_signal
    if _critical_depth:
        _pending_signal = signum
        return
    raise Interrupted(signum)


def hold_swallowed(unraisable) -> bool:
    """For ``sys.unraisablehook``: hold an :class:`Interrupted` that Python swallowed.

    It is held as if it had arrived inside a critical section (raised when the next one ends).

    A signal whose handler runs inside a finalizer or a weakref callback (matplotlib's transform tree drops
    its children from one) raises where Python only reports exceptions: without this the run would print
    "Exception ignored ... Interrupted" and go on to finish as if no signal had come.

    Args:
        unraisable: the hook's argument (its ``exc_value`` is the exception Python could not raise).

    Returns:
        True if it was an :class:`Interrupted` (now held); False otherwise.
    """
    global _pending_signal
    if isinstance(unraisable.exc_value, Interrupted):
        _pending_signal = unraisable.exc_value.signum
        return True
    return False


def raise_pending() -> None:
    """Raise a held signal now (outside every critical section), if one is held."""
    global _pending_signal
    if _critical_depth == 0 and _pending_signal is not None:
        sig, _pending_signal = _pending_signal, None
        raise Interrupted(sig)


def critical_enter() -> None:
    """Start a section that a signal must not cut (nestable)."""
    global _critical_depth
    _critical_depth += 1


def critical_leave() -> None:
    """End it; a signal that arrived inside is raised here."""
    global _critical_depth
    _critical_depth = max(0, _critical_depth - 1)
    raise_pending()


def interrupt_in(exc: BaseException | None) -> Interrupted | None:
    """The :class:`Interrupted` behind ``exc``, if a signal caused it.

    A signal that arrives while a C extension module initialises (numpy, scipy, MuJoCo load lazily inside a
    command) raises in the middle of its import, which Python reports as ``ImportError: initialization
    failed`` with the interrupt as its context.

    Args:
        exc: the exception caught, or None.

    Returns:
        ``exc`` itself or the first :class:`Interrupted` in its chain of causes and contexts; None if there is none.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, Interrupted):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None
