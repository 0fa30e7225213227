"""Stream a run (MuJoCo and the analytic models side by side) into an MCAP file for Foxglove.

    with RunLogger("run.mcap", params=p, scenario="fig10", integrator="implicitfast", dt=1e-3) as log:
        log.add_robot("mujoco", solid=True)
        log.add_robot("paper")
        log.add_robot("rigid")
        for k in range(n):
            log.step(t[k], {"mujoco": row_m, "paper": row_p, "rigid": row_r})

or, for a finished run, :func:`write_run`. Log time = publish time = simulated time in
integer nanoseconds from t = 0.

File layout, in order: Header; Metadata (run, params, versions, one per robot) and the
MJCF attachment, all before the first message; Schemas and Channels (outside chunks);
zstd chunks, each followed by its message indexes, each written to the file the moment it
is closed (by size or every ``chunk_span_s`` of simulated time); DataEnd and the summary.
A SIGKILL loses only the chunk being filled (:func:`diffbot_mj.mcaplog.recover` makes a
valid file of the rest); SIGINT and SIGTERM finish the file, then raise KeyboardInterrupt
or SystemExit(128 + signal) as the process would have died anyway.
"""

from __future__ import annotations

import datetime as _dt
import math
import operator
import signal
import threading
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from analytic import geometry as _geometry
from analytic.params import Params
from analytic.trajectory import UNITS, Trajectory

from . import records
from . import scene
from ..provenance import collect as _collect_provenance
from ..errors import Interrupted, critical_enter, critical_leave
from .mcapfile import RowPacker, RunWriter


__all__ = ["PROFILE", "FORMAT_VERSION", "Rates", "on_sample_grid", "collect_versions", "RunLogger",
           "FINISHED_CHUNK_SIZE",
           "FINISHED_CHUNK_SPAN_S", "write_run"]


PROFILE = ""  # no MCAP profile: protobuf messages with embedded FileDescriptorSets are self-describing
FORMAT_VERSION = "1"


@dataclass(frozen=True)
class Rates:
    """How often each kind of message is written, in simulated time.

    Attributes:
        plot_hz: numeric channels; None: every sample given to the logger.
        tf_hz: /tf (and so the 3D motion; Foxglove interpolates between transforms); None:
            every sample. 50 Hz: at 100 Hz /tf was 1.6 of fig10's 15 MB (zstd).
        trace_hz: trace samples and /scene/traces_tail updates.
        trace_full_period_s: period of the complete /scene/traces republication (after a
            seek, Foxglove shows the last complete trace plus the last tail). Measured on
            run-all's three logs: 2 s 23.9 MB, 5 s 22.3, 10 s 22.2, 20 s 23.0, 40 s 24.8 (a
            complete trace grows with the run, a tail with the period).
    """

    plot_hz: float | None = 200.0
    tf_hz: float | None = 50.0
    trace_hz: float = 10.0
    trace_full_period_s: float = 10.0


def collect_versions() -> dict[str, str]:
    """The run's provenance (:func:`diffbot_mj.provenance.collect`): installed versions and the source tree's
    git commit, never that of a repository that merely encloses the installed package."""
    return _collect_provenance()


def _period_ns(hz: float | None) -> int | None:
    if hz is None:
        return None
    if not hz > 0:
        raise ValueError(f"rate {hz!r} Hz: must be > 0 (or None for every sample)")
    return max(1, int(round(1e9 / hz)))


def on_sample_grid(rates: Rates, dt: float | None) -> Rates:
    """``rates`` with the plot and /tf rates on the run's sample grid: each period a whole number of samples
    (the most samples within the period, at least one: the rule of the CSV's default stride), so that the
    messages of a channel are evenly spaced. At dt = 2 ms a 5 ms plot period picked samples 6 and 4 ms apart
    in turn, and a log read back (``diffbot identify``) was not uniform. Unchanged without ``dt``, or where a
    period is already a whole number of samples (200 Hz and 50 Hz at dt = 1 ms)."""
    if dt is None or not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        return rates

    def snap(hz: float | None) -> float | None:
        if hz is None:
            return None
        k = max(1, int(math.floor(1.0 / (hz * dt) + 1e-9)))
        on_grid = 1.0 / (k * dt)
        return hz if abs(on_grid - hz) <= 1e-9 * hz else on_grid

    return replace(rates, plot_hz=snap(rates.plot_hz), tf_hz=snap(rates.tf_hz))


