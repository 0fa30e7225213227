"""Watch a run live in Foxglove: the run log's channels on foxglove-sdk's WebSocket server.

:class:`LiveSink` is a sink of the MCAP run log (:class:`diffbot_mj.mcaplog.mcapfile.Sink`):
every schema, channel and message the file gets is also published on a foxglove-sdk
WebSocket server (the same topics, schemas and message bytes, log time = simulated time),
paced so that simulated time passes at ``speed`` times real time. Foxglove connects with
**Open connection -> Foxglove WebSocket**, ``ws://127.0.0.1:8765``.

The pacing waits in the writer, i.e. it slows the simulation down to the stream: the
MCAP file is written exactly as without it. A simulation slower than ``speed`` times real
time is streamed as fast as it runs (:attr:`LiveSink.stats` says what was reached). A
SIGINT or SIGTERM that arrives while the writer waits ends the pacing at once, so that
the run finishes its log and ends (exit 128 + N) without waiting for the stream.

Messages published once (the robots' scene at t = 0, the complete traces) are published
again to a client that subscribes later, so a Foxglove that connects mid-run still draws
the robots.

foxglove-sdk is an optional dependency (``pip install 'diffbot-mj[live]'``); nothing else
in the package imports it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import UsageError
from .mcaplog.mcapfile import MESSAGE_HEAD, RowPacker
from .mcaplog.records import SCENE_TOPIC, TRACE_TOPIC


__all__ = ["DEFAULT_PORT", "DEFAULT_HOST", "LiveSink", "LiveStats", "check_port", "check_speed"]


DEFAULT_PORT = 8765          # Foxglove's default connection string
DEFAULT_HOST = "127.0.0.1"   # loopback: nothing outside this machine can connect
#: topics whose last message a late subscriber gets at once (published once, or seldom)
LATCHED = (SCENE_TOPIC, TRACE_TOPIC)
#: longest single wait of the pacing [s]: how late a pending signal is seen at worst
_WAIT_SLICE_S = 0.05
#: after the last message, how long the server stays up so clients receive what is queued [s]
#: (loopback delivers the queue in milliseconds; this is the margin for a busy machine)
_DRAIN_S = 0.5

log = logging.getLogger(__name__)


def check_speed(speed: float, option: str = "--speed") -> float:
    """``speed`` if it is a finite number > 0 (times real time), else :class:`UsageError` naming ``option``."""
    try:
        x = float(speed)
    except (TypeError, ValueError):
        raise UsageError(f"{option} = {speed!r}: must be a number > 0 (times real time, e.g. {option} 2)") from None
    if not (math.isfinite(x) and x > 0):
        raise UsageError(f"{option} = {speed!r}: must be a finite number > 0 (times real time; 1 = real time, "
                         f"e.g. {option} 2 or {option} 0.5)")
    return x


def check_port(port: int, option: str = "--live") -> int:
    """``port`` if it is a TCP port 0..65535 (0: any free port), else :class:`UsageError` naming ``option``."""
    if not (isinstance(port, int) and 0 <= port <= 65535):
        raise UsageError(f"{option} = {port!r}: must be a TCP port 0..65535 (0: any free port; default "
                         f"{DEFAULT_PORT})")
    return port


def _signal_pending() -> bool:
    """Whether the CLI holds a SIGINT/SIGTERM until the logger's critical section ends.

    The pacing waits inside that section (the logger is between a batch and its index
    entries); it must give up then, or the signal would wait for the whole stream.
    """
    from . import errors

    return errors.signal_pending()


@dataclass(frozen=True)
class LiveStats:
    """What a live stream did.

    Attributes:
        messages: messages published (to subscribed clients or not).
        sim_s: simulated time streamed [s] (last log time - first).
        wall_s: wall time from the first message to the last [s].
        speed: the pacing asked for (times real time).
        paced: False if a signal ended the pacing early.
    """

    messages: int
    sim_s: float
    wall_s: float
    speed: float
    paced: bool

    @property
    def reached(self) -> float:
        """Simulated seconds per wall second actually reached (nan for an instant stream)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


