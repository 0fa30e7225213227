"""The run logger (:class:`RunLogger`): one run streamed into an MCAP file that Foxglove opens, sample by sample or
in whole arrays, and the file always finished (also on an exception, SIGINT or SIGTERM) with how the run ended.

It owns the run log's life: the samples buffered and written a batch at a time, the log times (never
decreasing), the ``/log`` channel, the ``diffbot.run_end`` record. What it writes is owned apart: the file
(:mod:`.mcapfile`), the metadata (:mod:`.runmeta`), the robots' numeric channels (:mod:`.robots`), their motion
(:mod:`.motion`), the samples each kind of message takes (:mod:`.rates`), the signal handling (:mod:`.signals`).
"""

from __future__ import annotations

import math
import signal
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from analytic.params import Params
from analytic.trajectory import UNITS, Trajectory

from . import _records as records
from . import _scene as scene
from ..errors import Interrupted
from ._mcapfile import RunWriter
from ._motion import MotionChannels
from ._rates import Rates, SampleClock, on_sample_grid
from ._robots import LoggedRobot, RobotChannels
from ._runmeta import FORMAT_VERSION, PROFILE, robot_metadata, write_run_metadata
from ._signals import SignalGuard


__all__ = ["RunLogger"]


class RunLogger:
    """Writes one run to an MCAP file that Foxglove opens (see the module doc).

    How the file ends (the ``diffbot.run_end`` metadata record, the last before the
    summary): ``complete`` when the ``with`` block ends normally (unless :meth:`end`
    said otherwise), ``interrupted`` on KeyboardInterrupt, :class:`diffbot_mj.errors.Interrupted`
    or a signal caught here, ``failed`` on any other exception (reason: the exception).

    Args:
        path: the .mcap file to write (replaced).
        params: the physical parameters of the run (geometry of the drawn robots too).
        scenario: the scenario's name, recorded in the ``diffbot.run`` metadata.
        integrator: MuJoCo's integrator, recorded in the ``diffbot.run`` metadata.
        dt: the simulation time step [s], recorded in the ``diffbot.run`` metadata; the rates are put on its
            sample grid.
        versions: ``{name: version}``; default :func:`diffbot_mj.mcaplog._runmeta.collect_versions`.
        mjcf_xml: the compiled MJCF (str or bytes), attached as ``model.xml``.
        meta: more ``diffbot.run`` metadata (values made strings).
        reference: robot whose differences to every other robot are logged as errors
            (``/error/<reference>_minus_<robot>``, one message per sample); None or absent: no error channels.
        rates: see :class:`diffbot_mj.mcaplog._rates.Rates`.
        units: units of extra columns (default: analytic's UNITS); extras not in a group
            are logged in the group ``extra_<unit>`` of ``/<robot>/state``.
        handle_signals: finish the file on SIGINT / SIGTERM (main thread only).
        chunk_size: a chunk closes at this many uncompressed bytes [bytes] or at ``chunk_span_s``, whichever
            comes first.
        chunk_span_s: a chunk closes at this span of simulated time [s] or at ``chunk_size``, whichever comes
            first.
        batch: samples :meth:`step` buffers before writing them (at most this many are
            lost to a SIGKILL besides the chunk being filled).
        sinks: receivers of the same channels and messages besides the file (e.g.
            :class:`diffbot_mj.live.LiveSink`); the file is the same with or without them.
        single_precision: the robots compared with the reference and the errors are logged as
            ``float`` (32 bits: 7 significant digits, of the error itself on ``/error/...``), the
            reference as ``double``; False: everything as ``double``. Without a reference every
            robot is ``double``. The analytic models are reproduced exactly by ``diffbot simulate``;
            float32 made run-all's three logs 17.3 MB instead of 21.0 (MuJoCo stays double:
            float32 there made the intervals of ``diffbot identify`` overconfident).

    Attributes:
        path: the .mcap file being written.
        params: the run's parameters.
        reference: the reference robot of the error channels, or None.
        rates: the rates in use, on the sample grid of ``dt``.
        single_precision: as given.
        units: the unit of every column (analytic's UNITS, the extra columns', then ``units``).
    """

    def __init__(self, path, *, params: Params, scenario: str | None = None, integrator: str | None = None,
                 dt: float | None = None, versions: Mapping[str, str] | None = None,
                 mjcf_xml: str | bytes | None = None, meta: Mapping[str, Any] | None = None,
                 reference: str | None = "mujoco", rates: Rates = Rates(), units: Mapping[str, str] | None = None,
                 handle_signals: bool = True, chunk_size: int = 1 << 20, chunk_span_s: float = 1.0,
                 batch: int = 256, sinks: tuple = (), single_precision: bool = True) -> None:
        self.path = Path(path)
        self.params = params
        self.reference = reference
        self.rates = rates = on_sample_grid(rates, dt)
        self.single_precision = bool(single_precision)
        self.units = dict(UNITS)
        self.units.update(records.EXTRA_UNITS)
        self.units.update(units or {})
        self._robots: dict[str, LoggedRobot] = {}
        self._batch = max(1, int(batch))
        self._pend_t: list[float] = []
        self._frozen = False
        self._signals = SignalGuard(self._die)
        self._closed = False
        self._last_t_ns: int | None = None
        self._n_samples = 0
        self._clock = SampleClock(rates, dt)
        self._end: tuple[str, str] | None = None
        self._t_written = 0  # the latest log time written [ns]: log times never decrease in file order
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = RunWriter(self.path, chunk_size=chunk_size, chunk_span_ns=int(round(chunk_span_s * 1e9)),
                            profile=PROFILE, library=f"diffbot-mj mcaplog/{FORMAT_VERSION}", sinks=sinks)
        # metadata and the attachment first: they survive any crash (see recover)
        write_run_metadata(self._f, params=params, scenario=scenario, integrator=integrator, dt=dt,
                           reference=reference, rates=rates, meta=meta, versions=versions, mjcf_xml=mjcf_xml)
        from foxglove_schemas_protobuf.Log_pb2 import Log
        name, data = records.foxglove_schema(Log)
        self._ch_log = self._f.add_channel(records.LOG_TOPIC, "protobuf", self._f.add_schema(name, "protobuf", data))
        self._logmsg = Log()
        if handle_signals:
            self._signals.install(self._on_signal)

    # ------------------------------------------------------------- signals
    def _on_signal(self, signum, frame) -> None:
        self._signals.on_signal(signum, frame)

    def _die(self, signum: int) -> None:
        self._end = ("interrupted", f"{signal.Signals(signum).name} (caught by the run logger)")
        self.close()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    def _enter(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the run log is closed")
        self._signals.enter()

    def _leave(self) -> None:
        self._signals.leave()

    # ------------------------------------------------------------- robots
    def add_robot(self, name: str, *, solid: bool = False, params: Params | None = None,
                  columns: tuple[str, ...] | None = None, groups: Mapping[str, tuple[str, ...]] | None = None,
                  meta: Mapping[str, Any] | None = None, drawn: bool = True) -> None:
        """Declare a robot (before the first step).

        Args:
            name: frame and topic prefix (``mujoco`` -> ``mujoco/base_link``, ``/mujoco/state``).
            solid: drawn solid (the MuJoCo robot) or as a translucent ghost (analytic models).
            params: its own parameters (default: the run's).
            columns: its signals; default: the keys of its first row.
            groups: more groups of ``/<robot>/state``, ``{"contact_normal_N": ("N_L", "N_P", "N_K")}``; the name
                should end with the unit.
            meta: recorded in the ``diffbot.robot.<name>`` metadata.
            drawn: False for a source of numbers only (``/<name>/state``, no pose, no /tf, scene or traces:
                e.g. a controller); declared after every drawn robot.
        """
        if self._frozen:
            raise ValueError(f"add_robot({name!r}) after the first step: declare every robot first")
        if name in self._robots or not name or "/" in name:
            raise ValueError(f"robot name {name!r}: must be unique, non-empty, without '/'")
        if drawn and any(not r.drawn for r in self._robots.values()):
            raise ValueError(f"add_robot({name!r}): declare the drawn robots before the numbers-only ones")
        if solid and not drawn:
            raise ValueError(f"add_robot({name!r}): a numbers-only robot cannot be drawn solid")
        p = params or self.params
        rob = LoggedRobot(name=name, solid=solid, index=len(self._robots), geom=scene.Geometry.from_params(p),
                          params=p, columns=tuple(columns) if columns is not None else None, groups=dict(groups or {}),
                          meta={k: str(v) for k, v in (meta or {}).items()}, drawn=drawn)
        rob.rgb = scene.robot_color(name, rob.index)
        self._robots[name] = rob
        self._enter()
        try:
            self._f.add_metadata(records.robot_meta(name), robot_metadata(
                solid=solid, drawn=drawn, params=p, own_params=params is not None, meta=rob.meta))
        finally:
            self._leave()

    def _freeze(self, first_columns: Mapping[str, tuple[str, ...]]) -> None:
        """Fix every robot's columns, register schemas and channels."""
        self._channels = RobotChannels(self._f, self._robots, first_columns, reference=self.reference,
                                       single_precision=self.single_precision, units=self.units)
        self._motion = MotionChannels(self._f, self._robots, self._channels.offset, self._clock.full_period_ns)
        self._pend_X = np.empty((self._batch, self._channels.width))
        self._pend_t: list[float] = []
        self._pend_err: list = []
        self._frozen = True

    @property
    def chunks_written(self) -> int:
        """Chunks closed so far: in the file (a SIGKILL from now on keeps them)."""
        return self._f.chunk_count

    # ------------------------------------------------------------- logging
    def step(self, t: float, rows: Mapping[str, Mapping[str, float] | Any],
             errors: Mapping[str, Mapping[str, float]] | None = None) -> None:
        """One sample of every robot at simulated time ``t`` [s].

        Samples are buffered and written ``batch`` at a time (numpy per batch, not per
        sample); :meth:`close` (also on SIGINT / SIGTERM) writes what is buffered.

        Args:
            rows: ``{robot: {column: value}}`` (a column missing later is logged as NaN;
                new columns after the first step are ignored), or ``{robot: sequence}`` of
                the values in the robot's column order (``add_robot(columns=...)``, or
                the keys of its first row); every declared robot, every time.
            errors: optional ``{robot: {column: reference - robot}}`` overriding the error
                the logger computes (columns not given are computed).
        """
        self._enter()
        try:
            if not self._frozen:
                unknown = set(rows) - set(self._robots)
                if unknown:
                    raise ValueError(f"rows for undeclared robot(s) {sorted(unknown)}; call add_robot first")
                first = {}
                for n, rob in self._robots.items():
                    if rob.columns is None:
                        if not isinstance(rows.get(n), Mapping):
                            raise ValueError(f"robot {n!r}: its first row must be {{column: value}}, or declare "
                                             "add_robot(..., columns=...) to pass sequences")
                        first[n] = tuple(k for k in rows[n] if k != "t")
                self._freeze(first)
            t = float(t)
            if not t >= 0:
                raise ValueError(f"t = {t!r} s: log time is simulated time from t = 0 (finite, >= 0)")
            last = self._pend_t[-1] if self._pend_t else (None if self._last_t_ns is None else self._last_t_ns * 1e-9)
            if last is not None and t < last:
                raise ValueError(f"simulated time went backwards ({t!r} s after {last!r} s): "
                                 "log times must not decrease")
            if int(round(t * 1e9)) < self._t_written:
                raise ValueError(f"t = {t!r} s is before a /log message already written at "
                                 f"{self._t_written * 1e-9!r} s: log times must not decrease")
            i = len(self._pend_t)
            X = self._pend_X
            self._channels.fill(X, i, rows)
            if errors:
                for robot, vals in errors.items():
                    for c in vals:
                        if (robot, c) not in self._channels.err_map:
                            raise ValueError(f"errors[{robot!r}][{c!r}]: no such error channel field")
                self._pend_err.append((i, errors))
            self._pend_t.append(t)
            if len(self._pend_t) == len(X):
                self._flush_pending()
        finally:
            self._leave()

    def _flush_pending(self) -> None:
        n = len(self._pend_t)
        if n:
            t = np.asarray(self._pend_t)
            X = self._pend_X[:n].copy()
            errs = self._pend_err
            self._pend_t, self._pend_err = [], []
            self._process(t, X, errs)

    def log_arrays(self, t, data: Mapping[str, Trajectory | Mapping[str, np.ndarray]]) -> None:
        """Many samples at once on one time grid ``t`` (n,) [s]: ``{robot: Trajectory or {column: (n,)}}``."""
        self._enter()
        try:
            self._flush_pending()
            t = np.asarray(t, dtype=float).reshape(-1)
            cols = {}
            for name in self._robots:
                d = data[name]
                cols[name] = tuple(c for c in (d.columns if isinstance(d, Trajectory) else d.keys()) if c != "t")
            if not self._frozen:
                self._freeze(cols)
            X = np.full((len(t), self._channels.width), math.nan)
            for rob in self._robots.values():
                d = data[rob.name]
                o = self._channels.offset[rob.name]
                for j, c in enumerate(rob.columns):
                    if (c in d.columns) if isinstance(d, Trajectory) else (c in d):
                        X[:, o + j] = np.asarray(d[c], dtype=float)
            # in slices, so that a long run does not need all its rows packed in memory at once
            step = 20000
            for k in range(0, len(t), step):
                self._process(t[k:k + step], X[k:k + step], ())
        finally:
            self._leave()

    def log_trajectories(self, trajectories: Mapping[str, Trajectory]) -> None:
        """Whole trajectories on one grid (the first one's); others are interpolated onto it if needed."""
        names = list(self._robots)
        t = trajectories[names[0]].t
        data = {}
        for n in names:
            tr = trajectories[n]
            if len(tr.t) == len(t) and np.allclose(tr.t, t, rtol=0, atol=1e-12):
                data[n] = tr
            else:
                data[n] = {c: np.interp(t, tr.t, tr[c]) for c in tr.columns}
        self.log_arrays(t, data)

    def _process(self, t: np.ndarray, X: np.ndarray, errors) -> None:
        n = len(t)
        t_ns = np.rint(t * 1e9).astype(np.int64)
        if np.any(np.diff(t_ns) < 0) or (self._last_t_ns is not None and t_ns[0] < self._last_t_ns):
            raise ValueError("simulated time went backwards: log times must not decrease")
        if t_ns[0] < 0:
            raise ValueError(f"t = {t[0]!r} s < 0: log time is simulated time from t = 0")
        plot_sel, tf_sel, tr_sel = self._clock.select(t_ns)
        if self._n_samples == 0:
            tf_sel[0] = tr_sel[0] = True
            self._motion.write_static(int(t_ns[0]))
        # wheel angles at every row (trapezoid, carried across calls)
        phis = self._motion.wheel_angles(t, X)
        # numeric values of the selected rows
        rows = np.flatnonzero(plot_sel)
        if len(rows):
            packed = self._channels.pack(t_ns[rows].astype(np.uint64), X[rows], rows, errors)
        packer = self._channels.packer
        events = np.flatnonzero(tf_sel | tr_sel)
        start = 0  # position in `rows`
        for e in events:
            stop = np.searchsorted(rows, e, side="right")
            if stop > start:
                self._f.add_rows(t_ns[rows[start:stop]], packed[start:stop], packer)
                start = stop
            te = int(t_ns[e])
            if tf_sel[e]:
                self._motion.write_tf(te, X[e], {k: v[e] for k, v in phis.items()})
            if tr_sel[e]:
                self._motion.write_traces(te, X[e])
        if start < len(rows):
            self._f.add_rows(t_ns[rows[start:]], packed[start:], packer)
        self._last_t_ns = int(t_ns[-1])
        self._t_written = max(self._t_written, self._last_t_ns)
        self._last_X = X[-1].copy()
        self._last_phi = {k: v[-1] for k, v in phis.items()}
        self._n_samples += n

    # ------------------------------------------------------------- finish
    def end(self, status: str, reason: str = "") -> None:
        """Say how the run ended, for the ``diffbot.run_end`` record (e.g. ``failed`` for a diverged run).

        Args:
            status: ``complete``, ``interrupted`` or ``failed``.
            reason: free text (empty when complete).
        """
        if status not in records.RUN_END_STATUSES:
            raise ValueError(f"run end status {status!r}: must be one of {', '.join(records.RUN_END_STATUSES)}")
        self._end = (status, str(reason))

    @property
    def run_end(self) -> dict[str, str]:
        """The ``diffbot.run_end`` record as it stands (as written, once closed)."""
        status, reason = self._end or ("complete", "")
        t = self._last_t_ns
        if self._frozen and self._pend_t:
            t = int(round(self._pend_t[-1] * 1e9))
        return {"status": status, "reason": reason, "t_end_s": "" if t is None else records.format_time_s(t)}

    def log(self, t_s: float, level: str | int, message: str, *, name: str = "diffbot", file: str = "",
            line: int = 0, stamp_s: float | None = None) -> None:
        """A finding or failure on the ``/log`` channel (foxglove.Log), at simulated time ``t_s`` [s].

        Args:
            t_s: log time [s]; not before anything already logged (samples are written first).
            stamp_s: the message's own timestamp [s] (what Foxglove's Log panel shows), when it is
                not the log time: a finding known only at the end of a streamed run is logged then,
                stamped at the time it first happened. Finite and >= 0; default ``t_s``.
            level: ``DEBUG``, ``INFO``, ``WARNING``, ``ERROR``, ``FATAL`` (or foxglove.Log's number).
            message: the text.
            name: the source (shown beside the message), e.g. ``feasibility``.
            file, line: where in the source, if it matters.
        """
        lv = self._logmsg.Level
        if isinstance(level, str):
            key = level.upper().replace("WARN", "WARNING").replace("WARNINGING", "WARNING")
            if key not in lv.keys() or key == "UNKNOWN":
                raise ValueError(f"log level {level!r}: must be one of DEBUG, INFO, WARNING, ERROR, FATAL")
            level = lv.Value(key)
        elif int(level) not in lv.values() or int(level) == 0:
            raise ValueError(f"log level {level!r}: must be 1..5 (DEBUG, INFO, WARNING, ERROR, FATAL)")
        t_s = float(t_s)
        if not (math.isfinite(t_s) and t_s >= 0):
            raise ValueError(f"log time t_s = {t_s!r} s: must be finite and >= 0 (simulated time from t = 0)")
        if stamp_s is not None and not (math.isfinite(float(stamp_s)) and float(stamp_s) >= 0):
            raise ValueError(f"log stamp stamp_s = {stamp_s!r} s: must be finite and >= 0 (simulated time)")
        self._enter()
        try:
            if self._frozen:
                self._flush_pending()
            t_ns = int(round(t_s * 1e9))
            if t_ns < self._t_written:
                raise ValueError(f"log time t_s = {t_s!r} s is before what is already logged "
                                 f"({self._t_written * 1e-9!r} s): log times must not decrease")
            self._write_log(t_ns, int(level), str(message), str(name), str(file), int(line),
                            None if stamp_s is None else int(round(float(stamp_s) * 1e9)))
        finally:
            self._leave()

    def _write_log(self, t_ns: int, level: int, message: str, name: str, file: str = "", line: int = 0,
                   stamp_ns: int | None = None) -> None:
        m = self._logmsg
        m.Clear()
        m.timestamp.FromNanoseconds(t_ns if stamp_ns is None else stamp_ns)
        m.level, m.message, m.name, m.file, m.line = level, message, name, file, line
        self._f.add_message(self._ch_log, t_ns, m.SerializeToString())
        self._t_written = max(self._t_written, t_ns)

    def close(self) -> None:
        """Last transform and complete trace at the last sample, then finish the file (idempotent).

        The file is finished even if writing the last messages fails (then with status
        ``failed``, and the error is raised after).
        """
        if self._closed:
            return
        self._signals.busy = True
        err: BaseException | None = None
        try:
            try:
                if self._frozen:
                    self._flush_pending()
                if self._frozen and self._last_t_ns is not None:
                    # the last state is stamped at the last sample, or later if a log message came later
                    t = max(self._last_t_ns, self._t_written)
                    self._motion.finish(t, self._last_X, self._last_phi)
            except BaseException as e:  # noqa: BLE001 - finish the file first, raise after
                err = e
                self._end = ("failed", f"while finishing the log: {type(e).__name__}: {e}")
            end = self.run_end
            if end["status"] != "complete" and not self._f.finished:
                level = "ERROR" if end["status"] == "failed" else "WARNING"
                t = self._t_written if self._last_t_ns is None else max(self._last_t_ns, self._t_written)
                self._write_log(t, self._logmsg.Level.Value(level), f"run {end['status']}: {end['reason']}",
                                "diffbot.run_end")
            self._f.finish(last_metadata=(records.RUN_END, end))
        finally:
            self._closed = True
            self._signals.busy = False
            self._signals.restore()
        if err is not None:
            raise err

    def abandon(self) -> None:
        """Stop without finishing the file (what a crash leaves; for tests of :func:`recover`)."""
        self._f.abandon()
        self._closed = True
        self._signals.restore()

    def __enter__(self) -> "RunLogger":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None and not self._closed:
            if isinstance(exc, (KeyboardInterrupt, Interrupted)):
                self._end = ("interrupted", str(exc) or type(exc).__name__)
            else:
                self._end = ("failed", f"{type(exc).__name__}: {exc}")
        self.close()

