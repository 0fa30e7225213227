"""--live during start-up: clients that connect at random moments all get every channel they subscribe to;
the file is byte-identical with and without clients; --live-wait; the SDK's warnings through our logging.

A client that comes before the server listens (before the first sample) is refused and retries, as Foxglove
does. All on 127.0.0.1, free ports. Cost: about 15 s (fig9's analytic runs streamed at 20x real time to ten
clients in this process, then twice more; the bad-option cases in-process).
"""

from __future__ import annotations

import logging
import random
import threading
import time

import pytest

import analytic
from analytic import PAPER
from diffbot_mj import cli
from diffbot_mj.live import LiveSink
from diffbot_mj.mcaplog import LOG_TOPIC
from diffbot_mj.mcaplog._records import SCENE_TOPIC, TF_TOPIC, TRACE_TOPIC
from test_live import Client, _messages, _until_every_client_has_the_last_message, _write, received_as_a_subscriber_should

SPEED = 20.0      # fig9's 20 s in 1 s of wall time


@pytest.fixture(scope="module")
def fig9():
    sc = analytic.get_scenario("fig9")
    return {m: analytic.simulate_scenario(sc, PAPER, model=m, dt=1e-3) for m in ("paper", "rigid")}, sc.params(PAPER)


def _where(got: list, file: list, n: int = 6) -> str:
    """Where each of the first ``n`` received messages is in the file: its index, or the indices of the
    messages with its payload (a repeat stamped at a later log time), for a failure to show its cause."""
    at = []
    for t, data in got[:n]:
        if (t, data) in file:
            at.append(str(file.index((t, data))))
        else:
            at.append("repeat of " + ",".join(str(i) for i, m in enumerate(file) if m[1] == data)[:40] + f" at {t}")
    return f"{len(got)} received of {len(file)}; the first at file index: " + "; ".join(at)


