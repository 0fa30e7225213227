"""The ``diffbot`` command line: the front door (:func:`main`, :func:`build_parser`, :func:`run_one`).

Exit codes, for every subcommand: 0 ran and every check passed; 1 ran and a physics, agreement or feasibility
check failed (named); 2 bad input, usage or environment (named: what, which value, what is allowed); 128 + N on
signal N. No traceback for a user's mistake (``--debug`` shows one). Behind it:

* ``_main``: the parser, the one entry point and its exit codes.
* ``_options``: the options the commands share (parameters, output, run, live, CSV rate, simulators, video
  length) and the values they parse to.
* ``_common``: what else they share (the parameters resolved, the checks before anything runs).
* ``_runs``: ``simulate`` and ``compare``; ``_closedloop``: the closed-loop commands; ``_commands``: every other
  command (``params``, ``steady-state``, ``info``, ``recover``, ``sweep``, ``reproduce``, ``run-all``).
"""

from __future__ import annotations

from ._main import build_parser, main, run_one

__all__ = ["main", "build_parser", "run_one"]
