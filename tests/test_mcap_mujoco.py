"""A real MuJoCo run (diffbot_mj.simulate_scenario) logged with the analytic models, checked by both clients."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import missing

from diffbot_mj.mcaplog._reader import check_file
from diffbot_mj.mcaplog import read_run, write_run
from test_mcap_demo import mujoco_trajectories

T_END = 2.0
NODE_DIR = Path(__file__).resolve().parent / "node"


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    trajs, p, xml = mujoco_trajectories("fig10", t_end=T_END)
    mj = trajs["mujoco"]
    path = tmp_path_factory.mktemp("mj") / "fig10_mujoco.mcap"
    write_run(path, trajs, p, {"scenario": "fig10", "integrator": mj.meta["integrator"], "dt": mj.meta["dt"]},
              mjcf_xml=xml)
    return path, trajs, xml


def test_a_mujoco_run_logs_and_reads_back(logged):
    path, trajs, xml = logged
    summary = check_file(path)
    assert summary["attachments"] == ["model.xml"]
    run = read_run(path)
    assert run.attachments["model.xml"] == xml.encode()
    assert run.metadata["diffbot.versions"]["mujoco"] == mujoco.__version__
    assert run.metadata["diffbot.run"]["integrator"] == trajs["mujoco"].meta["integrator"]
    for path in ("/mujoco/state.contact_normal_N", "/mujoco/state.friction_demand", "/mujoco/state.slip_m_s",
                 "/mujoco/state.attitude_rad", "/error/mujoco_minus_paper.current_A",
                 "/error/mujoco_minus_rigid.v_B_m_s"):
        assert path in run.numeric, path
    mj, pa = trajs["mujoco"], trajs["paper"]
    got = run.numeric["/error/mujoco_minus_paper.current_A"]
    k = np.searchsorted(mj.t, got["t"][-1] - 1e-9)
    assert got["i_L"][-1] == pytest.approx(mj["i_L"][k] - pa["i_L"][k], abs=1e-12)
    assert not any(c.startswith("/mujoco/state.extra") for c in run.numeric)  # every MuJoCo column has its group


def test_a_mujoco_run_passes_the_node_client(logged):
    node = shutil.which("node")
    if node is None or not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        missing("node or tests/node/node_modules absent: run `npm ci` in tests/node")
    res = subprocess.run([node, str(NODE_DIR / "check_mcap.mjs"), str(logged[0])], capture_output=True, text=True,
                         timeout=300, cwd=NODE_DIR)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["ok"]