# Since a client subscribing in the middle of a batch of rows gets the row last published (the cause of the one
# failure, 1 of 3 fresh-clone runs before that fix), it passed in every run: 6 fresh-clone suite runs, CI, 10
# reruns (4 of them beside a full suite and a fault benchmark, load average 6) and 52 probe subscriptions. A
# failure prints where each received message sits in the file.
def test_ten_clients_at_random_moments_of_start_up_get_every_channel(tmp_path, fig9):
    trajs, p = fig9
    _write(tmp_path / "plain.mcap", trajs, p)
    plain = _messages(tmp_path / "plain.mcap")
    rng = random.Random(20251217)
    topics = sorted(plain)
    clients = []
    with LiveSink(0, speed=SPEED) as sink:
        # the clients come while the log opens, before and after the server starts listening at the first sample
        starts = sorted(rng.uniform(0.0, 0.6) for _ in range(10))
        wants = [set(rng.sample(topics, rng.randint(2, len(topics)))) | {TF_TOPIC} for _ in range(10)]

        def launch():
            t0 = time.monotonic()
            for s, w in zip(starts, wants):
                time.sleep(max(0.0, t0 + s - time.monotonic()))
                clients.append(Client(sink.port, w).start())

        th = threading.Thread(target=launch)
        th.start()
        _write(tmp_path / "live.mcap", trajs, p, sinks=(sink,))
        th.join()
        # the server stops when the sink closes: give the clients (ten Python threads here) their queues first
        _until_every_client_has_the_last_message(clients, plain)
    for c in clients:
        c.stop()
    assert (tmp_path / "live.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()
    assert len(clients) == 10
    for k, c in enumerate(clients):
        assert c.server_info is not None, k
        assert c.retries == 0, f"client {k}: a subscription answered 'Unknown channel ID'"
        assert c.first_advertised == set(plain), f"client {k}: every channel advertised at once"
        for topic in c.topics:
            got = c.received[topic]
            assert got, f"client {k} ({starts[k]:.2f} s): nothing on {topic}"
            assert received_as_a_subscriber_should(got, plain[topic]), (
                f"client {k} ({starts[k]:.2f} s): {topic}: {_where(got, plain[topic])}")
        # the scene of t = 0 reached even the clients that came later
        if SCENE_TOPIC in c.topics:
            assert c.received[SCENE_TOPIC][0][1] == plain[SCENE_TOPIC][0][1]


def test_a_late_client_gets_the_latest_of_every_channel_to_itself_only(tmp_path, fig9):
    trajs, p = fig9
    with LiveSink(0, speed=SPEED) as sink:
        early = Client(sink.port, {TF_TOPIC, "/paper/state", SCENE_TOPIC, TRACE_TOPIC})

        def come_late():
            early.start()
            time.sleep(0.5)           # 10 s simulated: the scene and a complete trace are long published
            late.start()

        late = Client(sink.port, {TF_TOPIC, "/paper/state", SCENE_TOPIC, TRACE_TOPIC})
        th = threading.Thread(target=come_late)
        th.start()
        _write(tmp_path / "live.mcap", trajs, p, sinks=(sink,))
        th.join()
        _until_every_client_has_the_last_message([early, late], _messages(tmp_path / "live.mcap"))
    early.stop()
    late.stop()
    plain = _messages(tmp_path / "live.mcap")
    for topic in late.topics:
        assert late.received[topic], topic
        assert received_as_a_subscriber_should(late.received[topic], plain[topic]), topic
        # the early client saw no copy of what was sent to the late one
        assert received_as_a_subscriber_should(early.received[topic], plain[topic]), topic
    assert late.received[SCENE_TOPIC] == [(late.received[SCENE_TOPIC][0][0], plain[SCENE_TOPIC][0][1])]
    assert len(early.received[SCENE_TOPIC]) == 1


def test_live_wait_holds_the_run_until_a_client_subscribes(tmp_path, fig9):
    trajs, p = fig9
    with LiveSink(0, speed=SPEED, wait_s=30.0) as sink:
        client = Client(sink.port, {TF_TOPIC, "/paper/state"})
        threading.Timer(0.8, client.start).start()
        t0 = time.monotonic()
        _write(tmp_path / "live.mcap", trajs, p, sinks=(sink,))
        wall = time.monotonic() - t0
        plain = _messages(tmp_path / "live.mcap")
        # the server stops when the sink closes: give the client (a Python thread here) its queue first
        _until_every_client_has_the_last_message([client], plain)
    client.stop()
    # it waited (0.8 s) and then streamed everything from the first sample on to the client
    assert wall >= 0.8 + 20.0 / SPEED * 0.95
    assert client.received[TF_TOPIC] == plain[TF_TOPIC] or client.received[TF_TOPIC][1:] == plain[TF_TOPIC]
    with LiveSink(0, speed=1000.0, wait_s=0.3) as sink:     # nobody comes: the run goes on after 0.3 s
        t0 = time.monotonic()
        _write(tmp_path / "alone.mcap", trajs, p, sinks=(sink,))
        assert 0.3 <= time.monotonic() - t0 < 10


def test_the_sdks_warnings_go_through_our_logging(tmp_path, caplog):
    import asyncio
    import json

    import websockets

    with caplog.at_level(logging.WARNING, logger="diffbot_mj"):
        with LiveSink(0, speed=1000.0) as sink:
            sink._start()                          # listen now (a run would at its first sample)

            async def bad():
                async with websockets.connect(sink.url, subprotocols=["foxglove.sdk.v1"]) as ws:
                    await ws.recv()
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999}]}))
                    await asyncio.sleep(0.3)

            asyncio.run(bad())
    lines = [r.getMessage() for r in caplog.records if r.name.startswith("diffbot_mj")]
    assert any(m.startswith("live: foxglove-sdk: ") and "999" in m for m in lines), lines


@pytest.mark.parametrize("argv, named", [
    (["--live-wait", "0"], "--live-wait = 0.0"),
    (["--live-wait", "-1"], "--live-wait = -1.0"),
    (["--live-wait", "nan"], "--live-wait = nan"),
    (["--live-wait"], "--live-wait applies to --live only"),
])
def test_bad_live_wait_is_exit_2_naming_it(tmp_path, capsys, argv, named):
    extra = [] if "only" in named else ["--live", "0"]
    rc = cli.main(["simulate", "--scenario", "fig9", "--out", str(tmp_path / "o")] + extra + argv)
    err = capsys.readouterr().err
    assert rc == 2 and named in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
