"""diffbot info FILE.mcap; -v shows the stages and checks; progress lines when stderr is not a terminal;
the bad inputs of these options (exit 2, named, nothing written).

Cost: about 10 s of CPU (an analytic fig9 log written once, two compares of fig9 at dt = 0.01 s, one
reproduction document (5 s), in-process).
"""

from __future__ import annotations

import io
import json
import sys
import time

import mujoco
import pytest

from diffbot_mj.cli import main


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("info")
    assert main(["simulate", "--scenario", "fig9", "--model", "rigid", "--dt", "0.005", "--out", str(d / "o")]) == 0
    return d / "o" / "run.mcap"


def test_info_names_channels_counts_time_range_parameters_and_the_end(log_file, capsys):
    from diffbot_mj.mcaplog import read_run

    capsys.readouterr()
    assert main(["info", str(log_file)]) == 0
    out = capsys.readouterr().out
    run = read_run(log_file)
    for topic, n in run.counts.items():
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(topic + " "))
        assert f" {n} " in line and run.channels[topic] in line, line
    assert "/rigid/state" in out and "0 .. 20" in out          # the time range of the run
    assert "parameters (SI): R = 2.0 ohm" in out and "run: scenario fig9" in out
    assert "run_end: complete at t = 20.0 s" in out
    assert f"Import from file -> {log_file.with_name('layout.json')}" in out
    assert "git_commit" in out and f"mujoco {mujoco.__version__}" in out


def test_info_writes_a_layout_on_request(log_file, tmp_path, capsys):
    from diffbot_mj.mcaplog import layout_for_log

    assert main(["info", str(log_file), "--layout", str(tmp_path / "l.json")]) == 0
    assert json.loads((tmp_path / "l.json").read_text()) == layout_for_log(log_file)
    assert f"Import from file -> {tmp_path / 'l.json'}" in capsys.readouterr().out


@pytest.mark.parametrize("what", ["missing", "not_mcap", "cut", "layout_not_json", "layout_no_folder"])
def test_info_bad_inputs_exit_2_named(log_file, tmp_path, capsys, what):
    args = {"missing": [str(tmp_path / "nope.mcap")],
            "not_mcap": [str(log_file.with_name("trajectory.csv"))],
            "cut": [str(tmp_path / "cut.mcap")],
            "layout_not_json": [str(log_file), "--layout", str(tmp_path / "l.txt")],
            "layout_no_folder": [str(log_file), "--layout", str(tmp_path / "no" / "l.json")]}[what]
    (tmp_path / "cut.mcap").write_bytes(log_file.read_bytes()[:5000])
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["info", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("diffbot info: error: ") and "Traceback" not in err, err
    assert ("--layout" in err) if what.startswith("layout") else ("FILE" in err), err
    if what in ("cut", "not_mcap"):
        assert "diffbot recover" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_info_reads_a_log_under_the_old_metadata_names(tmp_path, capsys):
    from test_provenance import test_a_log_under_the_old_names_still_reads

    test_a_log_under_the_old_names_still_reads(tmp_path)
    assert main(["info", str(tmp_path / "old.mcap")]) == 0
    out = capsys.readouterr().out
    assert "run: scenario fig9" in out and "parameters (SI): R = 2.0" in out and "robots: mujoco (solid)" in out


def test_verbose_shows_stages_and_checks(tmp_path, capsys):
    assert main(["-v", "compare", "--scenario", "fig9", "--dt", "0.01", "--out", str(tmp_path / "o")]) in (0, 1)
    err = capsys.readouterr().err
    stages = [ln for ln in err.splitlines() if ln.startswith("diffbot: stage: ") and ln.endswith(" s")]
    assert len(stages) >= 3, err
    assert "check ok: no divergence (value 0, limit 0)" in err
    assert "agreement with rigid model: v_B (value " in err and "tolerance " in err
    assert "diffbot: verdict: " in err
    assert main(["compare", "--scenario", "fig9", "--dt", "0.01", "--out", str(tmp_path / "p")]) in (0, 1)
    assert "stage:" not in capsys.readouterr().err


def test_run_all_progress_is_never_silent_when_not_a_terminal():
    from diffbot_mj.mainjob import Progress

    s = io.StringIO()
    with Progress(3, stream=s, heartbeat_s=0.2) as p:
        p.step("first")
        p.now("rendering (waiting)")
        time.sleep(0.7)
        p.step("second")
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("[1/3]") and lines[0].endswith("first")
    beats = [ln for ln in lines if "... still rendering (waiting)" in ln]
    assert 2 <= len(beats) <= 4, lines      # one every 0.2 s of the 0.7 s wait
    assert lines[-1].startswith("[2/3]") and lines[-1].endswith("second")
    t = [float(ln.split("]")[1].split("s")[0]) for ln in lines]
    assert t == sorted(t) and max(b - a for a, b in zip(t, t[1:])) < 0.5


def test_run_all_progress_writes_to_the_stderr_of_the_moment_it_starts(monkeypatch):
    """Not to the stderr of run_all's import: a caller (or a test's capture, since closed) may have replaced it
    since; the job then failed at its first line ("I/O operation on closed file")."""
    from diffbot_mj.mainjob import Progress

    s = io.StringIO()
    monkeypatch.setattr(sys, "stderr", s)
    with Progress(2, heartbeat_s=60.0) as p:
        p.step("first")
    assert s.getvalue().startswith("[1/2]") and s.getvalue().rstrip().endswith("first")


def test_reproduce_prints_by_default_and_writes_only_where_told(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# ") and "Table IV" in out
    assert list(tmp_path.iterdir()) == [], "nothing written into the current folder (no ./docs/)"


def test_a_heartbeat_whose_stream_was_closed_ends_without_a_thread_traceback(monkeypatch):
    import io
    import threading
    import time

    from diffbot_mj.mainjob import Progress

    raised = []
    monkeypatch.setattr(threading, "excepthook", lambda a: raised.append(a.exc_type))
    s = io.StringIO()
    p = Progress(3, stream=s, heartbeat_s=0.2)     # never closed, as a caller that forgot would leave it
    p.step("first")
    s.close()
    t_end = time.monotonic() + 5
    while p._beat.is_alive() and time.monotonic() < t_end:
        time.sleep(0.05)
    assert not p._beat.is_alive() and not raised, raised
