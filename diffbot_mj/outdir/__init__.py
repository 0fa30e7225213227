"""A run's output directory as a transaction: the front door.

``--out OUT`` holds either the previous complete result or the new complete result, never a mix
(:class:`OutputDir`: a temporary folder beside ``OUT`` renamed into place, ``OUT.interrupted`` for a run that
was stopped, ``manifest.json`` in both; :func:`exchange_into`; :func:`signals_raise` turns SIGINT and SIGTERM
into :class:`~diffbot_mj.errors.Interrupted`). At most one live process writes an ``OUT``
(:class:`OutputLock`). Behind the front door:

* ``_transaction``: the transaction and the manifest.
* ``_lock``: ``OUT.lock`` (its owner's PID and start time, so a recycled PID is not the owner).
* ``_checks``: the checks of an ``--out`` before anything is written (:func:`validate_out`,
  :func:`check_not_nested`, :func:`check_inputs_outside`, :func:`sibling_names`) and the run's command line
  (:func:`command_line`, :func:`current_command`).
* ``_atomic``: the project's one atomic writer (:func:`write_atomic`: a temporary file beside the target, then
  a rename) and strict JSON through it (:func:`json_safe`: non-finite values become null; :func:`write_json`).
"""

from __future__ import annotations

from ._atomic import json_safe, write_atomic, write_json
from ._checks import (check_inputs_outside, check_not_nested, command_line, current_command, sibling_names,
                      validate_out)
from ._lock import OutputLock
from ._transaction import OutputDir, exchange_into, signals_raise

__all__ = ["OutputDir", "OutputLock", "exchange_into", "signals_raise", "validate_out", "check_not_nested",
           "check_inputs_outside", "sibling_names", "command_line", "current_command", "write_atomic", "write_json",
           "json_safe"]