def _ticks(t_ns: np.ndarray, period: int | None, last_tick: int) -> tuple[np.ndarray, int]:
    """Rows that are the first at or after a multiple of ``period`` (all rows if None)."""
    if period is None:
        return np.ones(len(t_ns), dtype=bool), last_tick
    tick = t_ns // period
    prev = np.concatenate([[last_tick], tick[:-1]])
    return tick != prev, int(tick[-1])


@dataclass
class _Robot:
    name: str
    solid: bool
    index: int
    geom: scene.Geometry
    params: Params
    columns: tuple[str, ...] | None
    groups: dict[str, tuple[str, ...]]
    meta: dict[str, str]
    rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)
    drawn: bool = True                                 # False: numbers only (no /tf, scene, traces)
    # streaming state
    last_t: float | None = None
    last_w: tuple[float, float] = (0.0, 0.0)
    phi: tuple[float, float] = (0.0, 0.0)
    # fixed at the first step (RunLogger._freeze)
    channel_groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    i_pose: list[int] = field(default_factory=list)    # x_B, y_B, alpha in the stacked row
    i_w: list[int] = field(default_factory=list)       # omega_L, omega_P (-1: absent)
    i_pts: dict[str, list[int] | None] = field(default_factory=dict)  # x_k, y_k of L, P, K, T (None: computed)
    getter: Any = None                                 # row dict -> values in column order


