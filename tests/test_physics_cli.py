"""--physics on the command line: the paper's world makes broken assumptions failures, the real one findings."""

import json

import pytest

from diffbot_mj.cli import main


def test_compare_real_physics_is_trusted_with_findings_and_events(tmp_path, capsys):
    # fig9 on the robot of real parts: it lifts its caster and rears (docs/limits.md); the run
    # itself is sound, so compare exits 0 and reports what happened as findings and events
    out = tmp_path / "real"
    assert main(["compare", "--scenario", "fig9", "--physics", "real", "--no-log", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["physics"] == "real" and m["ok"] is True and m["failures"] == []
    assert any(f.startswith("caster on the ground") for f in m["findings"])
    first = [e for e in m["events"] if e.get("first")]
    assert first and first[0]["kind"] == "lift_off" and first[0]["contact"] == "caster"
    assert first[0]["predicted_t"] is not None and first[0]["mujoco_t"] is not None
    # the real world runs the stated contact law (caster lift-off 65 ms, 18 ms predicted for a rigid contact);
    # without --simulators mujoco,drake the first event's verdict is MuJoCo's alone, converged in dt, and says so
    assert m["contact"] == "law" and first[0]["mujoco_t"] == pytest.approx(0.065)
    v = m["first_event_verdict"]
    assert v["label"] == first[0]["label"] == "converged" and set(v["law"]) == {"mujoco"}
    assert v["second_opinion"].startswith("missing") and m["first_event"] == "does not agree"
    man = json.loads((out / "manifest.json").read_text())
    assert man["physics"] == "real" and man["params"]["mu"] == 1.0
    printed = capsys.readouterr().out
    assert "FINDING: caster on the ground" in printed and "verdict: OK" in printed


def test_compare_paper_physics_fig9_has_no_event_and_agrees(tmp_path):
    out = tmp_path / "paper"
    assert main(["compare", "--scenario", "fig9", "--no-log", "--dt", "0.002", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["physics"] == "paper" and m["events"] == [] and m["first_event_agrees"] is True


def test_paper_physics_with_low_friction_fails_naming_slip_and_times_it(tmp_path):
    # mu = 5 is below fig9's demand 5.586: under --physics paper the no-slip claim breaks (exit 1),
    # and predicted and MuJoCo slip onsets agree (docs/limits.md: 6.814 s vs 6.789 s)
    out = tmp_path / "mu5"
    assert main(["compare", "--scenario", "fig9", "--set", "mu=5", "--no-log", "--out", str(out)]) == 1
    m = json.loads((out / "metrics.json").read_text())
    assert any(f.startswith("friction demand within mu") for f in m["failures"])
    first = [e for e in m["events"] if e.get("first")][0]
    assert first["kind"] == "slip" and first["agrees"] is True
