"""diffbot.dcmotor: the built library, its loader and entry point, the version guard, MuJoCo's viewer.

Each subprocess test runs a fresh interpreter, because a process that has
loaded (registered) the plugin once keeps it: "load() is what makes MuJoCo know
the plugin" can only be observed in a new process.
"""

import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

from diffbot_mj import native

ROOT = Path(__file__).resolve().parent.parent


def _run(code: str, env: dict | None = None, timeout: float = 60, cwd=None) -> subprocess.CompletedProcess:
    e = dict(os.environ)
    e.pop(native.ENV_LIBRARY, None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=timeout,
                          cwd=cwd or ROOT)


def test_library_is_inside_the_installed_package():
    lib = native.library_path()
    assert lib.name == "libdiffbot_dcmotor.so"
    assert lib.parent.name == "_native" and lib.parent.parent.name == "diffbot_mj"
    info = native.build_info(lib)
    assert info["plugin"] == "diffbot.dcmotor"
    assert info["mujoco_version"] == mujoco.mj_versionString()
    assert info["mujoco_version_header"] == mujoco.mj_version()


def test_load_is_idempotent_and_registers():
    a = native.load()
    b = native.load()
    assert a == b == native.library_path()
    h = ctypes.CDLL(str(a))
    assert h.diffbot_dcmotor_registered() == 1
    assert h.diffbot_dcmotor_version_header() == mujoco.mj_version()


def test_version_mismatch_is_a_clear_error():
    info = native.build_info()
    native.check_version(info)  # the running MuJoCo: fine
    built = re.escape(mujoco.mj_versionString())
    with pytest.raises(native.PluginError, match=rf"built against MuJoCo {built} .*runs MuJoCo 9\.9\.9.*pip install -e"):
        native.check_version(info, version=9009009, version_string="9.9.9")


def test_library_built_for_another_mujoco_is_refused_before_loading(tmp_path):
    # a copy of the library whose build_info says another MuJoCo: load() must
    # refuse it without loading it, so the plugin stays unknown in that process
    lib = native.library_path()
    shutil.copy(lib, tmp_path / lib.name)
    info = native.build_info(lib)
    info.update(mujoco_version="3.9.9", mujoco_version_header=3009009)
    (tmp_path / "build_info.json").write_text(json.dumps(info))
    r = _run(
        "import mujoco\n"
        "from diffbot_mj import native\n"
        "try:\n"
        "    native.load()\n"
        "except native.PluginError as e:\n"
        "    print('REFUSED', e)\n"
        "try:\n"
        "    mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML))\n"
        "except ValueError as e:\n"
        "    print('UNKNOWN', e)\n",
        env={native.ENV_LIBRARY: str(tmp_path / lib.name)})
    assert r.returncode == 0, r.stderr
    assert "REFUSED" in r.stdout and "built against MuJoCo 3.9.9" in r.stdout and mujoco.mj_versionString() in r.stdout
    assert "UNKNOWN" in r.stdout and "diffbot.dcmotor" in r.stdout


def test_missing_library_is_a_clear_error(tmp_path):
    r = _run("from diffbot_mj import native\n"
             "try:\n    native.load()\nexcept native.PluginError as e:\n    print('ERR', e)\n",
             env={native.ENV_LIBRARY: str(tmp_path / "nothing.so")})
    assert r.returncode == 0, r.stderr
    assert "ERR" in r.stdout and "not built" in r.stdout and "pip install -e ." in r.stdout


def test_import_mujoco_alone_loads_the_plugin_through_the_entry_point():
    # MuJoCo calls every mujoco.plugins entry point at the end of `import mujoco`:
    # the plugin MJCF compiles with nothing of this project imported by hand, and the
    # entry point pulled in no numpy-heavy part of it (analytic, scipy, the simulator)
    code = ("import sys, mujoco\n"
            f"m = mujoco.MjModel.from_xml_path({str(native.PLUGIN_XML)!r})\n"
            "print('NPLUGIN', m.nplugin)\n"
            "print('IMPORTED', sorted(k for k in sys.modules if k.split('.')[0] in ('diffbot_mj', 'analytic', 'scipy')))\n")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert "NPLUGIN 1" in r.stdout, r.stdout + r.stderr
    imported = set(eval(r.stdout.split("IMPORTED ", 1)[1]))
    # the package (its __init__ is lazy, through diffbot_mj.lazy: importlib alone), the loader, its data
    # lookup (diffbot_mj.mjcf is the MJCF data folder, a namespace package of importlib.resources) and the
    # error types
    assert imported <= {"diffbot_mj", "diffbot_mj.lazy", "diffbot_mj.errors", "diffbot_mj.native",
                        "diffbot_mj.resources", "diffbot_mj.mjcf"}, imported