class RunLogger:
    """Writes one run to an MCAP file that Foxglove opens (see the module doc).

    Args:
        path: the .mcap file to write (replaced).
        params: the physical parameters of the run (geometry of the drawn robots too).
        scenario, integrator, dt: recorded in the ``diffbot.run`` metadata.
        versions: ``{name: version}``; default :func:`collect_versions`.
        mjcf_xml: the compiled MJCF (str or bytes), attached as ``model.xml``.
        meta: more ``diffbot.run`` metadata (values made strings).
        reference: robot whose differences to every other robot are logged as errors
            (``/error/<reference>_minus_<robot>``, one message per sample); None or absent: no error channels.
        rates: see :class:`Rates`.
        units: units of extra columns (default: analytic's UNITS); extras not in a group
            are logged in the group ``extra_<unit>`` of ``/<robot>/state``.
        handle_signals: finish the file on SIGINT / SIGTERM (main thread only).
        chunk_size, chunk_span_s: chunks close at this many uncompressed bytes or this
            span of simulated time, whichever comes first.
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

    How the file ends (the ``diffbot.run_end`` metadata record, the last before the
    summary): ``complete`` when the ``with`` block ends normally (unless :meth:`end`
    said otherwise), ``interrupted`` on KeyboardInterrupt, :class:`diffbot_mj.errors.Interrupted`
    or a signal caught here, ``failed`` on any other exception (reason: the exception).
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
        self._robots: dict[str, _Robot] = {}
        self._batch = max(1, int(batch))
        self._pend_t: list[float] = []
        self._frozen = False
        self._busy = False
        self._pending_signal: int | None = None
        self._old_handlers: dict[int, Any] = {}
        self._closed = False
        self._last_t_ns: int | None = None
        self._n_samples = 0
        self._p_plot = _period_ns(rates.plot_hz)
        self._p_tf = _period_ns(rates.tf_hz)
        self._p_trace = _period_ns(rates.trace_hz)
        self._p_full = max(1, int(round(rates.trace_full_period_s * 1e9)))
        # ticks counted from half a sample on: a sample a nanosecond early (simulated time summed step by step)
        # stays in its period
        self._half_ns = 0 if dt is None or not dt > 0 else int(round(dt * 1e9 / 2))
        self._tick = {"plot": -1, "tf": -1, "trace": -1}
        self._next_full = 0
        self._last_tf_ns: int | None = None
        self._last_trace_ns: int | None = None
        self._last_full_ns: int | None = None
        self._end: tuple[str, str] | None = None
        self._t_written = 0  # the latest log time written [ns]: log times never decrease in file order
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = RunWriter(self.path, chunk_size=chunk_size, chunk_span_ns=int(round(chunk_span_s * 1e9)),
                            profile=PROFILE, library=f"diffbot-mj mcaplog/{FORMAT_VERSION}", sinks=sinks)
        # metadata and the attachment first: they survive any crash (see recover)
        run = {"scenario": scenario, "integrator": integrator, "dt_s": None if dt is None else repr(float(dt)),
               "reference": reference, "time": "log time = publish time = simulated time [ns] from t = 0",
               "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "format": f"diffbot-mj mcaplog {FORMAT_VERSION}",
               **{f"rates.{k}": v for k, v in asdict(rates).items()}}
        run.update(meta or {})
        self._f.add_metadata(records.META_RUN, {k: "" if v is None else str(v) for k, v in run.items()})
        self._f.add_metadata(records.META_PARAMS, {k: repr(v) for k, v in params.as_dict().items()})
        from analytic.params import describe
        self._f.add_metadata(records.META_PARAM_UNITS, {d["name"]: d["unit"] for d in describe()})
        self._f.add_metadata(records.META_VERSIONS, dict(versions) if versions is not None else collect_versions())
        if mjcf_xml is not None:
            data = mjcf_xml.encode() if isinstance(mjcf_xml, str) else bytes(mjcf_xml)
            self._f.add_attachment("model.xml", "application/xml", data)
        from foxglove_schemas_protobuf.Log_pb2 import Log
        name, data = records.foxglove_schema(Log)
        self._ch_log = self._f.add_channel(records.LOG_TOPIC, "protobuf", self._f.add_schema(name, "protobuf", data))
        self._logmsg = Log()
        if handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old_handlers[sig] = signal.signal(sig, self._on_signal)

    # ------------------------------------------------------------- signals
    def _on_signal(self, signum, frame) -> None:
        if self._busy:
            self._pending_signal = signum
            return
        self._die(signum)

    def _die(self, signum: int) -> None:
        self._end = ("interrupted", f"{signal.Signals(signum).name} (caught by the run logger)")
        self.close()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    def _enter(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the run log is closed")
        self._busy = True
        critical_enter()          # a signal the CLI turns into Interrupted waits for _leave

    def _leave(self) -> None:
        self._busy = False
        try:
            if self._pending_signal is not None:
                sig, self._pending_signal = self._pending_signal, None
                self._die(sig)
        finally:
            critical_leave()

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
        rob = _Robot(name=name, solid=solid, index=len(self._robots), geom=scene.Geometry.from_params(p), params=p,
                     columns=tuple(columns) if columns is not None else None, groups=dict(groups or {}),
                     meta={k: str(v) for k, v in (meta or {}).items()}, drawn=drawn)
        rob.rgb = scene.robot_color(name, rob.index)
        self._robots[name] = rob
        self._enter()
        try:
            self._f.add_metadata(records.robot_meta(name), {
                "drawn": ("solid" if solid else "ghost") if drawn else "no", "params": "run" if params is None else "own",
                **({"params." + k: repr(v) for k, v in p.as_dict().items()} if params is not None else {}),
                **rob.meta})
        finally:
            self._leave()

    def _freeze(self, first_columns: Mapping[str, tuple[str, ...]]) -> None:
        """Fix every robot's columns, register schemas and channels, publish the static scene."""
        f = self._f
        self._gather: list[int] = []  # column index into the stacked (n, total) matrix, robot channels
        self._err_a: list[int] = []
        self._err_b: list[int] = []
        self._err_angle: list[bool] = []
        packer_channels: list[tuple] = []  # (channel id, group sizes[, "float"]): RowPacker
        self._offset: dict[str, int] = {}
        self._numeric: list[records.NumericChannel] = []

        def numeric_channel(topic: str, type_name: str, groups: dict[str, tuple[str, ...]],
                            meta: dict[str, str]) -> tuple:
            single = self.single_precision and self.reference in self._robots and meta.get("robot") != self.reference
            sid = f.add_schema(type_name, "protobuf", records.grouped_schema(type_name, groups, single))
            units = {g: tuple(self.units.get(c, "") for c in cs) for g, cs in groups.items()}
            cid = f.add_channel(topic, "protobuf", sid, {
                **meta, "groups": " ".join(groups),
                **{f"fields.{g}": " ".join(cs) for g, cs in groups.items()},
                **{f"units.{g}": " ".join(u) for g, u in units.items()}})
            self._numeric.append(records.NumericChannel(topic, type_name, dict(groups), units))
            return (cid, tuple(len(cs) for cs in groups.values())) + (("float",) if single else ())

        col0 = 0
        for rob in self._robots.values():
            if rob.columns is None:
                rob.columns = tuple(first_columns[rob.name])
            self._offset[rob.name] = col0
            col0 += len(rob.columns)
        self._width = col0
        err_channels = []
        self._err_map: dict[tuple[str, str], int] = {}  # (robot, column) -> position among the error values
        for rob in self._robots.values():
            cols = rob.columns
            used: set[str] = {"t"}
            groups = dict(records.GROUPS)
            groups.update(rob.groups)
            rob_groups = {}
            for suffix, wanted in groups.items():
                present = tuple(c for c in wanted if c in cols)
                if present:
                    rob_groups[records.ident(suffix)] = present
                    used.update(present)
            by_unit: dict[str, list[str]] = {}
            for c in cols:
                if c not in used:
                    by_unit.setdefault(records.unit_slug(self.units.get(c, "1")), []).append(c)
            for slug, cs in by_unit.items():
                rob_groups[f"extra_{slug}"] = tuple(cs)
            rob.channel_groups = rob_groups
            packer_channels.append(numeric_channel(records.state_topic(rob.name), "diffbot_mj." + records.ident(f"state_{rob.name}"),
                                                   rob_groups, {"robot": rob.name}))
            self._gather += [self._offset[rob.name] + cols.index(c) for cs in rob_groups.values() for c in cs]
        ref = self._robots.get(self.reference) if self.reference else None
        if ref is not None:
            for rob in self._robots.values():
                if rob is ref:
                    continue
                err_groups = {}
                for suffix in records.ERROR_GROUPS + tuple(records.ident(g) for g in ref.groups):
                    a_fields = ref.channel_groups.get(suffix, ())
                    b_fields = rob.channel_groups.get(suffix, ())
                    present = tuple(c for c in a_fields if c in b_fields)
                    if present:
                        err_groups[suffix] = present
                if not err_groups:
                    continue
                err_channels.append(numeric_channel(records.error_topic(ref.name, rob.name),
                                                    "diffbot_mj." + records.ident(f"error_{ref.name}_minus_{rob.name}"),
                                                    err_groups, {"error": f"{ref.name} - {rob.name}"}))
                for present in err_groups.values():
                    for c in present:
                        self._err_map[(rob.name, c)] = len(self._err_a) + present.index(c)
                    self._err_a += [self._offset[ref.name] + ref.columns.index(c) for c in present]
                    self._err_b += [self._offset[rob.name] + rob.columns.index(c) for c in present]
                    self._err_angle += [c in records.ANGLES for c in present]
        self._packer = RowPacker(packer_channels + err_channels)
        self._gather_a = np.asarray(self._gather, dtype=np.intp)
        self._err_a_a = np.asarray(self._err_a, dtype=np.intp)
        self._err_b_a = np.asarray(self._err_b, dtype=np.intp)
        self._err_angle_a = np.asarray(self._err_angle, dtype=bool)
        # Foxglove channels
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        tf_name, tf_data = records.foxglove_schema(FrameTransforms)
        su_name, su_data = records.foxglove_schema(SceneUpdate)
        tf_sid = f.add_schema(tf_name, "protobuf", tf_data)
        su_sid = f.add_schema(su_name, "protobuf", su_data)
        self._ch_tf = f.add_channel(records.TF_TOPIC, "protobuf", tf_sid)
        self._ch_scene = f.add_channel(records.SCENE_TOPIC, "protobuf", su_sid)
        self._ch_trace = f.add_channel(records.TRACE_TOPIC, "protobuf", su_sid)
        self._ch_tail = f.add_channel(records.TRACE_TAIL_TOPIC, "protobuf", su_sid)
        # point columns for traces and wheel speeds
        for rob in self._robots.values():
            c = rob.columns
            o = self._offset[rob.name]
            rob.getter = operator.itemgetter(*c) if len(c) > 1 else (lambda row, _c=c: tuple(row[k] for k in _c))
            if not rob.drawn:
                continue
            need = ("x_B", "y_B", "alpha")
            missing = [n for n in need if n not in c]
            if missing:
                raise ValueError(f"robot {rob.name!r} has no column(s) {missing}: the pose is needed for /tf")
            rob.i_pose = [o + c.index(n) for n in need]
            rob.i_w = [o + c.index(n) if n in c else -1 for n in ("omega_L", "omega_P")]
            rob.i_pts = {k: ([o + c.index(f"x_{k}"), o + c.index(f"y_{k}")]
                             if f"x_{k}" in c and f"y_{k}" in c else None) for k in scene.TRACE_POINTS}
        self._tfmsg = scene.TransformsMessage([(r.name, r.geom) for r in self._drawn()])
        self._traces = scene.Traces([(r.name, r.rgb, r.solid, 1e-3 * r.index) for r in self._drawn()])
        self._pend_X = np.empty((self._batch, self._width))
        self._pend_t: list[float] = []
        self._pend_err: list = []
        self._frozen = True
        self._channel_ids = packer_channels + err_channels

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
            for rob in self._robots.values():
                row = rows[rob.name]
                o = self._offset[rob.name]
                if isinstance(row, dict):
                    try:
                        X[i, o:o + len(rob.columns)] = rob.getter(row)
                    except KeyError:
                        X[i, o:o + len(rob.columns)] = [row.get(c, math.nan) for c in rob.columns]
                elif isinstance(row, Mapping):
                    X[i, o:o + len(rob.columns)] = [row.get(c, math.nan) for c in rob.columns]
                else:
                    X[i, o:o + len(rob.columns)] = row
            if errors:
                for robot, vals in errors.items():
                    for c in vals:
                        if (robot, c) not in self._err_map:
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
            X = np.full((len(t), self._width), math.nan)
            for rob in self._robots.values():
                d = data[rob.name]
                o = self._offset[rob.name]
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
        t_tick = t_ns + self._half_ns
        plot_sel, self._tick["plot"] = _ticks(t_tick, self._p_plot, self._tick["plot"])
        tf_sel, self._tick["tf"] = _ticks(t_tick, self._p_tf, self._tick["tf"])
        tr_sel, self._tick["trace"] = _ticks(t_tick, self._p_trace, self._tick["trace"])
        if self._n_samples == 0:
            tf_sel[0] = tr_sel[0] = True
            self._write_static(int(t_ns[0]))
        # wheel angles at every row (trapezoid, carried across calls)
        phis = {}
        for rob in self._drawn():
            w = np.stack([X[:, i] if i >= 0 else np.zeros(n) for i in rob.i_w], axis=1) / rob.params.p_G
            w = np.nan_to_num(w)
            tt = t
            if rob.last_t is not None:
                tt = np.concatenate([[rob.last_t], t])
                w = np.concatenate([[rob.last_w], w])
                phi0 = np.asarray(rob.phi)
            else:
                phi0 = np.zeros(2)
            inc = 0.5 * (w[1:] + w[:-1]) * np.diff(tt)[:, None]
            # sequential sums from the carried angle: the same numbers however the samples are batched
            ph = np.cumsum(np.concatenate([phi0[None, :], inc]), axis=0)
            if rob.last_t is not None:
                ph = ph[1:]
            phis[rob.name] = ph
            rob.last_t, rob.last_w, rob.phi = float(t[-1]), tuple(w[-1]), tuple(ph[-1])
        # numeric values of the selected rows
        rows = np.flatnonzero(plot_sel)
        if len(rows):
            Xs = X[rows]
            err = Xs[:, self._err_a_a] - Xs[:, self._err_b_a]
            if self._err_angle_a.any():
                e = err[:, self._err_angle_a]
                err[:, self._err_angle_a] = (e + math.pi) % (2 * math.pi) - math.pi
            for i, e in errors:  # explicit errors of row i, if row i is logged
                j = int(np.searchsorted(rows, i))
                if j < len(rows) and rows[j] == i:
                    for (robot, vals) in e.items():
                        for c, v in vals.items():
                            err[j, self._err_map[(robot, c)]] = v
            V = np.concatenate([Xs[:, self._gather_a], err], axis=1)
            packed = self._packer.pack(t_ns[rows].astype(np.uint64), V)
        events = np.flatnonzero(tf_sel | tr_sel)
        start = 0  # position in `rows`
        for e in events:
            stop = np.searchsorted(rows, e, side="right")
            if stop > start:
                self._f.add_rows(t_ns[rows[start:stop]], packed[start:stop], self._packer)
                start = stop
            te = int(t_ns[e])
            if tf_sel[e]:
                self._write_tf(te, X[e], {k: v[e] for k, v in phis.items()})
            if tr_sel[e]:
                self._write_traces(te, X[e])
        if start < len(rows):
            self._f.add_rows(t_ns[rows[start:]], packed[start:], self._packer)
        self._last_t_ns = int(t_ns[-1])
        self._t_written = max(self._t_written, self._last_t_ns)
        self._last_X = X[-1].copy()
        self._last_phi = {k: v[-1] for k, v in phis.items()}
        self._n_samples += n

    def _drawn(self) -> list[_Robot]:
        return [r for r in self._robots.values() if r.drawn]

    def _write_static(self, t_ns: int) -> None:
        ents = []
        for rob in self._drawn():
            ents += scene.robot_entities(rob.name, rob.geom, rob.rgb, rob.solid, t_ns)
        self._f.add_message(self._ch_scene, t_ns, scene.scene_update(ents).SerializeToString())

    def _write_tf(self, t_ns: int, x: np.ndarray, phis: Mapping[str, np.ndarray]) -> None:
        poses = {}
        for rob in self._drawn():
            xb, yb, a = (float(x[i]) for i in rob.i_pose)
            if not (math.isfinite(xb) and math.isfinite(yb) and math.isfinite(a)):
                continue  # no pose in this row: the previous transform stays
            ph = phis[rob.name]
            poses[rob.name] = (xb, yb, a, float(ph[0]), float(ph[1]))
        self._f.add_message(self._ch_tf, t_ns, self._tfmsg.serialize(t_ns, poses))
        self._last_tf_ns = t_ns

    def _points(self, rob: _Robot, x: np.ndarray) -> dict[str, tuple[float, float]]:
        xb, yb, a = (float(x[i]) for i in rob.i_pose)
        out = {}
        computed = None
        for k, idx in rob.i_pts.items():
            if idx is not None:
                out[k] = (float(x[idx[0]]), float(x[idx[1]]))
            else:
                if computed is None:
                    computed = _geometry.contact_points(rob.params, np.array([xb]), np.array([yb]), np.array([a]))
                out[k] = (float(computed[k][0, 0]), float(computed[k][0, 1]))
        return out

    def _write_traces(self, t_ns: int, x: np.ndarray) -> None:
        for rob in self._drawn():
            pts = self._points(rob, x)
            if all(math.isfinite(v) for xy in pts.values() for v in xy):
                self._traces.add(rob.index, pts)
        if t_ns >= self._next_full:
            self._write_full_trace(t_ns)
            self._next_full = (t_ns // self._p_full + 1) * self._p_full
        self._write_tail(t_ns)
        self._last_trace_ns = t_ns

    def _write_full_trace(self, t_ns: int) -> None:
        self._f.add_message(self._ch_trace, t_ns, self._traces.full_bytes(t_ns))
        self._last_full_ns = t_ns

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
        self._busy = True
        err: BaseException | None = None
        try:
            try:
                if self._frozen:
                    self._flush_pending()
                if self._frozen and self._last_t_ns is not None:
                    # the last state is stamped at the last sample, or later if a log message came later
                    t = max(self._last_t_ns, self._t_written)
                    if self._last_tf_ns != t:
                        self._write_tf(t, self._last_X, self._last_phi)
                    if self._last_trace_ns != t:
                        self._write_traces(t, self._last_X)
                    if self._last_full_ns != t:
                        # the complete trace at the very end, so that the last frame shows everything
                        self._write_full_trace(t)
                        self._write_tail(t)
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
            self._busy = False
            self._restore_signals()
        if err is not None:
            raise err

    def _restore_signals(self) -> None:
        for sig, old in self._old_handlers.items():
            try:
                signal.signal(sig, old)
            except (ValueError, TypeError):
                pass
        self._old_handlers.clear()

    def _write_tail(self, t_ns: int) -> None:
        self._f.add_message(self._ch_tail, t_ns, self._traces.tail_bytes(t_ns))

    def abandon(self) -> None:
        """Stop without finishing the file (what a crash leaves; for tests of :func:`recover`)."""
        self._f.abandon()
        self._closed = True
        self._restore_signals()

    def __enter__(self) -> "RunLogger":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None and not self._closed:
            if isinstance(exc, (KeyboardInterrupt, Interrupted)):
                self._end = ("interrupted", str(exc) or type(exc).__name__)
            else:
                self._end = ("failed", f"{type(exc).__name__}: {exc}")
        self.close()


#: chunking of a finished run (:func:`write_run`; see its doc for the measurement)
FINISHED_CHUNK_SIZE = 4 << 20
FINISHED_CHUNK_SPAN_S = 4.0


def write_run(path, trajectories: Mapping[str, Trajectory], params: Params, meta: Mapping[str, Any] | None = None,
              mjcf_xml: str | bytes | None = None, *, rates: Rates = Rates(), reference: str | None = None,
              solid: tuple[str, ...] | None = None, versions: Mapping[str, str] | None = None,
              run_end: tuple[str, str] | None = None, sinks: tuple = (), handle_signals: bool = True,
              chunk_size: int = FINISHED_CHUNK_SIZE, chunk_span_s: float = FINISHED_CHUNK_SPAN_S,
              single_precision: bool = True, units: Mapping[str, str] | None = None,
              groups: Mapping[str, Mapping[str, tuple[str, ...]]] | None = None,
              numbers_only: tuple[str, ...] = ()) -> Path:
    """Write a finished run: ``{robot: Trajectory}`` (e.g. ``mujoco``, ``paper``, ``rigid``).

    ``run_end``: ``(status, reason)`` for the ``diffbot.run_end`` record (see
    :meth:`RunLogger.end`; default ``complete``, or ``failed`` if writing raises).
    ``sinks``, ``handle_signals``, ``single_precision``, ``units``: as for :class:`RunLogger`; ``groups``: per
    robot, its further groups (:meth:`RunLogger.add_robot`); ``numbers_only``: robots logged as numbers only
    (``drawn=False``, after the others). ``chunk_size``, ``chunk_span_s``: as
    there, but 4 MB / 4 s by default: a finished run is written at once (no simulated second
    waits for the disk), and the longer chunks compress better (run-all's three logs: 21.0 MB
    at 1 s, 20.1 MB at 4 s, 19.9 MB at 16 s, measured all in double).

    ``meta`` may carry ``scenario``, ``integrator``, ``dt``, ``versions`` (used as such) and
    anything else (recorded in the run metadata). The reference for the error channels is
    ``reference``, else ``mujoco`` if present, else none. Solid robots: ``solid``, else the
    reference (or the first robot if there is none).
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
