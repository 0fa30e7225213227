"""``diffbot identify`` as a user runs it: CSV and MCAP logs, its four files, exit codes 0 / 1 / 2."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import analytic
from analytic.overrides import resolve
from diffbot_mj.cli import main

DIFFBOT = Path(sys.executable).with_name("diffbot")
# fig8-10's geometry (a CSV has no parameters), with the centre of gravity on the axle (l_T = 0): the robot
# the paper model describes exactly, as clean_log is (else the paper fit of a turning run is model_error)
GEOM = ["--set", "l_L=0.05", "--set", "l_P=0.05", "--set", "l_T=0"]
SPEC_KEYS = {"model", "free", "estimates", "stderr", "interval95", "correlation", "residual_rms",
             "condition_number", "status"}


@pytest.fixture(scope="module")
def clean_log(tmp_path_factory):
    """fig9 on the paper model with R = 2.4, l_T = 0, at 100 Hz (a lower rate than the 1 kHz default), noiseless."""
    d = tmp_path_factory.mktemp("log")
    tr = analytic.simulate_scenario("fig9", analytic.PAPER.replace(R=2.4, R_z=0.3, l_T=0.0), dt=0.01)
    return tr.write_csv(d / "trajectory.csv")


def with_noise(path, out, level=0.01, seed=3, offsets=None):
    """The CSV at ``path`` with Gaussian noise of ``level`` x each fitted signal's peak (and offsets) added."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    a = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    rng = np.random.default_rng(seed)
    for s in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"):
        k = header.index(s)
        peak = np.max(np.abs(a[:, k]))
        a[:, k] += level * peak * rng.standard_normal(a.shape[0]) + (offsets or {}).get(s, 0.0) * peak
    out.write_text(lines[0] + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in a) + "\n")
    return out


@pytest.fixture(scope="module")
def csv_log(clean_log, tmp_path_factory):
    """clean_log with 1 % noise: what a sensor gives."""
    return with_noise(clean_log, tmp_path_factory.mktemp("noisy") / "trajectory.csv")


def run(argv, cwd):
    """main() from inside ``cwd`` (to catch stray files)."""
    import os

    old = os.getcwd()
    os.chdir(cwd)
    try:
        return main(argv)
    finally:
        os.chdir(old)


