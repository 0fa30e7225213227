"""Input a run would have ignored, misreported or failed on inside: each is exit 2 naming the value, before
anything runs. Generated TOML files for --params (hypothesis). A signal in the first tenths of a second.

In-process (``diffbot_mj.cli.main``) except the early signal, which is the console script's own behaviour.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from analytic.params import names
from conftest import HOSTILE, OUTCOME
from diffbot_mj.cli import main

DIFFBOT = str(Path(sys.executable).with_name("diffbot"))
QUICK = ["simulate", "--scenario", "fig9", "--dt", "0.01"]


def _err(capsys) -> str:
    return capsys.readouterr().err


@pytest.mark.parametrize("argv,says", [
    ([*QUICK, "--dt", "0.02"], "--dt is given twice"),
    (["simulate", "--scenario", "fig9", "--scenario", "fig8"], "--scenario is given twice"),
    ([*QUICK, "--params", "a.toml", "--params", "b.toml"], "--params is given twice"),
    ([*QUICK, "--params", ""], "--params is empty"),
    (["compare", "--scenario", "fig9", "--live", "--live-host", ""], "--live-host is empty"),
    (["compare", "--scenario", "fig9", "--set", "U_0=1e308"], "U_0 = 1e+308"),
    (["compare", "--scenario", "fig9", "--set", "R_z=1e308"], "R_z = 1e+308"),
    (["compare", "--scenario", "fig9", "--set", "rotor_mass=0.2"], "--physics real"),
    ([*QUICK, "--set", "h_T=0.1"], "h_T"),
    (["steady-state", "--case", "A", "--set", "gear_sense=-1"], "gear_sense"),
    (["simulate", "--scenario", "fig9", "--model", "mujoco", "--dt", "1e-7"], "GB of memory"),
    (["compare", "--scenario", "fig10", "--max-steps", "1000"], "over --max-steps 1e+03"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--dt", "1e-300"], "over --max-steps"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--t-end", "1e5"], "over --max-steps"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=" + ",".join(str(i) for i in range(100)),
      "--grid", "l_T=" + ",".join(str(i * 1e-4) for i in range(100)),
      "--grid", "m=" + ",".join(str(1 + i) for i in range(100))], "over --max-steps"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--t-end", "2000", "--max-memory-gb", "1"], "GB of memory"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--max-steps", "nan"], "--max-steps"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=0", "--engine", "ray", "--address", "127.0.0.1:1"],
     "no Ray cluster answers"),
    # absurd but finite: named with the parameter and its range or the overflow, never a run or a traceback
    ([*QUICK, "--model", "mujoco", "--physics", "real", "--set", "rotor_radius=1e300"],
     "rotor_radius = 1e+300 m: a rotor sits on the wheel axle, r = 0.05 m above the floor; allowed 0 < "
     "rotor_radius < r = 0.05 m"),
    (["compare", "--scenario", "fig10", "--physics", "real", "--set", "rotor_radius=0.05"],
     "allowed 0 < rotor_radius < r = 0.05 m"),
    # (the analytic reference's probe refuses these before the MuJoCo robot's layout would overflow)
    ([*QUICK, "--model", "mujoco", "--set", "r=1e300"], "r = 1e+300 m (computable here: about r <= "),
    (["compare", "--scenario", "fig10", "--set", "l_K=-1e300"], "l_K = -1e+300: the robot's masses and inertias"),
    (["simulate", "--scenario", "fig10", "--model", "mujoco", "--set", "l_T=1e300"], "l_T = 1e+300 m (computable here"),
])
def test_refused_before_anything_runs(tmp_path, capsys, monkeypatch, record_property, argv, says):
    (tmp_path / "a.toml").write_text("R = 2\n")
    (tmp_path / "b.toml").write_text("R = 3\n")
    monkeypatch.chdir(tmp_path)
    rc = main([*argv] + ([] if argv[0] == "steady-state" else ["--out", str(tmp_path / "O")]))
    err = _err(capsys)
    assert rc == 2 and says in err and "internal error" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.toml", "b.toml"]
    record_property(HOSTILE, OUTCOME[2])


def test_a_bad_mujoco_gl_is_named(tmp_path, monkeypatch, capsys):
    import importlib
    import sys as _sys

    monkeypatch.setenv("MUJOCO_GL", "bogus")
    monkeypatch.delitem(_sys.modules, "mujoco.rendering.classic.gl_context", raising=False)
    rc = main(["run-all", "--only", "A", "--fast", "--out", str(tmp_path / "O")])
    err = _err(capsys)
    monkeypatch.delenv("MUJOCO_GL")
    _sys.modules.pop("mujoco.rendering.classic.gl_context", None)
    importlib.import_module("mujoco.rendering.classic.gl_context")
    assert rc == 2 and "MUJOCO_GL = 'bogus'" in err, err
    assert not (tmp_path / "O").exists()


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    import errno

    from diffbot_mj.mcaplog._mcapfile import DirectFile

    f = DirectFile(tmp_path / "x.mcap")

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OSError) as e:
        f.write(b"abc")
    monkeypatch.undo()
    f.close()
    assert e.value.filename == str(tmp_path / "x.mcap") and e.value.errno == errno.ENOSPC


# ---------------------------------------------------------------------------- a signal while starting


# Before diffbot's entry point runs, the interpreter starts: site packages, an editable install's import hook
# and, in this suite, coverage's subprocess hook (measured 0.18-0.2 s on a loaded 2-core run; about 40 ms
# without coverage). No line of this project runs there, so the child starts the way a launcher that wants a
# quiet stop does (tests/fault_harness.py): SIGINT and SIGTERM blocked, held pending until the entry point's
# handlers are up and it unblocks them. 0.05 s falls in the interpreter's start, 0.3-0.6 s in the imports.
@pytest.mark.parametrize("delay", [0.05, 0.15, 0.3, 0.6])
def test_a_signal_in_the_first_tenths_of_a_second_ends_quietly(tmp_path, delay):
    from fault_harness import hold_signals

    p = subprocess.Popen([DIFFBOT, *QUICK, "--out", str(tmp_path / "O")], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, preexec_fn=hold_signals)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode in (0, 130) and b"Traceback" not in err, err.decode()
    assert not any(n.name.startswith(".O.tmp-") or n.name == "O.lock" for n in tmp_path.iterdir())


def test_a_signal_during_a_lazy_import_is_an_interrupt_not_an_import_error(capsys, monkeypatch):
    from diffbot_mj import errors
    from diffbot_mj.cli import _main as cli_main

    def cut(args):
        try:
            raise errors.Interrupted(signal.SIGTERM)
        except errors.Interrupted:
            raise ImportError("initialization failed")
    monkeypatch.setattr(cli_main, "cmd_params", cut)
    assert main(["params"]) == 143
    assert "interrupted by SIGTERM" in _err(capsys)


# ---------------------------------------------------------------------------- generated TOML for --params

_names = st.sampled_from(list(names()) + ["bogus", "r ", "params", "R_Z"])
_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-10**500, max_value=10**500),
    st.text(max_size=8), st.booleans(), st.lists(st.integers(), max_size=3), st.just({"x": 1}))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v > 0 else "-inf") if v in (float("inf"), float("-inf")) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').encode("unicode_escape").decode() + '"'
    if isinstance(v, list):
        return "[" + ", ".join(map(str, v)) + "]"
    return "{ x = 1 }"


@st.composite
def toml_files(draw):
    body = "\n".join(f"{k} = {_toml_value(v)}" for k, v in draw(st.lists(st.tuples(_names, _values), max_size=4)))
    if draw(st.booleans()):
        body = "[params]\n" + body
    if draw(st.booleans()):
        body += "\n" + draw(st.sampled_from(["[other]\nx = 1", "R = 2", "R = 2\nR = 3", "= 1", "\x00"]))
    enc = draw(st.sampled_from(["utf-8", "latin-1", "utf-16"]))
    return body.encode(enc, errors="replace")


OUTCOMES: dict[str, int] = {}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=toml_files())
# found by this test: a refused combination of values (the track width l_L + l_P, the two inertias) did not name
# the file its values came from; each single value did
@example(data=b"l_L = -1.0")
@example(data=b"J = 0.0\nJ_T = 0.0")
def test_generated_toml_is_read_or_refused_naming_the_file(tmp_path, capsys, record_property, data):
    f = tmp_path / "gen.toml"
    f.write_bytes(data)
    rc = main(["params", "--params", str(f)])
    out = capsys.readouterr()
    assert rc in (0, 2), (rc, out.err)
    assert "internal error" not in out.err
    if rc == 2:
        assert str(f) in out.err, out.err
        OUTCOMES["refused, naming the file"] = OUTCOMES.get("refused, naming the file", 0) + 1
    else:
        assert out.out.startswith("R ")
        OUTCOMES["read"] = OUTCOMES.get("read", 0) + 1
    record_property(HOSTILE, OUTCOME[rc] + " generated")


def test_generated_toml_outcomes_are_both_kinds():
    # runs after the generated test in file order: both outcomes occurred
    assert OUTCOMES.get("read", 0) >= 1 and OUTCOMES.get("refused, naming the file", 0) >= 50, OUTCOMES
    print(f"generated TOML: {OUTCOMES}")


def test_a_small_address_space_limit_is_named_not_a_hang():
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (200_000_000, resource.RLIM_INFINITY))

    r = subprocess.run([DIFFBOT, "params"], capture_output=True, text=True, timeout=60, preexec_fn=limit)
    assert r.returncode == 2 and "address-space limit" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("name,value", [("r", 1e300), ("l_K", 1e300), ("l_T", -1e300), ("l_P", 1e300)])
def test_an_overflowing_layout_names_the_parameter_that_causes_it(name, value):
    from diffbot_mj.robot import ModelBuildError, mass_layout
    from analytic import PAPER

    p = PAPER.replace(**{name: value}, R=3.0)         # R is set too, and is not named: it does not overflow
    with pytest.raises(ModelBuildError, match="^" + re.escape(f"{name} = {value:g}: the robot's masses and inertias")
                       + ".* overflow a double"):
        mass_layout(p, physics="real")


def test_identify_counts_a_logs_samples_without_loading_it(tmp_path):
    from mcap.writer import Writer

    from diffbot_mj.identify._logs import log_samples

    (tmp_path / "a.csv").write_text("t,i_L\n" + "".join(f"{i},0\n" for i in range(7)))
    assert log_samples(tmp_path / "a.csv") == (8, "lines of the CSV")
    with open(tmp_path / "a.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="tests")
        ch = w.register_channel("/x", "json", w.register_schema("x", "jsonschema", b"{}"))
        for i in range(5):
            w.add_message(ch, log_time=i, publish_time=i, data=b"{}")
        w.finish()
    assert log_samples(tmp_path / "a.mcap") == (5, "messages in the MCAP's summary")
    cut = (tmp_path / "a.mcap").read_bytes()[:-40]          # no footer: no summary to count from
    (tmp_path / "cut.mcap").write_bytes(cut)
    assert log_samples(tmp_path / "cut.mcap") == (len(cut) // 31, "bytes of the MCAP / 31 (it has no summary)")


def test_a_file_of_many_unknown_names_is_named_in_one_short_line(tmp_path, capsys):
    (tmp_path / "many.toml").write_text("".join(f"k{i} = 1\n" for i in range(5000)))
    assert main(["params", "--params", str(tmp_path / "many.toml")]) == 2
    err = _err(capsys)
    assert "unknown parameter name(s) ['k0', 'k1', 'k10', 'k100', 'k1000', 'k1001', 'k1002', 'k1003', 'k1004', " \
           "'k1005', ... and 4,990 more]; known: R, L," in err and len(err) < 500, err
