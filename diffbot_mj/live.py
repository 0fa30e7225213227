"""Watch a run live in Foxglove: the run log's channels on foxglove-sdk's WebSocket server.

:class:`LiveSink` is a sink of the MCAP run log (:class:`diffbot_mj.mcaplog._mcapfile.Sink`):
every schema, channel and message the file gets is also published on a foxglove-sdk
WebSocket server (the same topics, schemas and message bytes, log time = simulated time),
paced so that simulated time passes at ``speed`` times real time. Foxglove connects with
**Open connection -> Foxglove WebSocket**, ``ws://127.0.0.1:8765``.

The pacing waits in the writer, i.e. it slows the simulation down to the stream: the
MCAP file is written exactly as without it. A simulation slower than ``speed`` times real
time is streamed as fast as it runs (:attr:`LiveSink.stats` says what was reached). A
SIGINT or SIGTERM that arrives while the writer waits ends the pacing at once, so that
the run finishes its log and ends (exit 128 + N) without waiting for the stream.

No client can connect before every channel exists: the port is reserved (bound, not listening)
when the sink is made, so a busy port or an unknown address is an error before anything runs,
and the server starts listening at the run log's first sample, when the logger has made all of
its channels (a connection attempt before that is refused; Foxglove retries). With ``wait_s``
(``--live-wait [SECONDS]``) the run then waits until a client has subscribed.

A client that subscribes later gets, at once and to it alone, the last message of each channel
it subscribed to (the robots' scene, the complete traces, the latest state, transform and log
line), stamped with the current log time. foxglove-sdk's own log lines go through this
project's logging (``diffbot: live: foxglove-sdk: ...``), not bare onto stderr.

foxglove-sdk is an optional dependency (``pip install 'diffbot-mj[live]'``); nothing else
in the package imports it.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import UsageError
from .mcaplog import LOG_TOPIC, RowPacker
from . import errors


__all__ = ["DEFAULT_PORT", "DEFAULT_HOST", "LiveSink", "LiveStats", "check_port", "check_speed", "check_wait"]


DEFAULT_PORT = 8765          # Foxglove's default connection string
DEFAULT_HOST = "127.0.0.1"   # loopback: nothing outside this machine can connect
#: longest single wait of the pacing [s]: how late a pending signal is seen at worst
_WAIT_SLICE_S = 0.05
#: after the last message, how long the server stays up so clients receive what is queued [s]
#: (loopback delivers the queue in milliseconds; this is the margin for a busy machine)
_DRAIN_S = 0.5
#: messages queued per client before foxglove-sdk drops the oldest (its default, 1024, is 0.5 s of this
#: log's 2 000 messages per simulated second at 1x: a client busy for a moment lost messages)
_BACKLOG = 1 << 16
#: --live-wait: a client's subscriptions come in one burst; the wait ends this long after its last one [s]
_SETTLE_S = 0.3

log = logging.getLogger(__name__)


def check_speed(speed: float, option: str = "--speed") -> float:
    """``speed`` if it is a finite number > 0 (times real time), else :class:`UsageError` naming ``option``.

    Args:
        speed: the playback speed, times real time (1: real time).
        option: the option's name, for the message.

    Returns:
        The speed as a float.

    Raises:
        UsageError: not a number, or not finite and > 0.
    """
    try:
        x = float(speed)
    except (TypeError, ValueError):
        raise UsageError(f"{option} = {speed!r}: must be a number > 0 (times real time, e.g. {option} 2)") from None
    if not (math.isfinite(x) and x > 0):
        raise UsageError(f"{option} = {speed!r}: must be a finite number > 0 (times real time; 1 = real time, "
                         f"e.g. {option} 2 or {option} 0.5)")
    return x


def check_port(port: int, option: str = "--live") -> int:
    """``port`` if it is a TCP port 0..65535 (0: any free port), else :class:`UsageError` naming ``option``.

    Args:
        port: the TCP port (an int).
        option: the option's name, for the message.

    Returns:
        The port.

    Raises:
        UsageError: not an int in 0..65535.
    """
    if not (isinstance(port, int) and 0 <= port <= 65535):
        raise UsageError(f"{option} = {port!r}: must be a TCP port 0..65535 (0: any free port; default "
                         f"{DEFAULT_PORT})")
    return port


def check_wait(wait_s, option: str = "--live-wait") -> float | None:
    """``wait_s`` [s] if None (no wait), ``inf`` (until a client comes) or finite > 0, else :class:`UsageError`.

    Args:
        wait_s: how long to wait for a client [s]; None: no wait; ``inf``: until one subscribes.
        option: the option's name, for the message.

    Returns:
        The wait [s] as a float, or None.

    Raises:
        UsageError: not a number, NaN, or not > 0.
    """
    if wait_s is None:
        return None
    try:
        x = float(wait_s)
    except (TypeError, ValueError):
        raise UsageError(f"{option} = {wait_s!r}: must be a number of seconds > 0 (or {option} alone: until a "
                         "client subscribes)") from None
    if math.isnan(x) or not x > 0:
        raise UsageError(f"{option} = {wait_s!r}: must be a number of seconds > 0 (or {option} alone: until a "
                         f"client subscribes; e.g. {option} 30)")
    return x


class _ToProjectLog(logging.Handler):
    """foxglove-sdk's Python loggers (``foxglove.*``) into this module's logger, named as the SDK's."""

    def emit(self, record: logging.LogRecord) -> None:
        log.log(record.levelno, "live: foxglove-sdk: %s", record.getMessage())


