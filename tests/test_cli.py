"""The diffbot command line, run as a user would (a real process for the console script)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import analytic
from analytic import COLUMNS
from analytic.trajectory import CSV_FORMAT
from diffbot_mj.cli import main

ROOT = Path(__file__).resolve().parents[1]
DIFFBOT = Path(sys.executable).with_name("diffbot")


def test_console_script_exists_and_runs():
    assert DIFFBOT.exists(), f"{DIFFBOT} missing: is the project installed into this venv?"
    out = subprocess.run([str(DIFFBOT), "steady-state", "--case", "C", "--json"], capture_output=True, text=True,
                         check=True)
    data = json.loads(out.stdout)
    assert list(data) == ["i_L", "i_P", "omega_L", "omega_P", "M_L", "M_P", "v_B", "omega_B"]
    ref = analytic.steady_state(analytic.get_case("C").params(), 1.0, 0.0)
    assert data == pytest.approx(ref, rel=1e-15)


def _rounded(a):
    return np.vectorize(lambda v: float(CSV_FORMAT % v))(a)


@pytest.mark.parametrize("model", ["paper", "rigid"])
def test_simulate_writes_the_trajectory_csv(tmp_path, capsys, model):
    assert main(["simulate", "--scenario", "fig9", "--model", model, "--out", str(tmp_path), "--dt", "0.01"]) == 0
    printed = capsys.readouterr().out
    path = tmp_path / "trajectory.csv"
    assert str(path) in printed
    with open(path) as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == COLUMNS
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (2001, len(COLUMNS))
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(20.0)
    np.testing.assert_allclose(np.diff(data[:, 0]), 0.01, rtol=1e-9)
    ref = analytic.simulate_scenario("fig9", model=model, dt=0.01)
    # exactly the reference rounded by the CSV format (analytic.trajectory.CSV_FORMAT)
    np.testing.assert_array_equal(data, _rounded(ref.select(COLUMNS)))


def test_simulate_with_set_override(tmp_path):
    assert main(["simulate", "--scenario", "fig9", "--out", str(tmp_path), "--dt", "0.1", "--set", "R_z=0"]) == 0
    tr = analytic.Trajectory.read_csv(tmp_path / "trajectory.csv")
    ref = analytic.simulate_scenario("fig9", analytic.PAPER.replace(R_z=0.0), dt=0.1)
    np.testing.assert_array_equal(tr.data, _rounded(ref.select(COLUMNS)))


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "fig12", "--out", "x"],
    ["simulate", "--scenario", "fig8", "--model", "bicycle", "--out", "x"],
    ["steady-state", "--case", "E"],
])
def test_unknown_choice_exits_2(argv, capsys):
    assert main(argv) == 2          # main() returns the exit code; argparse's SystemExit does not escape it
    assert "invalid choice" in capsys.readouterr().err


def test_bad_dt_is_a_clear_error(tmp_path, capsys):
    assert main(["simulate", "--scenario", "fig8", "--out", str(tmp_path), "--dt", "0.003"]) == 2
    assert "not a whole number of steps" in capsys.readouterr().err
    assert not (tmp_path / "trajectory.csv").exists()


def test_params_toml(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text("R_z = 0.0\n")
    assert main(["steady-state", "--case", "B", "--json", "--params", str(f)]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got == pytest.approx(analytic.steady_state(analytic.get_case("B").params(analytic.PAPER.replace(R_z=0)),
                                                      0, 1))


def test_params_listing(capsys):
    assert main(["params"]) == 0
    out = capsys.readouterr().out
    assert "k_omega" in out and "Table I" in out and "allowed >= 0" in out


def test_simulate_mujoco_and_compare(tmp_path, capsys):
    # dt = 2 ms keeps this quick (10000 RK4 steps); the agreement numbers are tested elsewhere.
    assert main(["simulate", "--scenario", "fig8", "--model", "mujoco", "--dt", "0.002", "--out", str(tmp_path / "s"),
                 "--csv-hz", "500"]) == 0
    tr = analytic.Trajectory.read_csv(tmp_path / "s" / "trajectory.csv")
    assert tr.columns == COLUMNS and tr.data.shape == (10001, len(COLUMNS))
    ref = analytic.simulate_scenario("fig8", model="rigid", dt=0.002)
    assert np.max(np.abs(tr["y_B"] - ref["y_B"])) < 1e-4
    contacts = analytic.Trajectory.read_csv(tmp_path / "s" / "contacts.csv")
    assert {"N_L", "N_P", "N_K", "fd_L", "fd_P", "slip_L", "slip_P"} <= set(contacts.columns)
    assert main(["compare", "--scenario", "fig8", "--dt", "0.002", "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "verdict: OK" in out
    metrics = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert metrics["ok"] and set(metrics["models"]) == {"rigid", "paper"}


def test_compare_failure_exits_1_and_names_the_assumption(tmp_path, capsys):
    # mu = 0.5 cannot carry fig9's yaw drag (demand 5.6): slip, named.
    rc = main(["compare", "--scenario", "fig9", "--dt", "0.002", "--set", "mu=0.5", "--out", str(tmp_path)])
    assert rc == 1
    err = capsys.readouterr().err
    assert "FAIL: friction demand within mu" in err
