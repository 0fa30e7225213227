"""The Ray engine: the same rows as the threads engine, a killed worker costs only its chunk, loopback only."""

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from diffbot_mj import sweep as sw
from diffbot_mj.sweep import _files as sweep_files
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep._engines import ThreadsEngine
from diffbot_mj.sweep._ray_engine import RayEngine
from diffbot_mj.cli import main

# one diverging point (k_r = 2000, see test_sweep.py) among good ones
GRID = {"k_r": [0.002, 2000.0], "R_z": [0.0, 0.2, 0.4]}


def test_ray_is_installed():
    # the test extra installs it: a missing Ray fails, it is not skipped (the engine imports it itself, so
    # that multi-host clusters are off while it is imported)
    assert importlib.util.find_spec("ray") is not None


@pytest.fixture(scope="module")
def ray_engine():
    with RayEngine(workers=2) as eng:
        yield eng
    assert eng.temp_dir is None


def test_ray_rows_are_bit_identical_to_threads(ray_engine):
    a = sw.run_in_memory("fig9", GRID, t_end=0.3, engine=ThreadsEngine(2))
    b = sw.run_in_memory("fig9", GRID, t_end=0.3, engine=ray_engine)
    assert [r["index"] for r in b.rows] == list(range(6))
    assert [r["status"] for r in b.rows] == ["ok"] * 3 + ["diverged"] * 3
    assert a.rows == b.rows                 # floats compared with ==: the same bits
    assert ray_engine.temp_dir.startswith("/tmp/ray-") and len(ray_engine.temp_dir) <= len("/tmp/ray-") + 8


def test_the_local_instance_s_workers_run_at_the_driver_s_priority(ray_engine):
    """Ray starts its workers at nice 15 by default: beside any other work they got 4 % of a CPU and a map of 8
    full-length points took 176 s (13.5 s on threads). The workers are the map's computation."""
    assert ray_engine.worker_pids
    for pid in ray_engine.worker_pids:
        assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0), pid


# ---------------------------------------------------------------------------- sockets

def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rpartition(")")[2].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    return kids


