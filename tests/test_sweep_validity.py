"""The sweep as a validity map: predicted and emergent verdicts per grid point, the error against
the rigid-body model, constant inputs as grid names, --physics, --converge, the heat map."""

import csv
import json
import math
import time

import pytest

import diffbot_mj
from analytic import PAPER, Constant, get_scenario
from analytic.limits import base_params
from diffbot_mj import sweep as sw
from diffbot_mj.sweep import _figures as sweep_figures
from diffbot_mj.sweep import _point as sweep_point
from diffbot_mj.sweep import _report as sweep_report
from diffbot_mj.cli import main
from diffbot_mj.events import onset_tolerance

FIG9 = get_scenario("fig9")

# Budget of max_rel_error_vs_rigid inside the no-slip regime (fig9, paper world, dt = 1 ms, 20 s):
# measured 7.726e-6 (the soft-contact sideslip residual, linear in dt: docs/limits.md); the bound
# leaves 30 %. Outside it the robot's path departs from the rigid one entirely: measured 1.47
# (mu = 5.5) and 1.68 (mu = 5.0), so > 0.5 separates the two by five decades.
VALID_ERROR_MAX = 1e-5
SLIP_ERROR_MIN = 0.5


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_slip_boundary_of_fig9_over_mu_lies_in_the_same_grid_interval(capsys):
    """Peak friction demand 5.586: prediction and MuJoCo both say slip, slip, valid, valid."""
    t0 = time.perf_counter()
    oc = sw.run_in_memory("fig9", {"mu": [5.0, 5.5, 5.7, 6.0]}, threads=2)
    seconds = time.perf_counter() - t0
    rows = oc.rows
    assert oc.ok, oc.failure()
    assert [r["predicted"] for r in rows] == ["slip", "slip", "valid", "valid"]
    assert [r["emergent"] for r in rows] == ["slip", "slip", "valid", "valid"]
    for r in rows[:2]:
        # onsets measured (0.999 mu held 5 ms on both sides): 6.787 / 6.789 s (mu 5) and 12.459 / 12.472 s
        # (mu 5.5): within max(5 ms, 2 %)
        assert abs(r["first_event_t_mujoco"] - r["first_event_t_predicted"]) <= onset_tolerance(
            r["first_event_t_predicted"]), r
        assert r["max_rel_error_vs_rigid"] > SLIP_ERROR_MIN, r
        assert "first event slip left_wheel" in r["notes"] and "within" in r["notes"]
    for r in rows[2:]:
        assert r["first_event_t_predicted"] is None and r["first_event_t_mujoco"] is None
        assert 0 < r["max_rel_error_vs_rigid"] <= VALID_ERROR_MAX, r
    assert all(r["converged"] is None for r in rows)          # not asked for
    with capsys.disabled():
        print(f"\nfig9 mu grid: {seconds / len(rows):.2f} s per point (20 s each, 2 threads, wall)")


