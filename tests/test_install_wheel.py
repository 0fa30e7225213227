"""A non-editable install works outside the source tree: the wheel carries the MJCF robot, the
Foxglove layout, py.typed and the native plugin, and finds them through importlib.resources.

The wheel is built and installed with no registry: its build and runtime dependencies come
from the wheelhouse that scripts/setup.sh fills (build/wheelhouse, pip --no-index).
"""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WHEELHOUSE = ROOT / "build" / "wheelhouse"

pytestmark = pytest.mark.slow


def _run(cmd, cwd, timeout=900, env=None):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    assert (WHEELHOUSE / "requirements.txt").is_file(), f"no wheelhouse at {WHEELHOUSE}: run scripts/setup.sh"
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    offline = ["--no-index", "--find-links", WHEELHOUSE]
    # its own build folder: the editable install's build/ stays untouched
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", *offline, "-w", dist,
          "-C", f"build-dir={tmp / 'build'}", ROOT], cwd=tmp)
    wheels = list(dist.glob("diffbot_mj-*.whl"))
    assert len(wheels) == 1, wheels
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", venv], cwd=tmp)
    _run([venv / "bin" / "python", "-m", "pip", "install", "-q", *offline, wheels[0]], cwd=tmp)
    work = tmp / "elsewhere"          # outside the source tree, nothing of it on sys.path
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    return wheels[0], venv, work, env


def test_wheel_carries_the_package_data(installed):
    wheel, *_ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("diffbot_mj/mjcf/diffbot/scene.xml", "diffbot_mj/mjcf/diffbot/diffbot.xml",
              "diffbot_mj/mjcf/diffbot/diffbot_plugin.xml", "diffbot_mj/foxglove/diffbot-layout.json",
              "diffbot_mj/py.typed", "analytic/py.typed", "diffbot_mj/_native/libdiffbot_dcmotor.so",
              "diffbot_mj/__main__.py"):
        assert f in names, f
    assert not any(n.startswith(("tests/", "mjcf/", "foxglove/")) for n in names)


def test_simulate_mujoco_outside_the_source_tree(installed):
    _, venv, work, env = installed
    site = _run([venv / "bin" / "python", "-c", "import diffbot_mj; print(diffbot_mj.__file__)"], work, env=env)
    assert Path(site.stdout.strip()).is_relative_to(venv), site.stdout     # not the source tree
    r = _run([venv / "bin" / "diffbot", "simulate", "--scenario", "fig9", "--model", "mujoco", "--out", "out"],
             work, env=env)
    assert sorted(p.name for p in work.iterdir()) == ["out"]             # no stray file in the cwd
    assert {p.name for p in (work / "out").iterdir()} == {"trajectory.csv", "contacts.csv", "run.mcap",
                                                          "manifest.json", "layout.json"}
    layout = [ln for ln in r.stdout.splitlines() if "layout" in ln]
    assert len(layout) == 1, r.stdout
    path = Path(layout[0].rsplit(" ", 1)[1].rstrip(")"))
    assert path == work / "out" / "layout.json" and path.is_file(), layout[0]
    # the plugin robot: the native library loads and the generated plugin MJCF compiles and steps
    # (through the mujoco.plugins entry point: `import mujoco` alone loads the installed library)
    code = ("import mujoco\nfrom diffbot_mj import native\n"
            "m = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML)); d = mujoco.MjData(m)\n"
            "d.ctrl[:] = [0.0, 1.0]\n[mujoco.mj_step(m, d) for _ in range(1000)]\n"
            "print('ok:', native.library_path(), m.nplugin, 'plugin instance(s)', float(d.act[1]))\n")
    chk = _run([venv / "bin" / "python", "-c", code], work, env=env)
    assert chk.stdout.startswith("ok: ") and "1 plugin instance(s)" in chk.stdout, chk.stdout
    assert str(venv) in chk.stdout


def test_version_and_python_dash_m(installed):
    _, venv, work, env = installed
    a = _run([venv / "bin" / "diffbot", "--version"], work, env=env).stdout.strip()
    b = _run([venv / "bin" / "python", "-m", "diffbot_mj", "--version"], work, env=env).stdout.strip()
    from importlib import metadata

    assert a == b == f"diffbot-mj {metadata.version('diffbot-mj')} (mujoco {metadata.version('mujoco')})"
    bad = subprocess.run([venv / "bin" / "python", "-m", "diffbot_mj", "simulate", "--scenario", "fig9",
                          "--out", "x", "--csv-hz", "300"], cwd=work, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and "333.333 Hz" in bad.stderr and "250 Hz" in bad.stderr, bad.stderr
    assert not (work / "x").exists()
