"""The log as Foxglove's JavaScript libraries read it (tests/node/check_mcap.mjs), and `mcap doctor` if installed.

Needs Node >= 20 and `npm ci` in tests/node (the setup script runs it); skipped, saying so,
without them. `mcap doctor` (the official Go CLI) is run only if an `mcap` binary is on PATH.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import missing

from diffbot_mj.mcaplog._reader import check_file
from diffbot_mj.mcaplog import read_run
from test_mcap_demo import write_broken_tf_file, write_demo

NODE_DIR = Path(__file__).resolve().parent / "node"
NODE = shutil.which("node")


def _need_node():
    if NODE is None:
        missing("node is not installed (Node >= 20 is needed for the JavaScript client check)")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        missing("tests/node/node_modules is absent: run `npm ci` in tests/node")


def _node_check(path) -> subprocess.CompletedProcess:
    return subprocess.run([NODE, str(NODE_DIR / "check_mcap.mjs"), str(path)], capture_output=True, text=True,
                          timeout=300, cwd=NODE_DIR)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    path = tmp_path_factory.mktemp("node") / "fig10.mcap"
    write_demo(path, scenario="fig10", t_end=6.0, mjcf_xml="<mujoco model='diffbot'/>", chunk_span_s=0.5,
               logs=[(6.0, "INFO", "fig10 done", "demo"), (6.0, "WARNING", "friction demand 0.93 > 0.9", "feasibility"),
                     (6.0, "ERROR", "check failed: i_L rms 0.2 A > 0.1 A", "compare")])
    return path


def test_node_client_decodes_validates_and_counts_everything(fresh):
    _need_node()
    res = _node_check(fresh)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    py = check_file(fresh)
    assert out["ok"] and out["messages"] == py["messages"] and out["chunks"] == py["chunks"]
    topics = py["topics"]
    assert out["validated"]["foxglove.FrameTransforms"] == topics["/tf"]
    assert out["validated"]["foxglove.SceneUpdate"] == (topics["/scene/robots"] + topics["/scene/traces"]
                                                       + topics["/scene/traces_tail"])
    assert out["validated"]["foxglove.Log"] == topics["/log"] == 3
    assert out["frames"] == py["frames"]
    assert "diffbot.run_end" in out["metadata"]
    assert out["attachments"] == ["model.xml"]
    assert "diffbot.versions" in out["metadata"]
    # the numeric message paths Foxglove's plots use are those the Python reader and the layout name
    want: dict[str, list[str]] = {}
    for path, cols in read_run(fresh).numeric.items():
        topic = path.split(".")[0]
        want.setdefault(topic, []).extend(f"{path}.{c}" for c in cols if c != "t")
    assert out["paths"] == want
    assert set(want) == {"/mujoco/state", "/paper/state", "/rigid/state", "/error/mujoco_minus_paper",
                         "/error/mujoco_minus_rigid"}
    assert "/mujoco/state.current_A.i_L" in want["/mujoco/state"]


def test_node_client_finds_a_broken_tf_tree(tmp_path):
    _need_node()
    res = _node_check(write_broken_tf_file(tmp_path / "bad.mcap"))
    assert res.returncode == 1 and "not reaching world: mujoco/base_link" in res.stderr, res.stderr


def test_node_client_refuses_a_cut_file(fresh, tmp_path):
    _need_node()
    data = fresh.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    res = _node_check(cut)
    assert res.returncode == 1, res.stdout


def test_mcap_doctor(fresh):
    mcap = shutil.which("mcap")
    if mcap is None:
        pytest.skip("the official mcap CLI is not on PATH (the Go module proxy here refuses "
                    "github.com/foxglove/mcap/go/cli/mcap: 403)")
    res = subprocess.run([mcap, "doctor", str(fresh)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
