"""A render worker dies with the process that started it: killed run-all (SIGKILL, which cannot end its workers)
used to leave its worker rendering on, to fail on the closed result pipe with a BrokenPipeError traceback.

A process of its own (a RenderPool in a child Python whose worker sleeps in a job), since the behaviour is the
kernel's: the worker asks for SIGKILL when its parent dies (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

CHILD = r"""
import sys, time
from diffbot_mj.render import RenderPool
with RenderPool() as pool:
    job = pool.call(time.sleep, 60)               # the worker is busy in a job, as while rendering a video
    for _ in range(600):
        workers = [p.pid for p in pool._pool._pool if p.is_alive()]
        if workers:
            break
        time.sleep(0.05)
    time.sleep(0.5)                               # the job reached the worker
    print(*workers, flush=True)
    job.get()
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_killed_parent_takes_its_render_worker_with_it(tmp_path):
    p = subprocess.Popen([sys.executable, "-c", CHILD], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         stdin=subprocess.DEVNULL, env={**os.environ, "MUJOCO_GL": "osmesa",
                                                        "PYOPENGL_PLATFORM": "osmesa"})
    workers = [int(w) for w in p.stdout.readline().split()]
    assert workers and all(_alive(w) for w in workers), (workers, p.poll())
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    deadline = time.monotonic() + 10.0
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [w for w in workers if _alive(w)]
    for w in left:                                  # never leave one behind, even when the test fails
        os.kill(w, signal.SIGKILL)
    assert not left, f"render worker(s) {left} outlived their SIGKILLed parent"
    err = p.stderr.read().decode(errors="replace")
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert list(tmp_path.iterdir()) == []