class LiveSink:
    """The run log's channels on a foxglove-sdk WebSocket server (see the module doc).

    A context manager: the server listens from construction until :meth:`close`.

    Args:
        port: TCP port (0: any free one; :attr:`port` says which).
        host: address to listen on; the default (loopback) admits only this machine.
        speed: simulated seconds per wall-clock second (finite, > 0).
        name: the server's name, shown by Foxglove.

    Raises:
        UsageError: a bad speed or port, or the address cannot be listened on (busy port,
            unknown host), naming ``--live`` / ``--live-host``.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, speed: float = 1.0,
                 name: str = "diffbot-mj") -> None:
        try:
            import foxglove
        except ImportError:
            raise UsageError("--live needs foxglove-sdk, which is not installed: pip install 'diffbot-mj[live]'"
                             ) from None
        self.speed = check_speed(speed)
        check_port(port)
        self.host = host
        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._late: set[int] = set()        # channel ids a client subscribed to since the last message
        self._lock = threading.Lock()
        sink = self

        class _Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:      # the server's thread
                with sink._lock:
                    sink._late.add(int(channel.id))

        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx,
                                                 server_listener=_Listener())
        except RuntimeError as e:
            why = str(e).replace("FoxgloveError: ", "")
            raise UsageError(f"--live {port} --live-host {host}: cannot listen there ({why}); choose a free port "
                             f"(--live PORT, 0..65535, 0: any free one) or an address of this machine "
                             f"(--live-host, default {DEFAULT_HOST})") from None
        self.port = int(self._server.port)
        self._schemas: dict[int, object] = {}
        self._channels: dict[int, object] = {}
        self._by_fg_id: dict[int, int] = {}     # foxglove channel id -> MCAP channel id
        self._last: dict[int, tuple[int, bytes]] = {}   # latched channels: last (log time, payload)
        self._latched: set[int] = set()
        self._t0_ns: int | None = None
        self._wall0 = 0.0
        self._wall_last = 0.0
        self._t_last = 0
        self._n = 0
        self._paced = True
        self._closed = False
        log.info("live: streaming on %s at %g times real time", self.url, self.speed)

    @property
    def url(self) -> str:
        """What Foxglove's Open connection -> Foxglove WebSocket takes."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def stats(self) -> LiveStats:
        t0 = self._t0_ns if self._t0_ns is not None else self._t_last
        return LiveStats(messages=self._n, sim_s=(self._t_last - t0) * 1e-9,
                         wall_s=max(0.0, self._wall_last - self._wall0), speed=self.speed, paced=self._paced)

    # ------------------------------------------------------------- Sink
    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        self._schemas[schema_id] = self._fg.Schema(name=name, encoding=encoding, data=bytes(data))

    def add_channel(self, channel_id: int, topic: str, message_encoding: str, schema_id: int,
                    metadata: Mapping[str, str]) -> None:
        ch = self._fg.Channel(topic, schema=self._schemas.get(schema_id), message_encoding=message_encoding,
                              context=self._ctx, metadata={str(k): str(v) for k, v in metadata.items()})
        self._channels[channel_id] = ch
        self._by_fg_id[int(ch.id())] = channel_id
        if topic in LATCHED:
            self._latched.add(channel_id)

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        self._pace(int(log_time))
        self._publish(channel_id, int(log_time), bytes(data))

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: RowPacker) -> None:
        chans = [self._channels[c] for c in packer.channel_ids]
        # only the channels someone listens to are cut out of the rows (checked once per batch)
        live = [(ch, a + MESSAGE_HEAD.size, b) for ch, a, b in zip(chans, packer.msg_offsets, packer.msg_ends)
                if ch.has_sinks()]
        if not live:          # nobody listens to these rows: the other messages (/tf at 100 Hz) pace the run
            self._pace(int(log_times[-1]))
            self._n += len(chans) * len(log_times)
            return
        for k in range(len(log_times)):
            t = int(log_times[k])
            self._pace(t)
            row = rows[k]
            for ch, a, b in live:
                ch.log(row[a:b].tobytes(), log_time=t)
            self._n += len(chans)

    def finish(self) -> None:
        """The file is finished; the server stays up until :meth:`close`."""

    # ------------------------------------------------------------- internals
    def _publish(self, channel_id: int, t: int, data: bytes) -> None:
        self._channels[channel_id].log(data, log_time=t)
        if channel_id in self._latched:
            self._last[channel_id] = (t, data)
        self._n += 1

    def _resend_latched(self, t: int) -> None:
        if not self._late:
            return
        with self._lock:
            late, self._late = self._late, set()
        for fid in late:
            cid = self._by_fg_id.get(fid)
            if cid in self._last:
                # to every subscriber: a scene update replaces entities by id, so the others see no change
                self._channels[cid].log(self._last[cid][1], log_time=t)

    def _pace(self, t_ns: int) -> None:
        now = time.monotonic()
        if self._t0_ns is None:
            self._t0_ns, self._wall0 = t_ns, now
        self._t_last = max(self._t_last, t_ns)
        if self._paced:
            due = self._wall0 + (t_ns - self._t0_ns) * 1e-9 / self.speed
            while (wait := due - now) > 0:
                if _signal_pending():
                    self._paced = False
                    log.info("live: a signal arrived; streaming the rest unpaced")
                    break
                time.sleep(min(wait, _WAIT_SLICE_S))
                now = time.monotonic()
        if self._late:
            self._resend_latched(t_ns)
        self._wall_last = now

    # ------------------------------------------------------------- lifetime
    def close(self) -> None:
        """Give clients the queued messages, then stop the server (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._n:
                time.sleep(_DRAIN_S)
            s = self.stats
            log.info("live: %d messages, %.3g s simulated in %.3g s (%.3g times real time; asked %g)%s",
                     s.messages, s.sim_s, s.wall_s, s.reached, s.speed, "" if s.paced else ", pacing ended by a signal")
        finally:
            self._server.stop()

    def __enter__(self) -> "LiveSink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