def _descendants(pid: int) -> list[int]:
    kids, out, todo = _children(), [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += kids.get(p, [])
    return out


def _listening() -> dict[int, tuple[str, str, int]]:
    """socket inode -> (file, local address hex, port) of every listening TCP socket (state 0A)."""
    out = {}
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(f) as fh:
            for line in fh.readlines()[1:]:
                p = line.split()
                if p[3] == "0A":
                    ip, port = p[1].split(":")
                    out[int(p[9])] = (f, ip, int(port, 16))
    return out


def _loopback(ip_hex: str) -> bool:
    if len(ip_hex) == 8:                                  # IPv4, little-endian: 127.0.0.0/8
        return ip_hex[6:8] == "7F"
    if ip_hex == "00000000000000000000000001000000":     # ::1
        return True
    return ip_hex[:24] == "0000000000000000FFFF0000" and ip_hex[30:32] == "7F"   # ::ffff:127.x.y.z


def _comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return "?"


def test_every_ray_process_listens_on_loopback_only(ray_engine):
    sw.run_in_memory("fig9", {"R_z": [0.0, 0.2]}, t_end=0.05, engine=ray_engine)
    listen = _listening()
    seen = []
    for pid in _descendants(os.getpid()):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:[") and int(link[8:-1]) in listen:
                seen.append((pid, _comm(pid), *listen[int(link[8:-1])]))
    names = {s[1] for s in seen}
    # the test sees Ray's servers at all: GCS, raylet, and the workers' gRPC servers
    assert {"gcs_server", "raylet"} <= names, seen
    assert any(s[0] in ray_engine.worker_pids for s in seen), seen
    bad = [s for s in seen if not _loopback(s[3])]
    assert not bad, f"Ray processes listening beyond loopback: {bad}"


# ---------------------------------------------------------------------------- worker loss

def _busy_worker() -> int | None:
    """A Ray worker process running a sweep chunk right now (Ray titles it ray::<function>)."""
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                cmd = Path(f"/proc/{d}/cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(b"ray::run_chunk_quiet"):
                return int(d)
    return None


def test_a_killed_worker_costs_only_its_chunk(ray_engine, tmp_path):
    grid = {"R_z": [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], "l_T": [0.0, 0.02]}
    spec = sw.make_spec("fig9", grid, t_end=1.0)
    killed = []
    stop = threading.Event()

    def killer():
        while not stop.is_set() and not killed:
            pid = _busy_worker()
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.002)

    th = threading.Thread(target=killer)
    th.start()
    try:
        oc = sw.run_to_folder(spec, tmp_path / "S", engine=ray_engine, chunk=2, progress=None)
    finally:
        stop.set()
        th.join()
    assert killed, "no busy worker was found to kill"
    rows = list(sweep_files.iter_rows(tmp_path / "S" / "sweep.csv", spec))
    assert [r["index"] for r in rows] == list(range(12))        # nothing lost, nothing twice
    ref = sw.run_in_memory("fig9", grid, t_end=1.0, engine=ThreadsEngine(2))
    assert oc.ok and oc.computed == 12
    cols = sweep_point.RESULT_COLUMNS
    assert [[r[c] for c in cols] for r in rows] == [[r[c] for c in cols] for r in ref.rows]


# ---------------------------------------------------------------------------- an existing cluster

def _port_listening(port: int) -> bool:
    return any(p == port for _, _, p in _listening().values())


def test_address_runs_on_an_existing_cluster_and_leaves_it_running(tmp_path):
    """`ray start --head --block` on loopback (a child of this test, so it and only it is stopped after),
    then `diffbot sweep --engine ray --address`: the same CSV as the threads engine, the cluster still up."""
    ray_bin = Path(sys.executable).with_name("ray")
    tmp = f"/tmp/ray-t{os.getpid() % 100000}"
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0",
               RAY_AUTH_MODE="disabled", MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    with socket.socket() as s:        # a port nobody listens on now (another Ray may run on this machine)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
                             "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
                             "--temp-dir", tmp, "--disable-usage-stats"],
                            env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while not _port_listening(port) and head.poll() is None and time.monotonic() - t0 < 120:
            time.sleep(0.1)
        assert _port_listening(port), "the Ray head did not come up"
        args = ["-m", "diffbot_mj", "sweep", "--scenario", "fig9", "--grid", "R_z=0,0.2", "--t-end", "0.2"]
        r = subprocess.run([sys.executable, *args, "--engine", "ray", "--address", f"127.0.0.1:{port}",
                            "--out", "R"], env=env, capture_output=True, text=True, cwd=tmp_path, timeout=300)
        assert r.returncode == 0, r.stderr
        assert main(["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.2", "--t-end", "0.2",
                     "--out", str(tmp_path / "T")]) == 0
        assert (tmp_path / "R" / "sweep.csv").read_bytes() == (tmp_path / "T" / "sweep.csv").read_bytes()
        assert head.poll() is None and _port_listening(port)        # the cluster is still up
    finally:
        family = _descendants(head.pid)
        head.terminate()                 # --block: stops the processes it started
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
        for pid in family:               # whatever is left of them, by PID
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R", "T"]


def test_ray_imported_before_with_multi_host_clusters_on_is_refused_before_it_starts(tmp_path):
    """A process that imported ray itself (the cluster switch on): the engine names the setting and starts nothing."""
    code = ("import ray\nfrom diffbot_mj.errors import UsageError\nfrom diffbot_mj.sweep._ray_engine import RayEngine\n"
            "try:\n    RayEngine(workers=1)\nexcept UsageError as e:\n    print(e)\n")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "imported ray before diffbot_mj without RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0" in r.stdout, r.stdout
    assert list(tmp_path.iterdir()) == []


_SIGTERM_IN_INIT = r"""
import ctypes, os, signal, sys
from diffbot_mj.cli import main
from diffbot_mj.sweep._ray_engine import RayEngine

RayEngine(workers=1)                    # imports ray as the engine does, nothing started
import ray

class _Sigaction(ctypes.Structure):     # struct sigaction of glibc on Linux: the handler comes first
    _fields_ = [("handler", ctypes.c_void_p), ("mask", ctypes.c_ulong * 16), ("flags", ctypes.c_int),
                ("restorer", ctypes.c_void_p)]

_libc = ctypes.CDLL(None, use_errno=True)

def c_handler():
    sa = _Sigaction()
    assert _libc.sigaction(signal.SIGTERM, None, ctypes.byref(sa)) == 0
    return sa.handler

signal.signal(signal.SIGTERM, signal.default_int_handler)
python_c_handler = c_handler()          # CPython's one C handler, whatever the Python-level one is
_real_init = ray.init

def init(*a, **k):
    out = _real_init(*a, **k)
    # the moment the core worker has started and ray.init has not yet returned to the engine
    with open(sys.argv[1], "w") as fh:
        fh.write(f"{c_handler() == python_c_handler} {os.environ['RAY_TMPDIR']}\n")
    os.kill(os.getpid(), signal.SIGTERM)
    return out

ray.init = init
sys.exit(main(sys.argv[2:]))
"""


def test_sigterm_while_ray_init_returns_exits_143_with_the_instance_gone(tmp_path):
    """A SIGTERM right after Ray's core worker started, inside ``ray.init``: the driver's C-level handler is
    still CPython's (Ray's abseil failure handler is off in the driver), so the sweep exits 143 and shuts its
    instance down. With that handler on (before the fix) the signal went through abseil's handler first
    ("*** SIGTERM received"); in 1 of 44 signalled Ray fault trials it aborted the driver (exit -6). Here it
    then chains to CPython's and still exits 143, so the handler and the message are what is checked. About
    4 s of CPU (one local Ray instance)."""
    probe = tmp_path / "probe.txt"
    args = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1", "--dt", "0.01", "--t-end", "0.2", "--engine",
            "ray", "--workers", "1", "--out", str(tmp_path / "S")]
    r = subprocess.run([sys.executable, "-c", _SIGTERM_IN_INIT, str(probe), *args], capture_output=True,
                       text=True, cwd=tmp_path, timeout=240)
    same, temp_dir = probe.read_text().split()
    assert same == "True", "Ray's core worker replaced the driver's C-level SIGTERM handler"
    assert r.returncode == 128 + signal.SIGTERM, (r.returncode, r.stderr[-2000:])
    assert "SIGTERM received" not in r.stderr
    assert not Path(temp_dir).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["probe.txt"]


