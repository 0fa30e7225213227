"""MCAP logs of a run that open in Foxglove: the front door.

* :class:`RunLogger`: stream a run (context manager; always finishes the file, also on SIGINT / SIGTERM), at the
  :class:`Rates` asked; :func:`write_run`: a finished run of ``analytic.Trajectory`` objects (chunked as
  :data:`FINISHED_CHUNKS`). A live mirror of the file is a sink that receives every record, numeric rows packed
  by a :class:`RowPacker`, the ``/log`` messages on :data:`LOG_TOPIC`.
* :func:`recover`: every intact chunk of a file cut short (SIGKILL, power loss) or damaged (a corrupt chunk is
  skipped) into a valid file, with its metadata and attachments.
* :func:`read_run` (a :class:`RunData`), :func:`log_info` and :func:`format_info`: read a log back as a client
  would, and describe it.
* :func:`layout_for_log`, :func:`write_layout_for_log`: the Foxglove layout of a log (:data:`LAYOUT_FILE`).

Every file ends with a ``diffbot.run_end`` metadata record: ``status`` (``complete``, ``interrupted``, ``failed``;
``recovered`` from :func:`recover`), ``reason``, ``t_end_s``.

A leaf on the ``mcap`` package: nothing here imports the simulator. Behind the front door, each private module
owns one part: ``_records`` (topics, schemas, metadata names), ``_rates`` (the rates on the sample grid),
``_robots`` and ``_motion`` (the robots' numeric channels; the drawn robots' transforms, scene and traces),
``_scene`` (the scene's shapes), ``_runmeta`` (the metadata records and provenance), ``_signals`` (SIGINT and
SIGTERM deferred to the end of a write), ``_mcapfile``, ``_directfile`` and ``_rowpacker`` (the file's records,
the unbuffered file, numeric Message records packed by numpy), ``_runlogger`` and ``_writer`` (a run log's life;
a finished run at once), ``_reader``, ``_info``, ``_layout``, ``_recover``.
"""

from ._info import format_info, log_info
from ._layout import LAYOUT_FILE, layout_for_log, write_layout_for_log
from ._reader import RunData, read_run
from ._records import LOG_TOPIC
from ._recover import recover
from ._rowpacker import RowPacker
from ._writer import FINISHED_CHUNKS, Rates, RunLogger, write_run

__all__ = ["RunLogger", "Rates", "write_run", "FINISHED_CHUNKS", "RowPacker", "LOG_TOPIC", "recover", "read_run",
           "RunData", "log_info", "format_info", "layout_for_log", "write_layout_for_log", "LAYOUT_FILE"]