def test_autoload_off_needs_the_loader_in_a_fresh_process():
    code = ("import mujoco\nfrom diffbot_mj import native\n"
            "try:\n    mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML)); print('LOADED-WITHOUT')\n"
            "except ValueError as e:\n    print('NEEDS-PLUGIN')\n"
            "native.load()\nm = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML))\n"
            "print('NPLUGIN', m.nplugin)\n")
    r = _run(code, env={native.ENV_AUTOLOAD: "0"})
    assert r.returncode == 0, r.stderr
    assert "NEEDS-PLUGIN" in r.stdout and "NPLUGIN 1" in r.stdout


@pytest.mark.parametrize("value", ["off", "false", "", "2", "0 1"])
def test_a_bad_autoload_value_is_named_and_loads_nothing(value):
    code = ("import mujoco\nfrom diffbot_mj import native\n"
            "try:\n    mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML)); print('LOADED')\n"
            "except ValueError:\n    print('NOT-LOADED')\n")
    r = _run(code, env={native.ENV_AUTOLOAD: value})
    assert r.returncode == 0, r.stderr
    assert "NOT-LOADED" in r.stdout, r.stdout
    assert f"{native.ENV_AUTOLOAD}={value!r}: allowed 0" in r.stderr and "nothing was loaded" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_mujocos_own_viewer_opens_the_plugin_robot_with_the_motors_working():
    # `python -m mujoco.viewer --mjcf=FILE` is launch_from_path(FILE). The window cannot open
    # here: its internal launcher is replaced by a stand-in that calls the viewer's own file
    # loader and steps the model, as the GUI's physics thread would
    code = (
        "import mujoco, mujoco.viewer as v\n"
        "calls = []\n"
        "def fake(*a, loader=None, **k):\n"
        "    m, d, path = loader()\n"
        "    d.ctrl[:] = [0.0, 1.0]\n"
        "    for _ in range(100): mujoco.mj_step(m, d)\n"
        "    calls.append((path.rsplit('/', 1)[-1], m.nplugin, float(d.act[1])))\n"
        "v._launch_internal = fake\n"
        f"v.launch_from_path({str(native.PLUGIN_XML)!r})\n"
        "print('CALLS', calls)\n")
    r = _run(code)
    assert r.returncode == 0, r.stderr
    calls = r.stdout.split("CALLS ", 1)[1]
    assert "('diffbot_plugin.xml', 1, " in calls, calls
    # 0.1 s at full duty: the right motor's current is well on its way (i = u U_0 / R at stall)
    assert float(calls.rsplit(", ", 1)[1].rstrip(")]\n")) > 1.0, calls


def test_build_requirement_pins_the_runtime_mujoco():
    # the library is compiled against the build environment's mujoco wheel: it
    # must be the version installed at run time
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    # MuJoCo comes as mujoco-core alone (bindings, libmujoco, headers; no Studio): neither list may
    # name the `mujoco` meta-package, which would pull Studio back in
    def pins(reqs, name):
        return [r.replace(" ", "") for r in reqs if r.replace(" ", "").split("=")[0].split("[")[0] == name]
    build_reqs, run_reqs = cfg["build-system"]["requires"], cfg["project"]["dependencies"]
    assert pins(build_reqs, "mujoco") == pins(run_reqs, "mujoco") == []
    build, run = pins(build_reqs, "mujoco-core"), pins(run_reqs, "mujoco-core")
    assert len(build) == 1 and len(run) == 1
    assert build[0] == run[0] == f"mujoco-core=={mujoco.mj_versionString()}"
    assert cfg["build-system"]["build-backend"] == "scikit_build_core.build"
    packages = cfg["tool"]["scikit-build"]["wheel"]["packages"]
    # the Python packages, plus the top-level data folders mapped into diffbot_mj (diffbot_mj/resources.py)
    assert {k for k in packages if "/" not in k} == {"analytic", "diffbot_mj"}
    assert {k: v for k, v in packages.items() if "/" in k} == {"diffbot_mj/mjcf": "mjcf",
                                                                "diffbot_mj/foxglove": "foxglove"}


def test_a_second_copy_of_the_library_does_not_register_twice(tmp_path):
    # loading the installed library and then a copy from elsewhere must not
    # abort the process (MuJoCo's "non-identical plugin with the same name")
    lib = native.library_path()
    shutil.copy(lib, tmp_path / lib.name)
    r = _run("import ctypes, mujoco\n"
             "from diffbot_mj import native\n"
             "native.load()\n"
             f"mujoco.mj_loadPluginLibrary({str(tmp_path / lib.name)!r})\n"
             f"h = ctypes.CDLL({str(tmp_path / lib.name)!r})\n"
             "print('COPY-REGISTERED', h.diffbot_dcmotor_registered(), 'STATUS', h.diffbot_dcmotor_status())\n"
             "m = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML)); print('NPLUGIN', m.nplugin)\n",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "COPY-REGISTERED 0 STATUS 2" in r.stdout and "NPLUGIN 1" in r.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