def _route_sdk_logging() -> None:
    fox = logging.getLogger("foxglove")
    if not any(isinstance(h, _ToProjectLog) for h in fox.handlers):
        fox.addHandler(_ToProjectLog())
    fox.propagate = False           # not to Python's last-resort handler (bare lines on stderr)
    fox.setLevel(logging.DEBUG if log.isEnabledFor(logging.DEBUG) else logging.WARNING)


def _reserve(host: str, port: int, where: str):
    """A socket bound to (host, port), not listening: the port is ours, connections are refused."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise UsageError(f"{where}: cannot listen there ({e}); choose an address of this machine (--live-host, "
                         f"default {DEFAULT_HOST})") from None
    fam, _, _, _, addr = infos[0]
    s = socket.socket(fam, socket.SOCK_STREAM)
    try:
        s.bind(addr)
    except OSError as e:
        s.close()
        raise UsageError(f"{where}: cannot listen there ({e.strerror or e}); choose a free port (--live PORT, "
                         f"0..65535, 0: any free one) or an address of this machine (--live-host, default "
                         f"{DEFAULT_HOST})") from None
    return s


def _signal_pending() -> bool:
    """Whether the CLI holds a SIGINT/SIGTERM until the logger's critical section ends.

    The pacing waits inside that section (the logger is between a batch and its index
    entries); it must give up then, or the signal would wait for the whole stream.
    """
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

    A context manager: the port is held from construction; the server listens from the run log's
    first sample until :meth:`close`.

    Args:
        port: TCP port (0: any free one; :attr:`port` says which).
        host: address to listen on; the default (loopback) admits only this machine.
        speed: simulated seconds per wall-clock second (finite, > 0).
        name: the server's name, shown by Foxglove.
        wait_s: at the first sample, wait until a client has subscribed, at most this long [s]
            (``math.inf``: as long as it takes; None: do not wait). A SIGINT/SIGTERM ends the wait.

    Raises:
        UsageError: a bad speed, port or wait, or the address cannot be listened on (busy port,
            unknown host), naming ``--live`` / ``--live-host`` / ``--live-wait``.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, speed: float = 1.0,
                 name: str = "diffbot-mj", wait_s: float | None = None) -> None:
        try:
            import foxglove
        except ImportError:
            raise UsageError("--live needs foxglove-sdk, which is not installed: pip install 'diffbot-mj[live]'"
                             ) from None
        self.speed = check_speed(speed)
        check_port(port)
        self.wait_s = check_wait(wait_s)
        self.host = host
        self.name = name
        self._fg = foxglove
        _route_sdk_logging()
        self._reserved = _reserve(host, port, f"--live {port} --live-host {host}")
        self.port = int(self._reserved.getsockname()[1])
        self._ctx = foxglove.Context()
        self._lock = threading.Lock()            # a channel's message and its "last message" change together
        self._sendq: queue.SimpleQueue = queue.SimpleQueue()   # (client id, foxglove channel id) to bring up to date
        self._sender: threading.Thread | None = None
        self._subscribed = threading.Event()
        self._last_subscribe = 0.0
        self._server = None
        self._schemas: dict[int, object] = {}
        self._channels: dict[int, object] = {}
        self._by_fg_id: dict[int, int] = {}     # foxglove channel id -> MCAP channel id
        self._last: dict[int, tuple[int, bytes]] = {}   # every channel: its last (log time, payload)
        self._row = None            # in add_rows: (log time, packed row, channel -> byte span) last published
        self._sub_gen = 0           # counts subscriptions and unsubscriptions (the server's thread)
        self._log_channels: set[int] = set()     # /log: written before the first sample (the run's start)
        self._t0_ns: int | None = None
        self._wall0 = 0.0
        self._wall_last = 0.0
        self._t_last = 0
        self._n = 0
        self._paced = True
        self._closed = False
        log.info("live: %s is held; the server listens from the first sample, at %g times real time",
                 self.url, self.speed)

    def _start(self) -> None:
        """Listen (every channel of the log exists now), then wait for a client if asked to."""
        sink = self

        class _Listener(self._fg.ServerListener):
            def on_subscribe(self, client, channel) -> None:      # the server's thread: hand over, never block
                sink._last_subscribe = time.monotonic()
                sink._sub_gen += 1
                sink._sendq.put((int(client.id), int(channel.id)))
                sink._subscribed.set()

            def on_unsubscribe(self, client, channel) -> None:
                sink._sub_gen += 1

        self._reserved.close()
        try:
            self._server = self._fg.start_server(name=self.name, host=self.host, port=self.port, context=self._ctx,
                                                 server_listener=_Listener(), message_backlog_size=_BACKLOG)
        except RuntimeError as e:
            why = str(e).replace("FoxgloveError: ", "")
            raise UsageError(f"--live {self.port} --live-host {self.host}: cannot listen there ({why}); another "
                             "program took the port while the run was starting: choose another (--live PORT)"
                             ) from None
        self._sender = threading.Thread(target=self._send_latest, daemon=True, name="live: latest to new subscribers")
        self._sender.start()
        log.info("live: listening on %s with %d channels", self.url, len(self._channels))
        if self.wait_s is not None:
            self._wait_for_client()
        self._t0_ns = None          # the pacing's clock starts at the first sample, after any wait

    def _wait_for_client(self) -> None:
        limit = "" if math.isinf(self.wait_s) else f" (at most {self.wait_s:g} s)"
        log.info("live: waiting for a client to subscribe%s: Foxglove, Open connection, %s", limit, self.url)
        t0 = time.monotonic()
        while True:
            now = time.monotonic()
            if self._subscribed.is_set() and now - self._last_subscribe >= _SETTLE_S:
                log.info("live: a client subscribed after %.1f s; the run goes on", now - t0)
                return
            if now - t0 >= self.wait_s:
                log.info("live: no client subscribed within %g s; the run goes on", self.wait_s)
                return
            if _signal_pending():
                return
            time.sleep(_WAIT_SLICE_S)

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
        if topic == LOG_TOPIC:
            self._log_channels.add(channel_id)

    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        if self._server is None and channel_id not in self._log_channels:
            self._start()
        self._pace(int(log_time))
        self._publish(channel_id, int(log_time), bytes(data))

    def add_rows(self, log_times: np.ndarray, rows: np.ndarray, packer: RowPacker) -> None:
        if self._server is None:
            self._start()
        cids = packer.channel_ids
        chans = [self._channels[c] for c in cids]
        spans = dict(zip(cids, packer.payload_spans))
        gen, live = None, []
        for k in range(len(log_times)):
            t = int(log_times[k])
            self._pace(t)
            row = rows[k]
            with self._lock:
                # which channels someone listens to is asked again only when a client (un)subscribed: the
                # server calls its listener after the client is a sink of the channel, so a subscription made
                # in the middle of a batch is streamed from the next row on, and the row before it is what
                # _send_latest gives that client (self._row), never a row older than the stream's next one
                if gen != self._sub_gen:
                    gen = self._sub_gen
                    live = [(ch, *spans[cid]) for cid, ch in zip(cids, chans) if ch.has_sinks()]
                for ch, a, b in live:
                    ch.log(row[a:b].tobytes(), log_time=t)
                self._row = (t, row, spans)
            self._n += len(chans)
        with self._lock:
            t_end, last = int(log_times[-1]), rows[-1]
            for c, (a, b) in spans.items():
                self._last[c] = (t_end, last[a:b].tobytes())
            self._row = None

    def finish(self) -> None:
        """The file is finished; the server stays up until :meth:`close`."""

    # ------------------------------------------------------------- internals
    def _publish(self, channel_id: int, t: int, data: bytes) -> None:
        with self._lock:
            self._channels[channel_id].log(data, log_time=t)
            self._last[channel_id] = (t, data)
        self._n += 1

    def _send_latest(self) -> None:
        """At once, to a client that subscribed, the last message of that channel (stamped at the latest log
        time); the sender thread's loop, until :meth:`close`.

        foxglove-sdk 0.30's Python ``Client`` names only its client id; each connected client is a sink of
        its own, and the SDK numbers both from the same counters, one of each per connection (no other sink
        is made in this process), so the client id addresses the client's sink: the message goes to that
        client only.
        """
        while (item := self._sendq.get()) is not None:
            client_id, fid = item
            cid = self._by_fg_id.get(fid)
            with self._lock:
                if self._row is not None and cid in self._row[2]:      # in the middle of a batch of rows
                    t, row, spans = self._row
                    a, b = spans[cid]
                    latest = (t, row[a:b].tobytes())
                else:
                    latest = self._last.get(cid)
                if latest is not None:
                    self._channels[cid].log(latest[1], log_time=max(self._t_last, latest[0]),
                                            sink_id=client_id)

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
            if self._sender is not None:
                self._sendq.put(None)
                self._sender.join(timeout=5)
            if self._server is not None:
                self._server.stop()
            else:
                self._reserved.close()

    def __enter__(self) -> "LiveSink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
