"""A non-editable install works outside the source tree: the wheel carries the MJCF robot, the
Foxglove layout, py.typed, the LICENSE and the native plugin, and finds them through importlib.resources.

The wheel is the one a package index accepts (scripts/build_wheel.py: tagged manylinux by auditwheel,
libmujoco not vendored) and is built and installed with no registry: its build and runtime
dependencies come from the wheelhouse that scripts/setup.sh fills (build/wheelhouse, pip --no-index).
scripts/setup.sh builds it into build/dist; the test installs that one while no source file is newer
(setup's own rule), and builds its own otherwise.
It is installed inside another git repository (a user's project with its virtual environment in it):
no file it writes names that repository's commit.
"""

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WHEELHOUSE = ROOT / "build" / "wheelhouse"
DIST = ROOT / "build" / "dist"

pytestmark = pytest.mark.slow


def _run(cmd, cwd, timeout=900, env=None):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


#: this environment's pip, which installs into the test's venv (``--python``): the venv has none of its own
PIP = [sys.executable, "-m", "pip"]


def _pip_env(env=None) -> dict:
    """``env`` (default this process's) without coverage's subprocess hook: this environment has coverage,
    the venv does not, and pip is no code of the project."""
    return {k: v for k, v in (os.environ if env is None else env).items()
            if k not in ("COVERAGE_PROCESS_CONFIG", "COVERAGE_PROCESS_START")}

#: what scripts/setup.sh compares with build/dist's wheel: a file of these newer than it means a rebuild
SOURCES = ("pyproject.toml", "LICENSE", "analytic", "diffbot_mj", "native", "mjcf", "foxglove")


def _current_wheel() -> list[Path] | None:
    """The wheel scripts/setup.sh built into build/dist with the same script (scripts/build_wheel.py), if no
    source file is newer than it: building it again tests nothing more (measured: 6.4 s of CPU, 43 s of wall
    time on a loaded machine, mostly pip's isolated build environment)."""
    wheels = list(DIST.glob("diffbot_mj-*.whl"))
    if len(wheels) != 1:
        return None
    built = wheels[0].stat().st_mtime
    for top in SOURCES:
        p = ROOT / top
        files = [p] if p.is_file() else [f for f in p.rglob("*") if f.is_file() and "__pycache__" not in f.parts]
        if any(f.stat().st_mtime > built for f in files):
            return None
    return wheels


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    assert (WHEELHOUSE / "requirements.txt").is_file(), f"no wheelhouse at {WHEELHOUSE}: run scripts/setup.sh"
    tmp = tmp_path_factory.mktemp("wheel")
    # a user's project, a git repository, with the virtual environment inside it
    for args in (["init", "-q"], ["-c", "user.name=u", "-c", "user.email=u@u", "commit", "-q", "--allow-empty",
                                  "-m", "the user's own work"]):
        _run(["git", "-C", tmp, *args], cwd=tmp)
    offline = ["--no-index", "--find-links", WHEELHOUSE]
    wheels = _current_wheel()
    if wheels is None:
        dist = tmp / "dist"
        # its own build folder: the editable install's build/ stays untouched
        _run([sys.executable, ROOT / "scripts" / "build_wheel.py", "--out", dist, "--build-dir", tmp / "build"],
             cwd=tmp)
        wheels = list(dist.glob("diffbot_mj-*.whl"))
    assert len(wheels) == 1, wheels
    venv = tmp / "venv"
    # the venv without a pip of its own, filled by this environment's pip (--python), without byte-compiling
    # what it installs (a first import compiles what it uses): measured 5.1 s of wall against 22.3 s for
    # ensurepip and a compiling install, loaded; the files installed are the same but the .pyc
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=tmp)
    _run(PIP + ["--python", venv / "bin" / "python", "install", "-q", "--no-compile", *offline, wheels[0]], cwd=tmp,
         env=_pip_env())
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