def test_cli_writes_the_validity_columns_and_a_heat_map(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "S"
    rc = main(["sweep", "--scenario", "fig9", "--grid", "mu=1,20", "--grid", "u_P=0.5,1", "--t-end", "2",
               "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "validity.png, validity.svg" in cap.out
    with open(out / "sweep.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["index", "mu", "u_P", "status", "status_reason", *sweep_point.RESULT_COLUMNS, "notes",
                      "predicted", "emergent", "first_event_t_predicted", "first_event_t_mujoco",
                      "max_rel_error_vs_rigid", "converged"]
    rows = _csv(out / "sweep.csv")
    by = {(float(r["mu"]), float(r["u_P"])): r for r in rows}
    # mu = 1 slips within the first second (measured onsets, predicted / MuJoCo: 1.023 / 1.022 s at
    # u_P = 0.5, 0.226 / 0.225 s at u_P = 1); mu = 20 holds
    for u in (0.5, 1.0):
        assert by[(1.0, u)]["predicted"] == by[(1.0, u)]["emergent"] == "slip"
        assert by[(20.0, u)]["predicted"] == by[(20.0, u)]["emergent"] == "valid"
        assert by[(20.0, u)]["first_event_t_mujoco"] == ""
    assert float(by[(1.0, 1.0)]["first_event_t_mujoco"]) < float(by[(1.0, 0.5)]["first_event_t_mujoco"])
    assert all(r["converged"] == "" for r in rows)
    png, svg = (out / "validity.png").read_bytes(), (out / "validity.svg").read_text()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    md = (out / "sweep.md").read_text()
    assert "agree at 4 of 4 ok point(s)" in md
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S"]


def test_map_files_are_reproducible_and_a_one_parameter_map_marks_the_boundary(tmp_path):
    spec = sw.make_spec("fig9", {"mu": [1.0, 20.0]}, t_end=0.5)
    oc = sw.run_to_folder(spec, tmp_path / "a", progress=None)
    assert oc.ok
    md = (tmp_path / "a" / "sweep.md").read_text()
    assert "predicted: slip at mu = 1, valid at 20." in md and "MuJoCo: slip at mu = 1, valid at 20." in md
    sw.run_to_folder(spec, tmp_path / "b", progress=None)
    # the SVG carries no date: equal sweeps give equal maps
    assert (tmp_path / "a" / "validity.svg").read_bytes() == (tmp_path / "b" / "validity.svg").read_bytes()


def test_constant_inputs_replace_the_scenarios_inputs():
    oc = sw.run_in_memory("fig9", {"u_L": [0.5], "u_P": [-0.5]}, t_end=1.0, threads=1)
    (row,) = oc.rows
    assert row["status"] == "ok"
    sc = FIG9.__class__("spin", Constant(0.5), Constant(-0.5), 1.0, FIG9.l_L, FIG9.l_P, FIG9.alpha0)
    tr = diffbot_mj.simulate_scenario(sc, PAPER)
    assert row["x_B"] == tr["x_B"][-1] and row["y_B"] == tr["y_B"][-1]
    # a spin on the spot (B at the axle's middle): B stays put, the heading turns clockwise (left
    # wheel forward; measured -0.170 rad in the first second, the rotors' inertia J makes it slow)
    assert math.hypot(row["x_B"] - tr["x_B"][0], row["y_B"] - tr["y_B"][0]) < 1e-3
    assert math.remainder(row["alpha"] - FIG9.alpha0, 2 * math.pi) < -0.1
    assert row["predicted"] == row["emergent"] == "valid"


@pytest.mark.parametrize("args, message", [
    (["--grid", "u_L=1.5"], "--grid u_L=1.5: a constant input is a duty, allowed -1 .. 1"),
    (["--grid", "u_P=x"], "parameter u_P = 'x' is not a number"),
    (["--grid", "uL=0.5"], "unknown parameter name 'uL'"),
    (["--grid", "mu=1", "--physics", "sim"], "invalid choice: 'sim'"),
    (["--grid", "mu=1", "--converge", "--integrator", "euler"], "--converge with --integrator euler"),
])
def test_bad_validity_options_are_named_errors_and_write_nothing(args, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--scenario", "fig9", *args, "--out", "x"]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_no_prediction_where_the_paper_world_adds_its_outrigger():
    """l_T = 0: the paper world adds a second caster; four contacts, no load prediction."""
    oc = sw.run_in_memory("fig9", {"l_T": [0.0, 0.02]}, t_end=1.0, threads=1)
    off, on = oc.rows
    assert off["status"] == on["status"] == "ok"
    assert off["predicted"] is None and "no prediction: physics='paper' adds an outrigger caster" in off["notes"]
    assert off["emergent"] == "valid" and off["max_rel_error_vs_rigid"] <= VALID_ERROR_MAX
    assert on["predicted"] == on["emergent"] == "valid"


def test_real_physics_starts_from_its_own_base_and_finds_the_caster_lift_off(tmp_path, capsys):
    """--physics real: mu 1 by default; fig9's start lifts the caster (predicted at 0.018 s, in MuJoCo
    0.108 s under default contacts: docs/limits.md explains the lag; the note says OUTSIDE)."""
    out = tmp_path / "R"
    assert main(["sweep", "--scenario", "fig9", "--physics", "real", "--grid", "gear_sense=-1,1",
                 "--t-end", "0.5", "--out", str(out)]) == 0, capsys.readouterr().err
    man = json.loads((out / "sweep.manifest.json").read_text())
    assert man["physics"] == "real" and man["params"]["mu"] == base_params("real").mu == 1.0
    rows = _csv(out / "sweep.csv")
    assert all(r["status"] == "ok" for r in rows)
    assert all(r["predicted"] in sweep_point.VERDICTS and r["emergent"] in sweep_point.VERDICTS for r in rows)
    plus = [r for r in rows if float(r["gear_sense"]) == 1.0][0]
    assert plus["predicted"] == plus["emergent"] == "lift_off"
    assert "first event lift_off caster" in plus["notes"]


def test_converge_judges_the_points_outside_the_no_slip_regime():
    """fig9 mu = 1 (paper world): ``converged`` is MuJoCo's first event by first crossing converged in dt
    (experiment.converged_first_event), as the verdicts define it. Measured: the right wheel's slip crosses at
    225.00 ms at dt = 1 ms and at dt/2 (the held onset moved 10 ms, 0.225 -> 0.235 s: the old column judged
    it, and every other quantity, under dt/2, half the time constant and the other cone, and said 'false').
    mu = 20: no event, not checked (its slip speeds are residuals of order dt)."""
    from diffbot_mj.experiment import converged_first_event

    oc = sw.run_in_memory("fig9", {"mu": [1.0, 20.0]}, t_end=1.0, threads=2, converge=True)
    slip, held = oc.rows
    assert slip["emergent"] == "slip" and slip["converged"] == "true"
    assert ("MuJoCo's first event converged in dt: slip right_wheel 225.00 ms at dt = 1 ms, slip right_wheel "
            "225.00 ms at dt = 0.5 ms") in slip["notes"], slip["notes"]
    # the column is that study, at the point's own contact and window
    c = converged_first_event("mujoco", FIG9, PAPER.replace(mu=1.0), 1e-3, sweep_point.first_event_window(0.225, 1.0),
                              physics="paper")
    assert c["converged"] and [r["event"]["t"] for r in c["runs"]] == pytest.approx([0.225, 0.225])
    assert held["emergent"] == "valid" and held["converged"] is None
    assert "converged not checked" in held["notes"]


def test_converged_is_judged_at_the_point_s_own_contact_law(monkeypatch):
    """--physics real: the point runs the stated contact law and its first event is converged at that law
    (before, with Drake the point ran the law and its ``converged`` reran MuJoCo's solver contact, whose
    onset is 108 ms, not 65). Measured: caster lift-off 65.00 ms at dt and dt/2 (k_wheel 6e4 N/m), 33.00 /
    32.50 ms (6e5 N/m). An onset that does not settle is 'false' (the study's answer stubbed here: no
    point of this robot that MuJoCo can step at 1 ms fails to converge in three halvings)."""
    from diffbot_mj import experiment
    from diffbot_mj.experiment import _converge as converge

    oc = sw.run_in_memory("fig9", {"k_wheel": [6e4, 6e5]}, base_params("real"), t_end=0.3, threads=2, physics="real",
                  converge=True)
    soft, stiff = oc.rows
    assert (soft["converged"], soft["first_event_t_mujoco"]) == ("true", pytest.approx(0.065))
    assert "lift_off caster 65.00 ms at dt = 1 ms, lift_off caster 65.00 ms at dt = 0.5 ms" in soft["notes"]
    assert (stiff["converged"], stiff["first_event_t_mujoco"]) == ("true", pytest.approx(0.033))
    assert "lift_off caster 33.00 ms at dt = 1 ms, lift_off caster 32.50 ms at dt = 0.5 ms" in stiff["notes"]

    def unsettled(sim, sc, base, dt, t_end, max_halvings=converge.MAX_HALVINGS, physics="real"):
        runs = [{"dt": dt / 2**k, "event": {"kind": "lift_off", "contact": "caster", "t": 0.06 + 0.01 * k},
                 "trusted": True} for k in range(max_halvings + 1)]
        return {"converged": False, "event": runs[-1]["event"], "dt": runs[-1]["dt"], "runs": runs}

    # the sweep's point reads the study through the experiment's door, where it is looked up at each call
    monkeypatch.setattr(experiment, "converged_first_event", unsettled)
    row = sw.run_in_memory("fig9", {"k_wheel": [6e4]}, base_params("real"), t_end=0.3, threads=1, physics="real",
                   converge=True).rows[0]
    assert row["converged"] == "false" and "MuJoCo's first event not converged in dt" in row["notes"]


@pytest.mark.skipif(not __import__("importlib").util.find_spec("pydrake"), reason="Drake not installed")
def test_converged_and_the_verdict_are_one_study_with_drake():
    """With Drake the three-way verdict's MuJoCo study at the law is the ``converged`` column (one set of runs):
    they cannot disagree. fig9 real, k_wheel 6e4 N/m: contact-dependent, converged 'true' (65.00 ms; Drake's
    own run at dt = 1 ms 64.00 ms)."""
    oc = sw.run_in_memory("fig9", {"k_wheel": [6e4]}, base_params("real"), t_end=0.3, threads=1, physics="real",
                  converge=True, simulators=("mujoco", "drake"))
    row = oc.rows[0]
    assert row["verdict"] == "contact-dependent" and row["converged"] == "true", row["notes"]
    assert row["first_event_t_drake"] == pytest.approx(0.064)
    # the point carries the curves the label stands on (docs/limits.md section 11: 65.00 / 64.50 ms at the law)
    curve = row["notes"][row["notes"].index("stiffness curve"):]
    assert "mujoco x1 lift_off caster 65.00 ms" in curve and "drake x1 lift_off caster 64.50 ms" in curve, curve
    assert all(f"x{s:g} " in curve for s in (1, 3, 10, 30, 100)), curve


def test_not_ok_points_carry_no_verdicts():
    oc = sw.run_in_memory("fig9", {"k_r": [0.002, 2000.0]}, t_end=0.5, threads=1)
    good, bad = oc.rows
    assert good["status"] == "ok" and good["emergent"] == "valid"
    assert bad["status"] == "diverged" and all(bad[c] is None for c in sweep_point.VALIDITY_COLUMNS)


def test_resume_refuses_a_sweep_of_the_other_physics(tmp_path, capsys):
    out = tmp_path / "S"
    assert main(["sweep", "--scenario", "fig9", "--grid", "mu=1", "--t-end", "0.1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["sweep", "--scenario", "fig9", "--grid", "mu=1", "--t-end", "0.1", "--physics", "real",
                 "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds a different sweep" in err and "physics: was 'paper', now 'real'" in err


def test_the_validity_map_letters_each_point_with_its_label(tmp_path):
    """A sweep with the three-way verdict: the map letters every labelled point (sweep_report.MAP_LABELS) and says so in its
    legend; without labels the same rows draw the same map as before."""
    spec = sw.make_spec("fig9", {"k_wheel": [6e4, 6e5, 6e6]}, base_params("real"), t_end=0.3, physics="real",
                        converge=True, simulators=("mujoco", "drake"))
    cols = {c: None for c in sweep_point.RESULT_COLUMNS}

    def rows(labels):
        for i, (lab, err) in enumerate(zip(labels, (0.4, 0.2, 0.1))):
            yield {"index": i, "status": "ok", "status_reason": "", **cols, "B_vs_rigid_m": 1e-3, "B_vs_paper_m": 1e-3,
                   "max_rel_error_vs_rigid": err, "predicted": "lift_off", "emergent": "lift_off",
                   "first_event_t_predicted": 0.018, "first_event_t_mujoco": 0.065, "verdict": lab}

    summ = sweep_report.summarise(rows(["contact-dependent", "physics", None]))
    assert list(summ.labels) == [1, 0, -1]
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    out_a.mkdir(), out_b.mkdir()
    sweep_figures.write_validity_map(out_a, spec, summ, "labelled")
    sweep_figures.write_validity_map(out_b, spec, sweep_report.summarise(rows([None, None, None])), "labelled")
    assert (out_a / "validity.png").read_bytes() != (out_b / "validity.png").read_bytes()
    import re

    # matplotlib's SVG keeps each text as a comment beside its glyph paths
    texts = re.findall(r"<!-- (.*?) -->", (out_a / "validity.svg").read_text())
    assert "C" in texts and "P" in texts
    assert "label (MuJoCo, Drake, prediction): P physics, C contact-dependent" in texts
    assert not any(t.startswith("label (") for t in re.findall(r"<!-- (.*?) -->", (out_b / "validity.svg").read_text()))
