"""The contact law's parameters on a run without the law: every such run is one without the robot of real parts,
so ``check_used`` names them and exits 2 before anything runs (no separate law-only check is needed)."""

from __future__ import annotations

import pytest

from analytic.overrides import LAW_ONLY, REAL_ONLY
from diffbot_mj.cli import main


def test_every_law_parameter_is_a_real_only_one():
    assert set(LAW_ONLY) <= set(REAL_ONLY)


@pytest.mark.parametrize("argv", [
    ["steady-state", "--case", "A"],
    ["simulate", "--scenario", "fig9", "--model", "rigid", "--out", "out"],
    ["simulate", "--scenario", "fig9", "--model", "mujoco", "--physics", "paper", "--out", "out"],
    ["simulate", "--scenario", "fig9", "--model", "drake", "--physics", "paper", "--out", "out"],
    ["compare", "--scenario", "fig9", "--physics", "paper", "--out", "out"],
    ["sweep", "--scenario", "fig9", "--grid", "R_z=0.1,0.2", "--physics", "paper", "--out", "out"],
])
@pytest.mark.parametrize("name", LAW_ONLY)
def test_a_law_parameter_on_a_run_without_the_law_is_refused_by_name(argv, name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv + ["--set", f"{name}=1"]) == 2
    err = capsys.readouterr().err
    assert name in err and "--physics real" in err, err
    assert list(tmp_path.iterdir()) == []    # nothing written, not even the --out folder
