"""``python -m diffbot_mj ...`` is the ``diffbot`` command (same parser, same exit codes)."""

import sys

__all__ = ["entry", "MIN_ADDRESS_SPACE"]

#: the smallest address-space limit (ulimit -v) a command was seen to run in: a fig9 compare loads numpy,
#: scipy, matplotlib and MuJoCo and ran at 450 MB (one BLAS thread), not at 300 MB
MIN_ADDRESS_SPACE = 450e6


def entry() -> int:
    """The ``diffbot`` console script: a signal before the command's own handlers are up ends it quietly.

    Loading numpy, scipy and MuJoCo takes a few tenths of a second; SIGINT or SIGTERM then found Python's
    default handlers (a KeyboardInterrupt traceback). Nothing is written before the command installs its
    handlers, so exiting 128 + N at once is all there is to do. After the command returns, the two are
    ignored: its exit code stands.

    Returns:
        The command's exit code; 2 when the address-space limit (ulimit -v) is below what loading needs.
    """
    import os
    import signal

    def early(signum, frame):
        os._exit(128 + signum)

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, early)
    # a launcher may start the command with the two blocked, so that one sent while the interpreter itself
    # starts (site packages, coverage's start-up hook: no line of this package has run) waits for these
    # handlers instead of meeting Python's default; the fault harness (tests/fault_harness.py) does
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        # each OpenBLAS thread reserves buffers of its own; under a limit their start spins in retries
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        if soft < MIN_ADDRESS_SPACE:
            sys.stderr.write(f"diffbot: error: environment: the address-space limit (ulimit -v) is "
                             f"{soft / 1e6:.0f} MB, below the {MIN_ADDRESS_SPACE / 1e6:.0f} MB diffbot needs to "
                             "load numpy, scipy and MuJoCo; raise it (ulimit -v) or run without it\n")
            return 2
    from .cli import main

    rc = main()
    # the command is over, its results committed: a signal from now on (while Python tears down and puts
    # the default handlers back, which it does not do for an ignored signal) would only turn a finished
    # run's exit code into "killed"
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    return rc


if __name__ == "__main__":
    sys.exit(entry())
