"""``python -m diffbot_mj ...`` is the ``diffbot`` command (same parser, same exit codes)."""

import sys

__all__ = ["entry"]


def entry() -> int:
    """The ``diffbot`` console script: a signal before the command's own handlers are up ends it quietly.

    Loading numpy, scipy and MuJoCo takes a few tenths of a second; SIGINT or SIGTERM then found Python's
    default handlers (a KeyboardInterrupt traceback). Nothing is written before the command installs its
    handlers, so exiting 128 + N at once is all there is to do.
    """
    import os
    import signal

    def early(signum, frame):
        os._exit(128 + signum)

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, early)
    from .cli import main

    return main()


if __name__ == "__main__":
    sys.exit(entry())
