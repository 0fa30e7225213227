"""The files of one experiment and its run log: the front door, lazy.

:func:`write_compare_outputs` writes ``metrics.json`` and ``trajectory.csv`` of a judged experiment (its rows
:func:`csv_rows`), :func:`write_scenario_outputs` a scenario's of the main job with the analytic references'
CSVs (:data:`REFERENCE_CSVS`); the run's MCAP, with both analytic models beside MuJoCo, is streamed while it
simulates (:func:`streaming_log`) or written after it (:func:`write_log`), its ``/log`` lines the judged checks
(:func:`compare_entries`, :func:`check_entries`). Importing the door loads nothing: the files need neither the
simulator nor the log's schemas, the log both. Behind it:

* ``_files``: which samples a CSV keeps, ``metrics.json``, ``trajectory.csv`` and the references' CSVs.
* ``_log``: a MuJoCo run's MCAP, streamed or after the fact, through one opening.
"""

from __future__ import annotations

from ..lazy import front_door

#: public name -> the private module that owns it
_EXPORTS = {
    "REFERENCE_CSVS": "_files", "csv_rows": "_files", "write_compare_outputs": "_files",
    "write_scenario_outputs": "_files",
    "streaming_log": "_log", "write_log": "_log", "compare_entries": "_log", "check_entries": "_log",
}

__all__ = [*_EXPORTS]

__getattr__, __dir__ = front_door(__name__, _EXPORTS, globals())
