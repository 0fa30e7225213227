"""Every MCAP says how it ended (diffbot.run_end), and the run's findings go to /log (foxglove.Log)."""

from __future__ import annotations

import signal

import pytest
from mcap.reader import make_reader
from mcap.records import Metadata
from mcap.stream_reader import StreamReader
from test_mcap_demo import demo_trajectories

from analytic.trajectory import Trajectory
from diffbot_mj.errors import Interrupted
from diffbot_mj.mcaplog import LOG_TOPIC, RunLogger, read_run, write_run
from diffbot_mj.mcaplog._records import RUN_END
from diffbot_mj.mcaplog._reader import check_file


@pytest.fixture(scope="module")
def demo():
    return demo_trajectories("fig10", t_end=0.5)


def _stream(log, tr, n, start=0):
    for k in range(start, start + n):
        log.step(tr.t[k], {"paper": dict(zip(tr.columns, tr.data[k]))})


def _logger(path, p, **kw):
    log = RunLogger(path, params=p, versions={}, handle_signals=kw.pop("handle_signals", False), **kw)
    log.add_robot("paper", solid=True)
    return log


def _last_records(path):
    with open(path, "rb") as fh:
        return [type(r).__name__ + (f":{r.name}" if isinstance(r, Metadata) else "")
                for r in StreamReader(fh, emit_chunks=True, validate_crcs=True).records]


def test_a_run_that_ends_normally_is_complete_at_its_last_sample(tmp_path, demo):
    trajs, p = demo
    with _logger(tmp_path / "ok.mcap", p) as log:
        _stream(log, trajs["paper"], 321)
    run = read_run(tmp_path / "ok.mcap")
    assert run.run_end == {"status": "complete", "reason": "", "t_end_s": "0.32"}
    assert run.logs == []  # nothing to report
    summary = check_file(tmp_path / "ok.mcap")
    assert summary["run_end"]["status"] == "complete"
    kinds = _last_records(tmp_path / "ok.mcap")
    assert kinds[kinds.index("DataEnd") - 1] == f"Metadata:{RUN_END}"


def test_end_says_failed_for_a_diverged_run(tmp_path, demo):
    trajs, p = demo
    with _logger(tmp_path / "div.mcap", p) as log:
        _stream(log, trajs["paper"], 100)
        log.log(0.099, "error", "non-finite qacc", name="runner")
        log.end("failed", "diverged at t = 0.099 s")
    run = read_run(tmp_path / "div.mcap")
    assert run.run_end == {"status": "failed", "reason": "diverged at t = 0.099 s", "t_end_s": "0.099"}
    assert run.logs == [(99_000_000, "ERROR", "runner", "non-finite qacc"),
                        (99_000_000, "ERROR", "diffbot.run_end", "run failed: diverged at t = 0.099 s")]
    check_file(tmp_path / "div.mcap")
    with pytest.raises(ValueError, match="complete, interrupted, failed"):
        RunLogger(tmp_path / "x.mcap", params=p, versions={}, handle_signals=False).end("crashed")


def test_an_exception_in_the_block_is_failed_with_its_text_and_the_file_is_finished(tmp_path, demo):
    trajs, p = demo
    with pytest.raises(ZeroDivisionError):
        with _logger(tmp_path / "exc.mcap", p) as log:
            _stream(log, trajs["paper"], 50)
            1 / 0
    run = read_run(tmp_path / "exc.mcap")
    assert run.run_end == {"status": "failed", "reason": "ZeroDivisionError: division by zero", "t_end_s": "0.049"}
    assert run.counts["/paper/state"] == 10  # 200 Hz: 0, 5, ..., 45 ms: the buffered samples were written
    check_file(tmp_path / "exc.mcap")


@pytest.mark.parametrize("exc, reason", [(KeyboardInterrupt(), "KeyboardInterrupt"),
                                         (Interrupted(signal.SIGTERM), "interrupted by SIGTERM")])
def test_an_interrupt_in_the_block_is_interrupted(tmp_path, demo, exc, reason):
    trajs, p = demo
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with pytest.raises(type(exc)):
        with _logger(tmp_path / "int.mcap", p) as log:
            assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before  # not touched
            _stream(log, trajs["paper"], 200)
            raise exc
    run = read_run(tmp_path / "int.mcap")
    assert run.run_end == {"status": "interrupted", "reason": reason, "t_end_s": "0.199"}
    assert run.logs[-1][1:] == ("WARNING", "diffbot.run_end", f"run interrupted: {reason}")
    check_file(tmp_path / "int.mcap")


def test_a_logger_that_saw_no_sample_still_says_how_it_ended(tmp_path, demo):
    _, p = demo
    with pytest.raises(RuntimeError):
        with _logger(tmp_path / "empty.mcap", p):
            raise RuntimeError("the model did not compile")
    run = read_run(tmp_path / "empty.mcap")
    assert run.run_end == {"status": "failed", "reason": "RuntimeError: the model did not compile", "t_end_s": ""}
    assert run.logs == [(0, "ERROR", "diffbot.run_end", "run failed: RuntimeError: the model did not compile")]


def test_write_run_takes_a_run_end(tmp_path, demo):
    trajs, p = demo
    short = {k: Trajectory(v.data[:30], v.columns) for k, v in trajs.items()}
    a = write_run(tmp_path / "a.mcap", short, p, {"scenario": "fig10"})
    b = write_run(tmp_path / "b.mcap", short, p, {"scenario": "fig10"}, run_end=("failed", "check x failed"))
    assert read_run(a).run_end == {"status": "complete", "reason": "", "t_end_s": "0.029"}
    assert read_run(b).run_end == {"status": "failed", "reason": "check x failed", "t_end_s": "0.029"}


def test_log_messages_are_foxglove_logs_in_time_order(tmp_path, demo):
    trajs, p = demo
    path = tmp_path / "log.mcap"
    with _logger(path, p) as log:
        log.log(0.0, "INFO", "start", name="cli")
        _stream(log, trajs["paper"], 50)  # 0 .. 0.049 s
        log.log(0.05, "warning", "friction demand 0.93 > 0.9", name="feasibility", file="feasibility.py", line=7)
        _stream(log, trajs["paper"], 150, start=50)
        with pytest.raises(ValueError, match="before what is already logged"):
            log.log(0.15, "INFO", "too late")
        with pytest.raises(ValueError, match="log level 'LOUD'"):
            log.log(0.3, "LOUD", "x")
        with pytest.raises(ValueError, match="finite and >= 0"):
            log.log(float("nan"), "INFO", "x")
        log.log(0.25, "INFO", "ahead of the samples", name="cli")
        with pytest.raises(ValueError, match="before a /log message"):
            _stream(log, trajs["paper"], 1, start=200)  # t = 0.2 s
    run = read_run(path)
    assert run.channels[LOG_TOPIC] == "foxglove.Log"
    assert run.logs == [(0, "INFO", "cli", "start"), (50_000_000, "WARNING", "feasibility",
                                                      "friction demand 0.93 > 0.9"),
                        (250_000_000, "INFO", "cli", "ahead of the samples")]
    with open(path, "rb") as fh:
        (_, ch, m, dec), = [x for x in make_reader(fh, decoder_factories=[__import__(
            "mcap_protobuf.decoder", fromlist=["DecoderFactory"]).DecoderFactory()]).iter_decoded_messages(
            topics=[LOG_TOPIC]) if x[2].log_time == 50_000_000]
    assert (dec.timestamp.seconds, dec.timestamp.nanos, dec.file, dec.line) == (0, 50_000_000, "feasibility.py", 7)
    check_file(path)
