"""MCAP logs of a run that open in Foxglove.

* :class:`RunLogger`: stream a run (context manager; always finishes the file, also on
  SIGINT / SIGTERM); :func:`write_run`: a finished run of ``analytic.Trajectory`` objects.
* :func:`recover`: every intact chunk of a file cut short (SIGKILL, power loss) or
  damaged (a corrupt chunk is skipped) into a valid file, with its metadata and attachments.
* Every file ends with a ``diffbot.run_end`` metadata record (:data:`RUN_END`): ``status``
  (``complete``, ``interrupted``, ``failed``; ``recovered`` from :func:`recover`),
  ``reason``, ``t_end_s``.

A leaf on the ``mcap`` package: nothing here imports the simulator.
* :func:`read_run`, :func:`check_file`: read a log back as a client would, and check it.
* :func:`layout`: the Foxglove layout (``foxglove/diffbot-layout.json``); :func:`closed_loop_layout` the
  closed-loop runs' (``foxglove/diffbot-closed-loop-layout.json``).
"""

from .layout import closed_loop_layout, layout, write_closed_loop_layout, write_layout
from .reader import RunData, check_file, read_run
from .records import (ERROR_GROUPS, GROUPS, LOG_TOPIC, RUN_END, SCENE_TOPIC, TF_TOPIC, TRACE_TAIL_TOPIC, TRACE_TOPIC,
                      WORLD)
from .recover import RecoveryReport, recover
from .writer import FINISHED_CHUNK_SIZE, FINISHED_CHUNK_SPAN_S, Rates, RunLogger, collect_versions, write_run


__all__ = ["RunLogger", "Rates", "write_run", "FINISHED_CHUNK_SIZE", "FINISHED_CHUNK_SPAN_S", "collect_versions",
           "recover", "RecoveryReport", "read_run", "RunData", "check_file", "layout", "write_layout",
           "closed_loop_layout", "write_closed_loop_layout", "GROUPS",
           "ERROR_GROUPS", "TF_TOPIC", "SCENE_TOPIC", "TRACE_TOPIC", "TRACE_TAIL_TOPIC", "WORLD", "LOG_TOPIC",
           "RUN_END"]


