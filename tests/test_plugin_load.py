"""diffbot.dcmotor: the built library, its loader, the version guard and the viewer command.

Each subprocess test runs a fresh interpreter, because a process that has
loaded (registered) the plugin once keeps it: "load() is what makes MuJoCo know
the plugin" can only be observed in a new process.
"""

import ctypes
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

from diffbot_mj import _plugin

ROOT = Path(__file__).resolve().parent.parent


def _run(code: str, env: dict | None = None, timeout: float = 60, cwd=None) -> subprocess.CompletedProcess:
    e = dict(os.environ)
    e.pop(_plugin.ENV_LIBRARY, None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=timeout,
                          cwd=cwd or ROOT)


def test_library_is_inside_the_installed_package():
    lib = _plugin.library_path()
    assert lib.name == "libdiffbot_dcmotor.so"
    assert lib.parent.name == "_native" and lib.parent.parent.name == "diffbot_mj"
    info = _plugin.build_info(lib)
    assert info["plugin"] == "diffbot.dcmotor"
    assert info["mujoco_version"] == mujoco.mj_versionString()
    assert info["mujoco_version_header"] == mujoco.mj_version()


def test_load_is_idempotent_and_registers():
    a = _plugin.load()
    b = _plugin.load()
    assert a == b == _plugin.library_path()
    assert _plugin.is_loaded()
    h = ctypes.CDLL(str(a))
    assert h.diffbot_dcmotor_registered() == 1
    assert h.diffbot_dcmotor_version_header() == mujoco.mj_version()


def test_version_mismatch_is_a_clear_error():
    info = _plugin.build_info()
    _plugin.check_version(info)  # the running MuJoCo: fine
    with pytest.raises(_plugin.PluginError, match=r"built against MuJoCo 4\.0\.1 .*runs MuJoCo 4\.1\.0.*pip install -e"):
        _plugin.check_version(info, version=4001000, version_string="4.1.0")


def test_library_built_for_another_mujoco_is_refused_before_loading(tmp_path):
    # a copy of the library whose build_info says another MuJoCo: load() must
    # refuse it without loading it, so the plugin stays unknown in that process
    lib = _plugin.library_path()
    shutil.copy(lib, tmp_path / lib.name)
    info = _plugin.build_info(lib)
    info.update(mujoco_version="3.9.9", mujoco_version_header=3009009)
    (tmp_path / "build_info.json").write_text(json.dumps(info))
    r = _run(
        "import mujoco\n"
        "from diffbot_mj import _plugin\n"
        "try:\n"
        "    _plugin.load()\n"
        "except _plugin.PluginError as e:\n"
        "    print('REFUSED', e)\n"
        "try:\n"
        "    mujoco.MjModel.from_xml_path(str(_plugin.PLUGIN_XML))\n"
        "except ValueError as e:\n"
        "    print('UNKNOWN', e)\n",
        env={_plugin.ENV_LIBRARY: str(tmp_path / lib.name)})
    assert r.returncode == 0, r.stderr
    assert "REFUSED" in r.stdout and "built against MuJoCo 3.9.9" in r.stdout and "4.0.1" in r.stdout
    assert "UNKNOWN" in r.stdout and "diffbot.dcmotor" in r.stdout


def test_missing_library_is_a_clear_error(tmp_path):
    r = _run("from diffbot_mj import _plugin\n"
             "try:\n    _plugin.load()\nexcept _plugin.PluginError as e:\n    print('ERR', e)\n",
             env={_plugin.ENV_LIBRARY: str(tmp_path / "nothing.so")})
    assert r.returncode == 0, r.stderr
    assert "ERR" in r.stdout and "not built" in r.stdout and "pip install -e ." in r.stdout


def test_plugin_xml_needs_the_loader_in_a_fresh_process():
    code = ("import mujoco\nfrom diffbot_mj import _plugin\n"
            "try:\n    mujoco.MjModel.from_xml_path(str(_plugin.PLUGIN_XML)); print('LOADED-WITHOUT')\n"
            "except ValueError as e:\n    print('NEEDS-PLUGIN')\n"
            "_plugin.load()\nm = mujoco.MjModel.from_xml_path(str(_plugin.PLUGIN_XML))\n"
            "print('NPLUGIN', m.nplugin)\n")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert "NEEDS-PLUGIN" in r.stdout and "NPLUGIN 1" in r.stdout


def test_view_check_command():
    r = subprocess.run([sys.executable, "-m", "diffbot_mj.view", "--check"], capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("ok: ") and "1 plugin instance(s), 1000 steps" in r.stdout


def test_view_launch_code_path_loads_the_plugin_then_opens_mujocos_viewer():
    # the interactive window cannot open here: replace mujoco.viewer.launch_from_path
    # by a stand-in that does what the viewer's loader does (parse the file, step it)
    code = (
        "import mujoco, mujoco.viewer\n"
        "calls = []\n"
        "def fake(path):\n"
        "    m = mujoco.MjModel.from_xml_path(path); d = mujoco.MjData(m)\n"
        "    d.ctrl[:] = [0.0, 1.0]\n"
        "    for _ in range(100): mujoco.mj_step(m, d)\n"
        "    calls.append((path, m.nplugin, float(d.act[1])))\n"
        "mujoco.viewer.launch_from_path = fake\n"
        "from diffbot_mj import view\n"
        "rc = view.main([])\n"
        "print('RC', rc, 'CALLS', calls)\n")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert "RC 0" in r.stdout and "diffbot_plugin.xml', 1, " in r.stdout


def test_build_requirement_pins_the_runtime_mujoco():
    # the library is compiled against the build environment's mujoco wheel: it
    # must be the version installed at run time
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    build = [r for r in cfg["build-system"]["requires"] if r.replace(" ", "").startswith("mujoco==")]
    run = [r for r in cfg["project"]["dependencies"] if r.replace(" ", "").startswith("mujoco==")]
    assert len(build) == 1 and len(run) == 1
    assert build[0].replace(" ", "") == run[0].replace(" ", "") == f"mujoco=={mujoco.mj_versionString()}"
    assert cfg["build-system"]["build-backend"] == "scikit_build_core.build"
    packages = cfg["tool"]["scikit-build"]["wheel"]["packages"]
    # the Python packages, plus the top-level data folders mapped into diffbot_mj (diffbot_mj/_data.py)
    assert {k for k in packages if "/" not in k} == {"analytic", "diffbot_mj"}
    assert {k: v for k, v in packages.items() if "/" in k} == {"diffbot_mj/mjcf": "mjcf",
                                                                "diffbot_mj/foxglove": "foxglove"}


def test_a_second_copy_of_the_library_does_not_register_twice(tmp_path):
    # loading the installed library and then a copy from elsewhere must not
    # abort the process (MuJoCo's "non-identical plugin with the same name")
    lib = _plugin.library_path()
    shutil.copy(lib, tmp_path / lib.name)
    r = _run("import ctypes, mujoco\n"
             "from diffbot_mj import _plugin\n"
             "_plugin.load()\n"
             f"mujoco.mj_loadPluginLibrary({str(tmp_path / lib.name)!r})\n"
             f"h = ctypes.CDLL({str(tmp_path / lib.name)!r})\n"
             "print('COPY-REGISTERED', h.diffbot_dcmotor_registered(), 'STATUS', h.diffbot_dcmotor_status())\n"
             "m = mujoco.MjModel.from_xml_path(str(_plugin.PLUGIN_XML)); print('NPLUGIN', m.nplugin)\n",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "COPY-REGISTERED 0 STATUS 2" in r.stdout and "NPLUGIN 1" in r.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
