"""The main job in its fast mode: every plot, render, log and the report are produced."""

import json

import pytest
from PIL import Image

from analytic import CASES, SCENARIOS
from diffbot_mj.run_all import run_all


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runall")
    rc = run_all(out, fast=True)
    return out, rc


def test_exit_status_and_summary(fast_run):
    out, rc = fast_run
    summary = json.loads((out / "summary.json").read_text())
    assert rc == (0 if summary["ok"] else 1)
    assert set(summary["scenarios"]) == set(SCENARIOS) and set(summary["cases"]) == set(CASES)
    assert summary["ok"], summary["failures"]
    for phase in ("simulation", "rendering", "plotting", "logging", "total"):
        assert summary["timings_s"][phase] >= 0


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_artifact(fast_run, name):
    out, _ = fast_run
    d = out / name
    for f in (f"{name}_dynamics.png", f"{name}_dynamics.svg", f"{name}_trajectory.png", f"{name}_trajectory.svg",
              f"{name}_topdown.png", f"{name}_chase.gif", "run.mcap", "metrics.json", "trajectory.csv",
              "trajectory_rigid.csv", "trajectory_paper.csv"):
        assert (d / f).stat().st_size > 0, f
    gif = Image.open(d / f"{name}_chase.gif")
    assert gif.n_frames >= 20
    top = Image.open(d / f"{name}_topdown.png")
    assert top.size == (640, 640)


def test_report(fast_run):
    out, _ = fast_run
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for c in CASES.values():
        assert c.table in md
    for s in SCENARIOS:
        assert f"{s}/{s}_topdown.png" in md and f"src='{s}/{s}_topdown.png'" in html
        assert f"{s}/run.mcap" in md
    assert "mujoco:" in md and "git commit" in md and '"k_omega"' in md
    assert md.count("| i_L | rigid |") == len(SCENARIOS)


def test_one_experiment_script_runs_alone(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "comparisons" / "table_iv.py"), "--out", str(tmp_path), "--fast"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "caseB" / "metrics.json").exists()
