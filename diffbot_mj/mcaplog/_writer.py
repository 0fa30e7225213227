"""Stream a run (MuJoCo and the analytic models side by side) into an MCAP file for Foxglove.

    with RunLogger("run.mcap", params=p, scenario="fig10", integrator="implicitfast", dt=1e-3) as log:
        log.add_robot("mujoco", solid=True)
        log.add_robot("paper")
        log.add_robot("rigid")
        for k in range(n):
            log.step(t[k], {"mujoco": row_m, "paper": row_p, "rigid": row_r})

or, for a finished run, :func:`write_run` (owned here). Log time = publish time = simulated time in
integer nanoseconds from t = 0.

The front door of the run log's writing: :class:`RunLogger` lives in :mod:`.runlogger`, :class:`Rates` and
:func:`on_sample_grid` in :mod:`.rates`, :func:`collect_versions`, :data:`PROFILE` and :data:`FORMAT_VERSION` in
:mod:`.runmeta`; they are exported from here as before.

File layout, in order: Header; Metadata (run, params, versions, one per robot) and the
MJCF attachment, all before the first message; Schemas and Channels (outside chunks);
zstd chunks, each followed by its message indexes, each written to the file the moment it
is closed (by size or every ``chunk_span_s`` of simulated time); DataEnd and the summary.
A SIGKILL loses only the chunk being filled (:func:`diffbot_mj.mcaplog._recover` makes a
valid file of the rest); SIGINT and SIGTERM finish the file, then raise KeyboardInterrupt
or SystemExit(128 + signal) as the process would have died anyway.
"""

from __future__ import annotations

from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from analytic.params import Params
from analytic.trajectory import Trajectory

from ._rates import Rates, on_sample_grid
from ._runlogger import RunLogger
from ._runmeta import FORMAT_VERSION, PROFILE, collect_versions


__all__ = ["PROFILE", "FORMAT_VERSION", "Rates", "on_sample_grid", "collect_versions", "RunLogger",
           "FINISHED_CHUNK_SIZE", "FINISHED_CHUNK_SPAN_S", "FINISHED_CHUNKS", "write_run"]


#: chunking of a finished run (:func:`write_run`; see its doc for the measurement)
FINISHED_CHUNK_SIZE = 4 << 20
FINISHED_CHUNK_SPAN_S = 4.0
#: the same as :class:`RunLogger`'s keywords, for a finished run written through a logger of its own
FINISHED_CHUNKS = MappingProxyType({"chunk_size": FINISHED_CHUNK_SIZE, "chunk_span_s": FINISHED_CHUNK_SPAN_S})


def write_run(path, trajectories: Mapping[str, Trajectory], params: Params, meta: Mapping[str, Any] | None = None,
              mjcf_xml: str | bytes | None = None, *, rates: Rates = Rates(), reference: str | None = None,
              solid: tuple[str, ...] | None = None, versions: Mapping[str, str] | None = None,
              run_end: tuple[str, str] | None = None, sinks: tuple = (), handle_signals: bool = True,
              chunk_size: int = FINISHED_CHUNK_SIZE, chunk_span_s: float = FINISHED_CHUNK_SPAN_S,
              single_precision: bool = True, units: Mapping[str, str] | None = None,
              groups: Mapping[str, Mapping[str, tuple[str, ...]]] | None = None,
              numbers_only: tuple[str, ...] = ()) -> Path:
    """Write a finished run: ``{robot: Trajectory}`` (e.g. ``mujoco``, ``paper``, ``rigid``).

    ``meta`` may carry ``scenario``, ``integrator``, ``dt``, ``versions`` (used as such) and
    anything else (recorded in the run metadata). The reference for the error channels is
    ``reference``, else ``mujoco`` if present, else none. Solid robots: ``solid``, else the
    reference (or the first robot if there is none).

    Args:
        path: the .mcap file to write (replaced).
        trajectories: ``{robot: Trajectory}``, each robot's run on its own time grid.
        params: the physical parameters of the run.
        meta: the run's metadata, see above.
        mjcf_xml: the compiled MJCF (str or bytes), attached as ``model.xml``.
        rates: see :class:`diffbot_mj.mcaplog._rates.Rates`.
        reference: the robot whose differences to the others are logged as errors; None: see above.
        solid: the robots drawn solid (the others as ghosts); None: see above.
        versions: ``{name: version}`` unless ``meta`` carries them.
        run_end: ``(status, reason)`` for the ``diffbot.run_end`` record (see
            :meth:`RunLogger.end`; default ``complete``, or ``failed`` if writing raises).
        sinks: as for :class:`RunLogger`.
        handle_signals: as for :class:`RunLogger`.
        chunk_size: as for :class:`RunLogger` [bytes], but 4 MB by default: a finished run is written at once
            (no simulated second waits for the disk), and the longer chunks compress better.
        chunk_span_s: as for :class:`RunLogger` [s], but 4 s by default (run-all's three logs: 21.0 MB
            at 1 s, 20.1 MB at 4 s, 19.9 MB at 16 s, measured all in double).
        single_precision: as for :class:`RunLogger`.
        units: as for :class:`RunLogger`.
        groups: per robot, its further groups (:meth:`RunLogger.add_robot`).
        numbers_only: robots logged as numbers only (``drawn=False``, after the others).

    Returns:
        ``path`` as a path.

    Raises:
        ValueError: no trajectories.
    """
    meta = dict(meta or {})
    scenario = meta.pop("scenario", None)
    integrator = meta.pop("integrator", None)
    dt = meta.pop("dt", None)
    versions = meta.pop("versions", versions)
    names = list(trajectories)
    if not names:
        raise ValueError("write_run: no trajectories")
    if reference is None and "mujoco" in trajectories:
        reference = "mujoco"
    if solid is None:
        solid = (reference,) if reference else (names[0],)
    with RunLogger(path, params=params, scenario=scenario, integrator=integrator, dt=dt, versions=versions,
                   mjcf_xml=mjcf_xml, meta=meta, reference=reference, rates=rates, sinks=sinks,
                   handle_signals=handle_signals, chunk_size=chunk_size, chunk_span_s=chunk_span_s,
                   single_precision=single_precision, units=units) as log:
        for n in [n for n in names if n not in numbers_only] + [n for n in names if n in numbers_only]:
            tm = {k: v for k, v in trajectories[n].meta.items() if isinstance(v, (str, int, float, bool))}
            log.add_robot(n, solid=n in solid and n not in numbers_only, meta=tm, groups=(groups or {}).get(n),
                          drawn=n not in numbers_only)
        log.log_trajectories(trajectories)
        if run_end is not None:
            log.end(*run_end)
    return Path(path)