def test_the_wheel_is_manylinux_without_libmujoco_and_with_its_license(installed):
    wheel, *_ = installed
    tag = wheel.name.removesuffix(".whl").split("-", 4)[4]           # python-abi-platform
    assert "manylinux_2_" in tag and "linux_x86_64" != tag, wheel.name
    z = zipfile.ZipFile(wheel)
    meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/WHEEL"))).decode()
    tags = [ln.split(": ", 1)[1] for ln in meta.splitlines() if ln.startswith("Tag: ")]
    assert tags and all("manylinux" in t for t in tags), meta
    assert not [n for n in z.namelist() if "libmujoco" in n or n.endswith(".libs/")], "libmujoco vendored"
    lic = [n for n in z.namelist() if n.endswith("/LICENSE") and ".dist-info/" in n]
    assert lic and b"Apache License" in z.read(lic[0]) and b"Version 2.0, January 2004" in z.read(lic[0])
    md = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode()
    assert "License-Expression: Apache-2.0" in md or "License: Apache-2.0" in md, md[:800]
    # the runtime MuJoCo pin equals the build pin (MuJoCo's ABI is per version)
    import tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    build_pin = next(r for r in pyproject["build-system"]["requires"] if r.startswith("mujoco"))
    assert build_pin in pyproject["project"]["dependencies"], build_pin
    assert f"Requires-Dist: {build_pin}" in md


def test_the_sdist_carries_the_license(installed, tmp_path):
    _, venv, _, env = installed
    _run(PIP + ["--python", venv / "bin" / "python", "install", "-q", "--no-compile", "--no-index", "--find-links",
                WHEELHOUSE, "scikit-build-core"], tmp_path, env=_pip_env(env))
    r = _run([venv / "bin" / "python", "-c", "import sys; from scikit_build_core.build import build_sdist; "
              "print(build_sdist(sys.argv[1]))", tmp_path], ROOT, env=env)
    import tarfile

    (sdist,) = tmp_path.glob("diffbot_mj-*.tar.gz")
    with tarfile.open(sdist) as t:
        names = t.getnames()
        lic = [n for n in names if n.endswith("/LICENSE")]
        assert lic, names[:40]
        assert b"Apache License" in t.extractfile(lic[0]).read()
    assert r.stdout.strip().endswith(".tar.gz")


def test_no_foreign_commit_is_recorded(installed):
    _, venv, _, env = installed
    work = venv.parent                 # the user's repository itself (the other tests keep their own folder)
    out = work / "prov"
    _run([venv / "bin" / "diffbot", "simulate", "--scenario", "fig9", "--model", "rigid", "--dt", "0.01",
          "--out", out], work, env=env)
    foreign = _run(["git", "-C", venv, "rev-parse", "HEAD"], work).stdout.strip()   # the user's repository
    man = json.loads((out / "manifest.json").read_text())
    assert man["git_commit"] is None, man["git_commit"]
    code = ("import sys; from diffbot_mj.mcaplog import read_run; "
            "print(read_run(sys.argv[1]).metadata['diffbot.versions']['git_commit'])")
    got = _run([venv / "bin" / "python", "-c", code, out / "run.mcap"], work, env=env).stdout.strip()
    assert got == "none (not a git checkout)" and foreign not in got
    assert foreign not in (out / "manifest.json").read_text()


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
    assert work / path == work / "out" / "layout.json" and (work / path).is_file(), layout[0]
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

    assert a == b == f"diffbot-mj {metadata.version('diffbot-mj')} (mujoco {metadata.version('mujoco-core')})"
    bad = subprocess.run([venv / "bin" / "python", "-m", "diffbot_mj", "simulate", "--scenario", "fig9",
                          "--out", "x", "--csv-hz", "300"], cwd=work, env=env, capture_output=True, text=True)
    assert bad.returncode == 2 and "333.333 Hz" in bad.stderr and "250 Hz" in bad.stderr, bad.stderr
    assert not (work / "x").exists()
