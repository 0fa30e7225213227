"""Real signals to a real process streaming a long run slowly into a RunLogger.

SIGINT and SIGTERM must leave a finished file; SIGKILL leaves a cut file from which
recover() restores every complete chunk (with metadata and the MJCF attachment).
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from diffbot_mj.mcaplog._records import RUN_END
from diffbot_mj.mcaplog import RunLogger, read_run
from diffbot_mj.mcaplog._reader import check_file
from diffbot_mj.mcaplog import recover
from test_mcap_demo import demo_trajectories

REPO = Path(__file__).resolve().parents[1]
READY_AT = 1500  # samples (1.5 s of simulated time, ~15 chunks of 0.1 s) before the signal

SCRIPT = textwrap.dedent(f"""
    import sys, time
    from diffbot_mj.mcaplog import RunLogger
    from test_mcap_demo import demo_trajectories

    trajs, p = demo_trajectories("fig10")  # 80 s; streamed slowly: would take > 30 s
    names = list(trajs)
    cols = {{n: trajs[n].columns for n in names}}
    with RunLogger(sys.argv[1], params=p, scenario="fig10", integrator="test", dt=1e-3,
                   versions={{"diffbot-mj": "test"}}, mjcf_xml="<mujoco model='slow'/>", chunk_span_s=0.1) as log:
        log.add_robot("mujoco", solid=True)
        log.add_robot("paper")
        log.add_robot("rigid")
        t = trajs["mujoco"].t
        for k in range(len(t)):
            log.step(t[k], {{n: dict(zip(cols[n], trajs[n].data[k])) for n in names}})
            if k == {READY_AT}:
                print("ready", log.chunks_written, flush=True)
            time.sleep(2e-4)
    print("finished", flush=True)
""")


def _start(tmp_path):
    script = tmp_path / "slow_run.py"
    script.write_text(SCRIPT)
    out = tmp_path / "slow.mcap"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "tests"), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=REPO, env=env)
    line = proc.stdout.readline().split()
    if not line or line[0] != "ready":
        proc.kill()
        raise AssertionError(f"the streaming script did not start: {line!r} {proc.stderr.read()}")
    return proc, out, int(line[1])


def _complete_chunk_messages(data: bytes) -> tuple[int, int]:
    """(complete chunks, their messages) of a possibly cut file, read by the mcap library itself."""
    chunks = msgs = 0
    try:
        for rec in StreamReader(io.BytesIO(data), emit_chunks=True).records:
            if isinstance(rec, Chunk):
                chunks += 1
                msgs += sum(isinstance(r, Message) for r in breakup_chunk(rec, validate_crc=True))
    except McapError:
        pass
    return chunks, msgs


@pytest.mark.parametrize("sig, codes", [(signal.SIGTERM, {128 + signal.SIGTERM}),
                                        (signal.SIGINT, {-signal.SIGINT, 128 + signal.SIGINT, 1})])
def test_sigterm_and_sigint_leave_a_finished_file(tmp_path, sig, codes):
    proc, out, _ = _start(tmp_path)
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=30)
    finally:
        proc.kill()
    stdout = proc.stdout.read()
    assert "finished" not in stdout  # stopped half-way, not at the end of the run
    assert rc in codes, proc.stderr.read()
    summary = check_file(out)  # finished: summary, statistics, footer; every message decodes
    assert 1.5e9 <= summary["t_end_ns"] < 70e9
    run = read_run(out, topics=["/none"])
    assert run.attachments["model.xml"] == b"<mujoco model='slow'/>"
    assert run.metadata["diffbot.run"]["scenario"] == "fig10"
    name = signal.Signals(sig).name
    assert run.run_end["status"] == "interrupted" and run.run_end["reason"].startswith(name), run.run_end
    assert float(run.run_end["t_end_s"]) * 1e9 == summary["t_end_ns"]


def test_sigkill_leaves_a_file_that_recover_restores_chunk_by_chunk(tmp_path):
    proc, out, closed = _start(tmp_path)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    data = out.read_bytes()
    with pytest.raises((McapError, AssertionError)):
        check_file(out)  # no summary, no footer
    chunks, msgs = _complete_chunk_messages(data)
    # every chunk the writer had closed when it said so is in the file, whole (CRC checked)
    assert closed >= 11  # 0.1 s chunks, 1.5 s streamed, of which up to 256 samples still buffered
    assert chunks >= closed
    rep = recover(out, tmp_path / "fixed.mcap")
    assert (rep.chunks, rep.messages) == (chunks, msgs)
    assert not rep.complete
    summary = check_file(tmp_path / "fixed.mcap")
    assert summary["messages"] == msgs and summary["t_end_ns"] >= 1.1e9
    run = read_run(tmp_path / "fixed.mcap", topics=["/none"])
    assert run.attachments["model.xml"] == b"<mujoco model='slow'/>"
    assert {"diffbot.run", "diffbot.params", "diffbot.versions", RUN_END} <= run.metadata.keys()
    # killed: the writer never said how it ended; recover says so
    assert (run.run_end["status"], run.run_end["original_status"]) == ("recovered", "")
    assert (run.run_end["chunks_kept"], run.run_end["chunks_lost"]) == (str(chunks), "0")


def test_a_signal_inside_the_writer_waits_until_the_writer_is_consistent(tmp_path):
    """The handler only raises between writer calls; inside one it is deferred to its end."""
    trajs, p = demo_trajectories("fig10", t_end=0.1)
    path = tmp_path / "deferred.mcap"
    log = RunLogger(path, params=p, versions={})
    try:
        log.add_robot("paper")
        row = dict(zip(trajs["paper"].columns, trajs["paper"].data[0]))
        log.step(0.0, {"paper": row})
        log._enter()  # as if inside step()
        log._on_signal(signal.SIGTERM, None)  # deferred: nothing happens yet
        assert not log._closed
        with pytest.raises(SystemExit) as e:
            log._leave()
        assert e.value.code == 128 + signal.SIGTERM and log._closed
        check_file(path)
        assert read_run(path).run_end == {"status": "interrupted", "reason": "SIGTERM (caught by the run logger)",
                                          "t_end_s": "0.0"}
        assert signal.getsignal(signal.SIGTERM) != log._on_signal  # the handlers are restored
    finally:
        log.close()