def test_sigint_during_a_long_chunk_stops_the_sweep_without_waiting_for_it(tmp_path):
    """One chunk of 64 full-length fig9 points (about 45 s of CPU quiet, more loaded) on one worker, SIGINT once
    the worker runs it: the sweep stops within 20 s (exit 130, nothing committed, the instance gone). The driver
    waited in ``ray.wait`` until the chunk ended before it looked at the signal (a minute and more). About 10 s
    of CPU (Ray's start, a few points)."""
    grid = "mu=" + ",".join(f"{5 + k / 64:.6g}" for k in range(64))
    p = subprocess.Popen([sys.executable, "-m", "diffbot_mj", "sweep", "--scenario", "fig9", "--grid", grid,
                          "--engine", "ray", "--workers", "1", "--chunk", "64", "--out", str(tmp_path / "S")],
                         cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 180 and p.poll() is None and not any(
                q != p.pid and Path(f"/proc/{q}/cmdline").exists() and
                Path(f"/proc/{q}/cmdline").read_bytes().startswith(b"ray::run_chunk") for q in _descendants(p.pid)):
            time.sleep(0.1)
        assert p.poll() is None, p.stderr.read().decode()[-2000:]
        time.sleep(1.0)                     # well inside the chunk
        family = _descendants(p.pid)
        p.send_signal(signal.SIGINT)
        t_sig = time.monotonic()
        _, err = p.communicate(timeout=120)
        waited = time.monotonic() - t_sig
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, err.decode()[-2000:]
    assert waited < 20.0, f"the sweep stopped {waited:.1f} s after SIGINT"
    assert not (tmp_path / "S").exists() or not (tmp_path / "S" / "sweep.manifest.json").exists() or \
        '"complete"' not in (tmp_path / "S" / "sweep.manifest.json").read_text()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(Path(f"/proc/{q}").exists() for q in family):
        time.sleep(0.2)
    left = [q for q in family if Path(f"/proc/{q}").exists()]
    assert not left, [Path(f"/proc/{q}/cmdline").read_bytes()[:60] for q in left if Path(f"/proc/{q}").exists()]
