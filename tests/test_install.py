"""Package data, version and entry points in this (editable) install; the wheel: test_install_wheel.py."""

import json
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from diffbot_mj import resources
from diffbot_mj.errors import UsageError

ROOT = Path(__file__).resolve().parents[1]


def test_package_data_found_through_importlib_resources():
    from diffbot_mj import robot, native

    d = resources.mjcf_dir()
    assert d == (ROOT / "mjcf" / "diffbot")            # editable: the source folder, not a copy
    assert robot.MJCF_DIR == native.MJCF_DIR == d
    assert {"scene.xml", "diffbot.xml", "diffbot_plugin.xml"} <= {p.name for p in d.iterdir()}
    lay = resources.layout_path()
    assert lay == ROOT / "foxglove" / "diffbot-layout.json"
    assert json.loads(lay.read_text())


def test_missing_package_data_is_a_named_usage_error():
    with pytest.raises(resources.DataError, match=r"diffbot_mj/mjcf/diffbot/nothing\.xml is missing") as e:
        resources.data_path("mjcf", "diffbot", "nothing.xml")
    assert isinstance(e.value, UsageError)
    with pytest.raises(resources.DataError, match=r"diffbot_mj/nowhere is not installed"):
        resources.data_path("nowhere")


def test_py_typed_markers():
    assert (ROOT / "diffbot_mj" / "py.typed").is_file() and (ROOT / "analytic" / "py.typed").is_file()


def test_version_from_the_installed_metadata(capsys):
    from diffbot_mj.cli import main

    want = f"diffbot-mj {metadata.version('diffbot-mj')} (mujoco {metadata.version('mujoco-core')})"
    assert main(["--version"]) == 0 and capsys.readouterr().out.strip() == want
    r = subprocess.run([sys.executable, "-m", "diffbot_mj", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == want


def test_python_dash_m_is_the_diffbot_command(tmp_path):
    r = subprocess.run([sys.executable, "-m", "diffbot_mj", "simulate", "--scenario", "fig9", "--dt", "0.01",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"with its layout {tmp_path / 'layout.json'})" in r.stdout and (tmp_path / "layout.json").is_file()
    bad = subprocess.run([sys.executable, "-m", "diffbot_mj", "simulate", "--scenario", "fig99", "--out", "x"],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert bad.returncode == 2 and "invalid choice" in bad.stderr
