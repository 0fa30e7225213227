"""What a run log holds, in a few lines (``diffbot info FILE.mcap``).

Read from the file's summary, its metadata and its message records (not decoded): the channels with
their schema, message count and time range, the run's settings and parameters, how the run ended, the
provenance, and how to open it in Foxglove. A log written under the old metadata names reads the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UsageError, regular_input
from . import _records as records


__all__ = ["LogInfo", "ChannelInfo", "log_info", "format_info"]


@dataclass(frozen=True)
class ChannelInfo:
    """One channel: topic, schema name, messages, first and last log time [s] (None without messages).

    Attributes:
        topic: the channel's topic.
        schema: its schema's name.
        messages: its message count.
        t_first_s: its first message's log time [s]; None without messages.
        t_last_s: its last message's log time [s]; None without messages.
    """

    topic: str
    schema: str
    messages: int
    t_first_s: float | None
    t_last_s: float | None


@dataclass(frozen=True)
class LogInfo:
    """A log's summary (see the module doc); ``metadata`` under the ``diffbot.*`` names.

    Attributes:
        path: the MCAP file.
        size_bytes: its size [bytes].
        channels: its channels.
        metadata: record name -> {key: value}, under the ``diffbot.*`` names.
        attachments: the attachments' names.
        t_start_s: the first message's log time [s]; None without messages.
        t_end_s: the last message's log time [s]; None without messages.
    """

    path: Path
    size_bytes: int
    channels: tuple[ChannelInfo, ...]
    metadata: dict = field(default_factory=dict)
    attachments: tuple[str, ...] = ()
    t_start_s: float | None = None
    t_end_s: float | None = None

    @property
    def run_end(self) -> dict[str, str]:
        return dict(self.metadata.get(records.RUN_END, {}))

    @property
    def messages(self) -> int:
        return sum(c.messages for c in self.channels)


def log_info(path) -> LogInfo:
    """Summarise the MCAP at ``path`` from its summary and metadata (for ``diffbot info``).

    Args:
        path: the .mcap file.

    Returns:
        The log's summary (``LogInfo``): size, channels with their message counts and time ranges, metadata.

    Raises:
        UsageError: (exit 2) not a file, not an MCAP file, or one without a summary (cut short: ``diffbot recover``
            names what it can restore), naming the file.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = regular_input(path, "FILE", "a run's .mcap, e.g. OUT/run.mcap")
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None:
                raise UsageError(f"FILE {str(path)!r}: the MCAP has no summary (cut short?); "
                                 f"'diffbot recover {path} fixed.mcap' restores its complete chunks")
            meta = records.MetadataView({m.name: dict(m.metadata) for m in reader.iter_metadata()})
            attachments = tuple(a.name for a in reader.iter_attachments())
            first: dict[int, int] = {}
            last: dict[int, int] = {}
            counts: dict[int, int] = {}
            for _, ch, msg in reader.iter_messages(log_time_order=False):
                cid = ch.id
                counts[cid] = counts.get(cid, 0) + 1
                if cid not in first or msg.log_time < first[cid]:
                    first[cid] = msg.log_time
                if cid not in last or msg.log_time > last[cid]:
                    last[cid] = msg.log_time
    except UsageError:
        raise
    except (McapError, ValueError, EOFError, KeyError, OSError) as e:
        raise UsageError(f"FILE {str(path)!r}: not a readable MCAP file ({type(e).__name__}: {e}); a cut-short "
                         "log can be repaired with 'diffbot recover'") from None
    chans = []
    for ch in sorted(summary.channels.values(), key=lambda c: c.id):
        sc = summary.schemas.get(ch.schema_id)
        n = counts.get(ch.id, 0)
        chans.append(ChannelInfo(ch.topic, sc.name if sc is not None else "(no schema)", n,
                                 first[ch.id] * 1e-9 if n else None, last[ch.id] * 1e-9 if n else None))
    st = summary.statistics
    has = st is not None and st.message_count > 0
    return LogInfo(path, path.stat().st_size, tuple(chans), dict(meta), attachments,
                   st.message_start_time * 1e-9 if has else None, st.message_end_time * 1e-9 if has else None)


def _t(x: float | None) -> str:
    return "-" if x is None else f"{x:.6g}"


def format_info(info: LogInfo, layout: Path | None = None) -> str:
    """The text ``diffbot info`` prints: settings, channels, parameters, run end, provenance, how to open it.

    Args:
        info: the log's summary (:func:`log_info`).
        layout: the Foxglove layout file written for it, named in "open it"; None: the text says how to
            write one.

    Returns:
        The lines, joined by newlines (no newline at the end).
    """
    m = info.metadata
    run = m.get(records.META_RUN, {})
    end = info.run_end
    lines = [f"{info.path}: {info.size_bytes / 1e6:.3g} MB, {info.messages} messages on {len(info.channels)} "
             f"channels, log time {_t(info.t_start_s)} .. {_t(info.t_end_s)} s (simulated time)"]
    if run:
        lines.append("run: " + ", ".join(f"{k} {v}" for k, v in run.items() if v != ""))
    robots = [k[len(records.ROBOT_META_PREFIX):] for k in m if k.startswith(records.ROBOT_META_PREFIX)]
    if robots:
        lines.append("robots: " + ", ".join(
            f"{r} ({m[records.robot_meta(r)].get('drawn', '?')})" for r in robots))
    if end:
        extra = {k: v for k, v in end.items() if k not in ("status", "reason", "t_end_s")}
        lines.append(f"run_end: {end.get('status', '?')} at t = {end.get('t_end_s', '?')} s"
                     + (f": {end['reason']}" if end.get("reason") else "")
                     + ("".join(f"; {k} {v}" for k, v in extra.items())))
    else:
        lines.append("run_end: none (the file does not say how the run ended)")
    width = max((len(c.topic) for c in info.channels), default=5)
    swidth = max((len(c.schema) for c in info.channels), default=6)
    lines += ["", f"  {'channel'.ljust(width)}  {'schema'.ljust(swidth)}  {'messages':>8}  time range [s]"]
    for c in info.channels:
        lines.append(f"  {c.topic.ljust(width)}  {c.schema.ljust(swidth)}  {c.messages:>8}  "
                     f"{_t(c.t_first_s)} .. {_t(c.t_last_s)}")
    params = m.get(records.META_PARAMS, {})
    if params:
        units = m.get(records.META_PARAM_UNITS, {})
        lines += ["", "parameters (SI): " + ", ".join(
            f"{k} = {v}" + (f" {units[k]}" if units.get(k) not in (None, "", "1") else "") for k, v in params.items())]
    ver = m.get(records.META_VERSIONS, {})
    if ver:
        lines.append("written by: " + ", ".join(f"{k} {v}" for k, v in ver.items()))
    if info.attachments:
        lines.append("attachments: " + ", ".join(info.attachments))
    lines += ["", "open it: Foxglove (app.foxglove.dev or the desktop app) -> Open local file -> this file; then "
                  "Layouts -> Import from file -> "
                  + (str(layout) if layout is not None else
                     f"a layout built from this log ('diffbot info {info.path} --layout layout.json' writes one)")]
    return "\n".join(lines)
