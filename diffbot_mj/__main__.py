"""``python -m diffbot_mj ...`` is the ``diffbot`` command (same parser, same exit codes)."""

import sys

__all__ = ["entry"]


def entry() -> int:
    """The ``diffbot`` console script: a signal before the command's own handlers are up ends it quietly.

    Loading numpy, scipy and MuJoCo takes a few tenths of a second; SIGINT or SIGTERM then found Python's
    default handlers (a KeyboardInterrupt traceback). Nothing is written before the command installs its
    handlers, so exiting 128 + N at once is all there is to do. After the command returns, the two are
    ignored: its exit code stands.
    """
    import os
    import signal

    def early(signum, frame):
        os._exit(128 + signum)

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, early)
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