def test_csv_fit_writes_its_files_loadable_and_nothing_else(csv_log, tmp_path, capsys):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    out = tmp_path / "out"
    rc = run(["identify", "--log", str(csv_log), "--free", "R,R_z", "--out", str(out), *GEOM], cwd)
    assert rc == 0, capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == ["acf.png", "fit.png", "identified.toml", "identify.html",
                                                       "identify.json", "identify.md", "manifest.json",
                                                       "residuals.png"]
    assert list(cwd.iterdir()) == []
    d = json.loads((out / "identify.json").read_text())
    assert SPEC_KEYS <= set(d)
    assert d["status"] == "ok" and d["model"] == "paper" and d["free"] == ["R", "R_z"]
    assert d["noiseless"] is False and set(d["residual_checks"]) == set(d["residual_rms"])
    assert d["holdout"]["dof"] == 2 and d["holdout"]["failed"] is False
    for n, truth in (("R", 2.4), ("R_z", 0.3)):
        lo, hi = d["interval95"][n]
        assert lo <= d["estimates"][n] <= hi
        assert lo <= truth <= hi            # seed 3: inside; a wrong fit or interval would miss
    assert np.array(d["correlation"]).shape == (2, 2)
    assert set(d["residual_rms"]) == {"i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"}
    # the TOML loads with --params: every name known, the fitted values exact
    p = resolve(out / "identified.toml")
    assert p.R == d["estimates"]["R"] and p.R_z == d["estimates"]["R_z"] and p.l_L == 0.05
    assert "NaN" not in (out / "identify.json").read_text() and "Infinity" not in (out / "identify.json").read_text()
    toml = (out / "identified.toml").read_text()
    assert f"# log: {csv_log}" in toml and "# status: ok" in toml
    md = (out / "identify.md").read_text()
    assert "| R | ohm |" in md
    assert (out / "residuals.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_mcap_log_starts_from_its_own_parameters(tmp_path, capsys):
    log_dir = tmp_path / "sim"
    assert main(["simulate", "--scenario", "fig10", "--out", str(log_dir), "--dt", "0.01", "--set", "K=0.12"]) == 0
    out = tmp_path / "out"
    # the log's metadata gives l_L = l_P = 0.05 and K = 0.12; --set moves K's start away
    rc = main(["identify", "--log", str(log_dir / "run.mcap"), "--free", "K", "--set", "K=0.1", "--out", str(out)])
    err = capsys.readouterr().err
    # a simulated log has no noise: the estimate is exact, its interval means nothing, and the tool says so
    assert rc == 1, err
    assert "note: --model paper (the log is the analytic paper model's robot" in err
    d = json.loads((out / "identify.json").read_text())
    assert d["status"] == "noiseless" and d["noiseless"] is True and d["model"] == "paper"
    assert d["start"]["K"] == 0.1
    assert d["estimates"]["K"] == pytest.approx(0.12, rel=1e-9)


def test_rank_deficient_fit_exits_1_and_still_writes_its_report(clean_log, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["identify", "--log", str(clean_log), "--free", "r,p_G", "--out", str(out), *GEOM,
               "--set", "R=2.4", "--set", "R_z=0.3"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "rank-deficient" in err and "r*p_G is not seen" in err
    d = json.loads((out / "identify.json").read_text())
    assert d["status"] == "rank-deficient+noiseless"
    assert d["stderr"] == {"r": None, "p_G": None} and d["interval95"] == {"r": None, "p_G": None}
    assert d["identified"][0]["combination"] == "p_G/r"
    assert d["identified"][0]["value"] == pytest.approx(25 / 0.05, rel=1e-9)
    assert "not identified alone" in (out / "identified.toml").read_text()


@pytest.mark.parametrize("argv, text", [
    (["--log", "{missing}", "--free", "R"], "no such file"),
    (["--log", "{csv}", "--free", ""], "one or more parameter names"),
    (["--log", "{csv}", "--free", "R,Q"], "unknown parameter(s) Q"),
    (["--log", "{csv}", "--free", "mu"], "parameter mu cannot be free"),
    (["--log", "{csv}", "--free", "R", "--set", "R=-1"], "outside its range"),
    (["--log", "{csv}", "--free", "R", "--robot", "mujoco"], "--robot"),
    (["--log", "{csv}", "--free", "R", "--params", "{missing}"], "no such file"),
    (["--log", "{bad}", "--free", "R"], "missing column(s) i_P, omega_B"),
    (["--log", "{txt}", "--free", "R"], "unknown format '.txt'"),
    (["--log", "{empty}", "--free", "R"], "is empty (0 bytes"),
])
def test_bad_input_exits_2_naming_it(argv, text, csv_log, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    lines = csv_log.read_text().splitlines()
    header = lines[0].split(",")
    keep = [k for k, c in enumerate(header) if c not in ("i_P", "omega_B")]
    bad.write_text("\n".join(",".join(line.split(",")[k] for k in keep) for line in lines[:50]) + "\n")
    (tmp_path / "log.txt").write_text("t\n0\n")
    (tmp_path / "empty.csv").write_text("")
    subs = {"{missing}": str(tmp_path / "nope.mcap"), "{csv}": str(csv_log), "{bad}": str(bad),
            "{txt}": str(tmp_path / "log.txt"), "{empty}": str(tmp_path / "empty.csv")}
    argv = [subs.get(a, a) for a in argv]
    out = tmp_path / "out"
    assert main(["identify", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err
    assert not out.exists()


def test_console_script_exit_code_and_no_traceback(tmp_path):
    r = subprocess.run([str(DIFFBOT), "identify", "--log", str(tmp_path / "x.csv"), "--free", "R", "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert "diffbot identify: error: --log" in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_input_edge_between_samples_is_refused(tmp_path):
    """fig10 switches u_L at t = 10 s; at a 3 ms step that edge falls between two samples."""
    from diffbot_mj.errors import UsageError
    from diffbot_mj.identify._logs import check_scenario_edges
    from analytic.identify import LogData

    n = 4001
    log = LogData(np.arange(n) * 0.003, np.zeros((n, 2)), np.zeros((n, 6)))
    with pytest.raises(UsageError, match=r"switches at t = 10 s, between the samples 9.999 s and 10.002 s"):
        check_scenario_edges(log, "fig10", tmp_path / "run.mcap")
    check_scenario_edges(LogData(np.arange(n) * 0.005, np.zeros((n, 2)), np.zeros((n, 6))), "fig10",
                          tmp_path / "run.mcap")


def test_fisher_mode_fits_nothing_and_writes_its_tables(csv_log, tmp_path, capsys):
    out = tmp_path / "fisher"
    rc = main(["identify", "--log", str(csv_log), "--free", "R,R_z,r,p_G", "--fisher", "--out", str(out), *GEOM])
    assert rc == 0, capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == ["fisher.json", "fisher.md", "manifest.json"]
    d = json.loads((out / "fisher.json").read_text())
    assert d["rel_stderr_joint"]["r"] is None and d["rel_stderr_joint"]["p_G"] is None
    assert 0 < d["rel_stderr_alone"]["R"] < 1e-2 and d["rel_stderr_joint"]["R"] > 0
    assert main(["identify", "--log", str(csv_log), "--free", "R", "--fisher", "--noise", "2", "--out",
                 str(tmp_path / "x"), *GEOM]) == 2
    assert "--noise 2.0" in capsys.readouterr().err


def test_sigint_exits_130_leaving_no_partial_file(csv_log, tmp_path):
    import signal
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen([str(DIFFBOT), "identify", "--log", str(csv_log), "--free", "R,L,K,R_z,k_omega",
                             "--model", "rigid", "--out", str(out), *GEOM], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stderr.readline()          # the CSV note, printed just before the (~10 s) rigid fit starts
    assert first.startswith("note: a CSV carries no parameters"), first
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted by SIGINT" in err and "Traceback" not in err
    assert not out.exists() or not any(p.name.startswith(".") for p in out.iterdir())
