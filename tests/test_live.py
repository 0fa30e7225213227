"""--live: the run log's channels on foxglove-sdk's WebSocket server, seen by a real WebSocket client.

The client speaks the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``) with the
``websockets`` package, to 127.0.0.1 only: serverInfo, advertise, subscribe, then binary
message data frames (opcode 1, subscription id u32, log time u64 [ns], payload).
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest
import websockets   # the test extra installs it and foxglove-sdk: a missing one is a failed set-up, not a skip

import analytic
from analytic import PAPER
from mcap.reader import make_reader

from diffbot_mj import cli
from diffbot_mj.live import LiveSink
from diffbot_mj.mcaplog import LOG_TOPIC, RunLogger
from diffbot_mj.mcaplog._records import SCENE_TOPIC, TF_TOPIC

SUBPROTOCOL = "foxglove.sdk.v1"
DIFFBOT = [sys.executable, "-m", "diffbot_mj"]


class Client:
    """A Foxglove WebSocket client in a thread of its own: subscribes to ``topics`` as they are advertised.

    Attributes:
        server_info: the serverInfo message.
        advertised: ``{topic: channel advertisement}``.
        received: ``{topic: [(log_time_ns, payload bytes), ...]}`` in arrival order.
    """

    def __init__(self, port: int, topics: set[str]):
        self.url = f"ws://127.0.0.1:{port}"
        self.topics = topics
        self.server_info: dict | None = None
        self.advertised: dict[str, dict] = {}
        self.received: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.subscribed = threading.Event()     # every wanted topic subscribed
        self.error: BaseException | None = None
        self.retries = 0                         # subscriptions sent again (see _run)
        self.refused = 0                         # connection attempts refused (the server not listening yet)
        self.connected = threading.Event()
        self.first_advertised: set[str] | None = None   # the topics of the server's first advertisement
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    def start(self) -> "Client":
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
        if self.error is not None:
            raise self.error

    async def _connect(self):
        """Connect, retrying while the server does not listen yet (as Foxglove does)."""
        while True:
            try:
                return await websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None)
            except OSError:             # refused: the run has not reached its first sample
                self.refused += 1
                if self._stop.is_set():
                    raise
                await asyncio.sleep(0.02)

    async def _run(self) -> None:
        try:
            async with await self._connect() as ws:
                assert ws.subprotocol == SUBPROTOCOL
                self.connected.set()
                by_sub: dict[int, str] = {}
                by_channel: dict[int, int] = {}     # subscription id -> channel id
                next_sub = 1
                while not self._stop.is_set():
                    try:
                        frame = await asyncio.wait_for(ws.recv(), 0.1)
                    except asyncio.TimeoutError:
                        continue
                    except websockets.ConnectionClosed:
                        return
                    if isinstance(frame, bytes):
                        op, sub, t = struct.unpack_from("<BIQ", frame)
                        if op == 1:
                            self.received[by_sub[sub]].append((t, frame[13:]))
                        continue
                    msg = json.loads(frame)
                    if msg["op"] == "status" and msg["message"].startswith("Unknown channel ID: "):
                        # foxglove-sdk can advertise a channel a moment before it accepts subscriptions to it
                        # (seen here within 1 ms of the advertisement, with the run busy in the main thread)
                        cid = int(msg["message"].rsplit(" ", 1)[1])
                        self.retries += 1
                        await asyncio.sleep(0.05)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": s, "channelId": cid} for s, c in by_channel.items() if c == cid]}))
                    elif msg["op"] == "serverInfo":
                        self.server_info = msg
                    elif msg["op"] == "advertise":
                        if self.first_advertised is None:
                            self.first_advertised = {ch["topic"] for ch in msg["channels"]}
                        subs = []
                        for ch in msg["channels"]:
                            self.advertised[ch["topic"]] = ch
                            if ch["topic"] in self.topics:
                                by_sub[next_sub] = ch["topic"]
                                by_channel[next_sub] = ch["id"]
                                subs.append({"id": next_sub, "channelId": ch["id"]})
                                next_sub += 1
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        if self.topics <= set(by_sub.values()):
                            self.subscribed.set()
        except BaseException as e:  # noqa: BLE001 - raised in the test's thread by stop()
            self.error = e


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """{topic: [(log time, payload)]} of an MCAP file, in file order."""
    out: dict[str, list] = defaultdict(list)
    with open(path, "rb") as fh:
        for _, ch, m in make_reader(fh).iter_messages(log_time_order=False):
            out[ch.topic].append((m.log_time, bytes(m.data)))
    return out


def received_as_a_subscriber_should(got: list, file: list) -> bool:
    """``got``: from some message of ``file`` on, all of them in order, and at most one more, sent to this
    client alone: the channel's last message when the server handled its subscription, stamped at the log
    time then. That one comes first (the stream had not reached the client yet: it is the message before the
    first streamed one), or, when the stream reached the client before the server handled the subscription
    (a busy machine: up to ~0.1 s later here), right after the message it repeats."""
    if not got:
        return False
    if got[0] in file and got == file[file.index(got[0]):]:
        return True
    if len(got) == 1:                   # it came after the channel's last message: that one, at once
        return got[0][1] == file[-1][1]
    for skip in range(len(got)):
        g = got[:skip] + got[skip + 1:]
        if g[0] not in file:
            continue
        i = file.index(g[0])
        if g != file[i:]:
            continue
        payload = got[skip][1]
        if skip == 0 and i > 0 and payload == file[i - 1][1]:
            return True
        if skip > 0 and payload == got[skip - 1][1] and got[skip][0] >= got[skip - 1][0]:
            return True
    return False


def _latest_then_the_rest(got: list, file: list, topic: str) -> int:
    """Assert ``got`` is what a subscriber gets (:func:`received_as_a_subscriber_should`); return the index in
    ``file`` of the first message the stream brought."""
    assert received_as_a_subscriber_should(got, file), topic
    return file.index(next(g for g in got if g in file)) if any(g in file for g in got) else len(file)


def _until_every_client_has_the_last_message(clients, plain, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(c.received[t] and c.received[t][-1][1] == plain[t][-1][1] for c in clients for t in c.topics):
            return
        time.sleep(0.05)


def _write(path: Path, trajs, p, sinks=(), wait_for=None):
    """One run log of ``trajs`` (finished analytic runs, robots paper + rigid), a finding on /log at the end."""
    with RunLogger(path, params=p, scenario="fig9", dt=1e-3, versions={}, meta={"created_utc": "fixed"},
                   reference="paper", sinks=sinks, handle_signals=False) as log:
        log.add_robot("paper", solid=True)
        log.add_robot("rigid")
        if wait_for is not None:          # the robots' channels are advertised at the first sample
            log.log_arrays(trajs["paper"].t[:1], {n: {c: tr[c][:1] for c in tr.columns} for n, tr in trajs.items()})
            assert wait_for(), "the client did not subscribe in time"
            rest = slice(1, None)
        else:
            rest = slice(0, None)
        log.log_arrays(trajs["paper"].t[rest], {n: {c: tr[c][rest] for c in tr.columns} for n, tr in trajs.items()})
        t_end = float(trajs["paper"].t[-1])
        log.log(t_end, "WARNING", "a finding (first at t = 1.5 s)", name="findings")
        log.log(t_end, "ERROR", "a failed check", name="checks")


@pytest.fixture(scope="module")
def fig9():
    sc = analytic.get_scenario("fig9")
    return {m: analytic.simulate_scenario(sc, PAPER, model=m, dt=1e-3) for m in ("paper", "rigid")}, sc.params(PAPER)


def test_client_receives_the_run_logs_messages_and_the_file_is_unchanged(tmp_path, fig9):
    trajs, p = fig9
    speed = 20.0                       # fig9's 20 s in 1 s
    wanted = {TF_TOPIC, "/paper/state", "/error/paper_minus_rigid", LOG_TOPIC, SCENE_TOPIC}
    with LiveSink(0, speed=speed) as sink:
        assert sink.url == f"ws://127.0.0.1:{sink.port}"
        client = Client(sink.port, wanted).start()
        t0 = time.monotonic()
        _write(tmp_path / "live.mcap", trajs, p, sinks=(sink,), wait_for=lambda: client.subscribed.wait(10))
        wall = time.monotonic() - t0
        # the server stops when the sink closes (after its 0.5 s drain): on a busy machine, wait for the client
        _until_every_client_has_the_last_message([client], _messages(tmp_path / "live.mcap"))
    client.stop()
    _write(tmp_path / "plain.mcap", trajs, p)

    live, plain = _messages(tmp_path / "live.mcap"), _messages(tmp_path / "plain.mcap")
    assert live == plain, "the MCAP differs with a live stream"
    assert client.server_info is not None and client.server_info["name"] == "diffbot-mj"
    assert set(plain) <= set(client.advertised), "every channel of the file is advertised"
    for topic in plain:
        ad = client.advertised[topic]
        assert ad["encoding"] == "protobuf" and ad["schemaEncoding"] == "protobuf"
    # the server listens from the first sample (t = 0) on: from the client's subscription on, every message of
    # these topics, same times, same bytes; before them, at once, the channel's last message (stamped now)
    for topic in (TF_TOPIC, "/paper/state", "/error/paper_minus_rigid", LOG_TOPIC):
        got = client.received[topic]
        assert got, topic
        i = _latest_then_the_rest(got, plain[topic], topic)
        assert all(t == 0 for t, _ in plain[topic][:i]), topic
    assert client.received[LOG_TOPIC] == plain[LOG_TOPIC]    # advertised when the log opens, before any message
    assert len(client.received[LOG_TOPIC]) == 2
    # the robots' scene (published once, at t = 0): the same bytes, also to a client that came after it
    assert client.received[SCENE_TOPIC] and all(d == plain[SCENE_TOPIC][0][1] for _, d in client.received[SCENE_TOPIC])
    # paced: 20 s simulated at 20 times real time is >= 1 s of wall time (+ the 0.5 s drain)
    s = sink.stats
    assert s.paced and s.sim_s == pytest.approx(20.0)
    assert s.wall_s >= 20.0 / speed * 0.99 and wall >= 1.0
    assert s.messages == sum(len(v) for v in plain.values())


def test_a_late_client_gets_the_robots_scene(tmp_path, fig9):
    trajs, p = fig9
    with LiveSink(0, speed=4.0) as sink:
        # the scene goes out at the first sample, before any client is there
        with RunLogger(tmp_path / "late.mcap", params=p, versions={}, reference=None, sinks=(sink,),
                       handle_signals=False) as log:
            log.add_robot("paper", solid=True)
            tr = trajs["paper"]
            log.log_arrays(tr.t[:1], {"paper": {c: tr[c][:1] for c in tr.columns}})
            client = Client(sink.port, {SCENE_TOPIC, TF_TOPIC}).start()
            assert client.subscribed.wait(10)
            log.log_arrays(tr.t[1:1000], {"paper": {c: tr[c][1:1000] for c in tr.columns}})
    client.stop()
    scene = _messages(tmp_path / "late.mcap")[SCENE_TOPIC]
    assert len(scene) == 1 and client.received[SCENE_TOPIC] and client.received[SCENE_TOPIC][0][1] == scene[0][1]
    assert client.received[TF_TOPIC]


# ---------------------------------------------------------------------------- the command


def _port_in_use() -> socket.socket:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


@pytest.mark.parametrize("argv, named", [
    (["--live", "0", "--speed", "0"], "--speed = 0.0"),
    (["--live", "0", "--speed", "nan"], "--speed = nan"),
    (["--live", "0", "--speed", "-2"], "--speed = -2.0"),
    (["--live", "0", "--speed", "inf"], "--speed = inf"),
    (["--live", "70000"], "--live = 70000"),
    (["--speed", "2"], "--speed applies to --live only"),
    (["--live-host", "0.0.0.0"], "--live-host applies to --live only"),
    (["--live", "0", "--no-log"], "--no-log"),
    (["--live", "0", "--live-host", "no-such-host.invalid"], "--live-host no-such-host.invalid"),
])
def test_bad_live_options_are_exit_2_naming_them(tmp_path, capsys, argv, named):
    rc = cli.main(["simulate", "--scenario", "fig9", "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err
    assert rc == 2 and named in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_busy_port_is_exit_2_naming_it(tmp_path, capsys):
    with _port_in_use() as s:
        port = s.getsockname()[1]
        rc = cli.main(["simulate", "--scenario", "fig9", "--out", str(tmp_path / "o"), "--live", str(port)])
    err = capsys.readouterr().err
    assert rc == 2 and f"--live {port}" in err and "in use" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["simulate", "compare"])
def test_cli_live_streams_tf_a_numeric_channel_and_log(tmp_path, cmd):
    """A real MuJoCo run (fig9, --physics real: its broken assumptions are findings on /log), live at 10x."""
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    args = ["--scenario", "fig9", "--physics", "real"] + (["--model", "mujoco"] if cmd == "simulate" else [])
    proc = subprocess.Popen(DIFFBOT + [cmd, *args, "--out", str(tmp_path / "live"), "--live", "0", "--speed", "10"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.startswith("live: ws://127.0.0.1:"), first + proc.stderr.read()
        port = int(first.split()[1].rsplit(":", 1)[1])
        client = Client(port, {TF_TOPIC, "/mujoco/state", LOG_TOPIC}).start()
        out, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    client.stop()
    assert proc.returncode in (0, 1), err
    assert client.server_info is not None
    mcap = _messages(tmp_path / "live" / "run.mcap")
    for topic in (TF_TOPIC, "/mujoco/state", LOG_TOPIC):
        got = client.received[topic]
        assert got, f"nothing received on {topic}"
        # what arrived is what the file has, from the first received message on, none lost
        _latest_then_the_rest(got, mcap[topic], topic)
    assert any(b"findings" in d for _, d in client.received[LOG_TOPIC])
    assert f"layout {tmp_path / 'live' / 'layout.json'}" in out, "the command says where the log's own layout is"
    # 20 s simulated at 10 times real time: the MuJoCo run is slowed to the stream, the file as without --live
    # (the run without it in this process: what it writes needs no process of its own, and a start-up costs more)
    from diffbot_run import run_in_process

    plain = run_in_process([cmd, *args, "--out", str(tmp_path / "plain")], tmp_path)
    assert plain.returncode == proc.returncode, plain.stderr
    assert _messages(tmp_path / "plain" / "run.mcap") == mcap
    assert sorted(os.listdir(tmp_path)) == ["live", "plain"], "nothing written outside --out"


@pytest.mark.slow
@pytest.mark.parametrize("model", ["paper", "mujoco"])
def test_sigint_ends_the_pacing_at_once(tmp_path, model):
    """At --speed 0.5 fig9's 20 s would stream for 40 s; SIGINT 4 s in ends the run with 130 and a finished log.

    The analytic run's log is written in slices of 20 000 samples inside the logger's critical section
    (20 s simulated, 40 s of pacing at 0.5): without the pacing's check for a pending signal the
    command would exit only after them. The bound, 15 s, is the 0.5 s drain and the log's finishing
    with a wide margin for a busy machine, and well short of 36 s.
    """
    import signal

    from diffbot_mj.mcaplog import read_run

    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    proc = subprocess.Popen(DIFFBOT + ["simulate", "--scenario", "fig9", "--model", model, "--out", "o", "--live", "0",
                                       "--speed", "0.5"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("live: ws://127.0.0.1:")
        # the pacing starts at the first sample, after the model is built and settled (seconds on a loaded
        # machine, and a signal before it finds no log yet): 4 s from when the run's log exists
        t_end = time.monotonic() + 60
        while not list(tmp_path.glob(".o.tmp-*/run.mcap")) and time.monotonic() < t_end and proc.poll() is None:
            time.sleep(0.05)
        time.sleep(4)
        t = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert took < 15, f"the command took {took:.1f} s to end after SIGINT"
    assert "Traceback" not in err
    run = read_run(tmp_path / "o.interrupted" / "run.mcap")
    assert run.run_end["status"] == "interrupted"
