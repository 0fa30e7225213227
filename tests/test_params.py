"""The parameter object: the paper's tables, and clear errors for bad input."""

import math
import re

import pytest

import analytic
from analytic.overrides import load_toml, parse_assignments, resolve
from analytic.params import PAPER, ParameterError, Params, names
from diffbot_mj.cli import main

# Tables I and II as printed (the paper's own numbers, typed in once, here).
TABLE_I_II = dict(l_L=0.040, l_P=0.060, l_T=0.020, l_K=0.040, r=0.050, m=1.250, k_v=0.100, J_T=0.550,
                  k_omega=1.350, R=2.000, L=0.050, K=0.100, R_z=0.200, U_0=10.00, J=0.025, k_r=0.002, p_G=25)


def test_paper_preset_is_tables_i_and_ii():
    for k, v in TABLE_I_II.items():
        assert getattr(PAPER, k) == v, k


def test_every_field_documents_unit_symbol_and_source():
    for row in analytic.params.describe():
        assert row["unit"] and row["symbol"] and row["source"] and row["doc"], row


def test_derived_quantities():
    assert PAPER.r_G == pytest.approx(0.05 / 25, rel=1e-15)
    assert PAPER.J_B == pytest.approx(0.55 + 1.25 * 0.02**2, rel=1e-15)


@pytest.mark.parametrize("name,value,allowed", [
    ("R", 0.0, "> 0"), ("R", -2.0, "> 0"), ("L", 0.0, "> 0"), ("K", 0.0, "> 0"), ("m", 0.0, "> 0"),
    ("r", -0.05, "> 0"), ("p_G", 0.0, "> 0"), ("U_0", 0.0, "> 0"), ("k_v", -0.1, ">= 0"),
    ("k_omega", -1.0, ">= 0"), ("k_r", -1e-3, ">= 0"), ("J", -0.01, ">= 0"), ("J_T", -0.5, ">= 0"),
    ("R_z", -0.2, ">= 0"), ("g", 0.0, "> 0"), ("mu", 0.0, "> 0"),
])
def test_out_of_range_names_parameter_value_and_range(name, value, allowed):
    with pytest.raises(ParameterError) as e:
        PAPER.replace(**{name: value})
    msg = str(e.value)
    assert f"parameter {name} = {value!r}" in msg and allowed in msg


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_is_rejected(value):
    for name in ("R", "l_T", "l_K"):
        with pytest.raises(ParameterError, match=rf"parameter {name} = .* is not finite"):
            PAPER.replace(**{name: value})


def test_track_width_must_be_positive():
    with pytest.raises(ParameterError, match=r"l_L \+ l_P = -0.05 \+ 0.05 = 0.0.*> 0 m"):
        PAPER.replace(l_L=-0.05, l_P=0.05)
    with pytest.raises(ParameterError, match=r"l_L \+ l_P"):
        PAPER.replace(l_L=0.0, l_P=0.0)
    # B outside the track is allowed (a CoG beyond a wheel), as long as the track is positive.
    assert PAPER.replace(l_L=-0.01, l_P=0.11).track == pytest.approx(0.1)


def test_no_inertia_at_all_is_rejected():
    with pytest.raises(ParameterError, match="at least one inertia"):
        PAPER.replace(J=0.0, J_T=0.0, l_T=0.0)


def test_unknown_name():
    with pytest.raises(ParameterError, match=r"unknown parameter name.*'Rz'"):
        PAPER.replace(Rz=1.0)
    with pytest.raises(ParameterError, match=r"unknown parameter name 'Rz'"):
        parse_assignments(["Rz=1"])


def test_non_number():
    with pytest.raises(ParameterError, match=r"parameter R = 'abc' is not a number"):
        parse_assignments(["R=abc"])
    with pytest.raises(ParameterError, match="expected name=value"):
        parse_assignments(["R"])
    with pytest.raises(ParameterError, match=r"parameter R = True is not a number"):
        Params(R=True)


def test_replace_is_a_validated_copy_and_the_shared_preset_stays_the_papers():
    # PAPER is the one source both models read: a run's changes never reach it
    before = PAPER.as_dict()
    q = PAPER.replace(R=3.0, R_z=0.0)
    assert (q.R, q.R_z) == (3.0, 0.0) and PAPER.as_dict() == before and q != PAPER
    assert q.replace(R=PAPER.R, R_z=PAPER.R_z) == PAPER
    with pytest.raises(ParameterError, match=r"parameter R = -3.0 is outside its range"):
        q.replace(R=-3.0)
    assert PAPER.as_dict() == before


def test_toml_then_set(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[params]\nR_z = 0.0\nl_T = 0.01\n")
    assert load_toml(f).R_z == 0.0
    p = resolve(f, ["l_T=0.03"])
    assert (p.R_z, p.l_T, p.R) == (0.0, 0.03, 2.0)
    f.write_text("Rz = 0.0\n")
    with pytest.raises(ParameterError, match="unknown parameter name"):
        load_toml(f)
    f.write_text("R = -1\n")
    with pytest.raises(ParameterError, match=r"parameter R = -1"):
        load_toml(f)


def test_cli_reports_bad_parameter_and_exits_2(capsys):
    assert main(["steady-state", "--case", "A", "--set", "L=-0.05"]) == 2
    err = capsys.readouterr().err
    assert "parameter L = -0.05" in err and "> 0 H" in err


def test_names_cover_all_fields():
    assert set(names()) == set(Params.__dataclass_fields__)
    assert all(re.fullmatch(r"[A-Za-z_0-9]+", n) for n in names())
