"""A local Ray instance's processes are found by the environment they inherit, not by their command line or
their parent: Ray's agents rename themselves (``ray::DashboardAgent``), ignore SIGTERM and, once the raylet
is gone, are init's children. Measured on a sweep SIGKILLed 7-14 s in: 2 of 4 times both agents outlived
the next run's clean-up, which searched by the temp dir's path in command lines and their descendants.

The process shape is built here from plain Python processes (a "raylet" whose command line names the
folder and dies on SIGTERM, a child that does not name it and ignores SIGTERM), so the test is exact and
cheap: about 0.3 s of CPU (a few interpreter starts). tests/test_fault_harness.py SIGKILLs a real Ray sweep.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from diffbot_mj.sweep import _ray_reaper as ray_reaper
from diffbot_mj.sweep import _ray_engine as ray_engine

# the "agent": ignores SIGTERM, names no folder and, like Ray's (whose environment shows blank once they
# rename themselves), is found by one trace only: the instance's tag in its environment, or a log file it
# holds open under the folder; it says its PID once it ignores SIGTERM, on the raylet's stdout. The
# "raylet": names the folder, starts the agent and dies on SIGTERM (the default action).
AGENT = ("import os, signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
         "log = open(os.environ['AGENT_LOG'], 'w') if 'AGENT_LOG' in os.environ else None; "
         "print(os.getpid(), flush=True); time.sleep(120)")
RAYLET = "import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', %r]); time.sleep(120)" % AGENT


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def _instance(tag, folder, trace):
    env = dict(os.environ)
    env.pop(ray_reaper.INSTANCE_ENV, None)
    if trace == "environment":
        env[ray_reaper.INSTANCE_ENV] = tag
    else:
        env["AGENT_LOG"] = os.path.join(folder, "agent.log")
    raylet = subprocess.Popen([sys.executable, "-c", RAYLET, f"--temp-dir={folder}"], stdout=subprocess.PIPE, env=env)
    agent = int(raylet.stdout.readline())
    return raylet, agent


@pytest.fixture
def folder():
    d = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    yield d
    import shutil

    shutil.rmtree(d, ignore_errors=True)


def _cleanup(*pids):
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


TRACES = ["environment", "open file"]


@pytest.mark.parametrize("trace", TRACES)
def test_the_drivers_shutdown_ends_an_agent_orphaned_by_the_raylets_end(folder, trace):
    tag = ray_reaper.instance_tag(folder)
    raylet, agent = _instance(tag, folder, trace)
    try:
        assert ray_reaper.processes_in(folder) == sorted([raylet.pid, agent])
        assert ray_engine.stop_processes_using(folder, grace_s=0.5) == 2
        raylet.wait(5)
        assert not _alive(agent), "the SIGTERM-ignoring agent outlived its raylet's end"
    finally:
        _cleanup(raylet.pid, agent)
        raylet.wait()


@pytest.mark.parametrize("trace", TRACES)
def test_the_next_run_reaps_a_dead_drivers_orphaned_agent(folder, trace):
    """By its tag even where the folder is gone; by its open file in the dead driver's folder."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    tag = ray_reaper.instance_tag(folder, pid=dead.pid)         # start time None: the PID is gone
    with open(os.path.join(folder, "diffbot-driver.pid"), "w") as fh:
        fh.write(f"{dead.pid}\n")
    raylet, agent = _instance(tag, folder, trace)
    try:
        assert not ray_reaper.driver_alive(tag) and ray_reaper.driver_alive(ray_reaper.instance_tag(folder))
        if trace == "environment":
            import shutil

            shutil.rmtree(folder)
        raylet.send_signal(signal.SIGTERM)
        raylet.wait(5)                 # the raylet is gone: the agent is an orphan naming nothing
        assert _alive(agent)
        assert folder in ray_engine.clean_dead_instances()
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end and _alive(agent):
            time.sleep(0.02)
        assert not _alive(agent) and not os.path.exists(folder)
        assert tag not in ray_reaper.instances()
    finally:
        _cleanup(raylet.pid, agent)


def test_the_watchdog_ends_the_instance_when_its_driver_dies_and_not_after_done(folder):
    tag = ray_reaper.instance_tag(folder)
    raylet, agent = _instance(tag, folder, "open file")
    try:
        r, w = os.pipe()
        os.write(w, ray_reaper.DONE)
        os.close(w)
        assert ray_reaper.watch(tag, r) is False          # the driver shut down itself: nothing touched
        os.close(r)
        assert _alive(agent) and os.path.isdir(folder)
        r, w = os.pipe()
        os.write(w, b"do")                                # died mid-word: not done
        os.close(w)
        assert ray_reaper.watch(tag, r) is True
        os.close(r)
        raylet.wait(5)
        assert not _alive(agent) and not os.path.exists(folder)
    finally:
        _cleanup(raylet.pid, agent)
        raylet.wait()


def test_the_watchdog_process_is_not_one_of_the_instance_and_exits_when_told(folder):
    tag = ray_reaper.instance_tag(folder)
    dog = ray_reaper.start_watchdog(tag)
    try:
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and not os.path.exists(f"/proc/{dog.pid}/environ"):
            time.sleep(0.02)
        assert dog.pid not in ray_reaper.processes_in(folder)
        ray_reaper.stop_watchdog(dog)
        assert dog.returncode == 0 and os.path.isdir(folder)
    finally:
        if dog.poll() is None:
            dog.kill()
            dog.wait()


def test_a_tag_names_its_driver_by_pid_and_start_time():
    pid, start, d = ray_reaper.parse_tag(ray_reaper.instance_tag("/tmp/ray-x"))
    assert (pid, d) == (os.getpid(), "/tmp/ray-x") and start is not None
    assert not ray_reaper.driver_alive(f"{pid}:{start + 1}:/tmp/ray-x")    # the PID reused by another process
    with pytest.raises(ValueError):
        ray_reaper.parse_tag("not-a-tag")
