"""Absurd but finite parameter values, the whole ``Params`` set, through the command line; and the up-front
estimates of the commands that had none (``info``, ``run-all``).

A value far from the robot's (1e300, 1e-300, a subnormal, negative zero) is either refused (exit 2, naming the
parameter; where the model cannot compute with it, with the range that computes) or runs, and a run that fails
(exit 1) fails a physics check, never one that says the numbers broke (a MuJoCo warning, a divergence, a
non-finite signal, settled contacts that do not carry the weight): those are the input's fault.

In this process (``diffbot_mj.cli.main``): every case is an argv and an exit code, no signal or process state.
"""

from __future__ import annotations

import re
from dataclasses import fields
import pytest

from analytic.params import PAPER, Params
from conftest import HOSTILE, OUTCOME
from diffbot_run import run_in_process

#: the absurd but finite values of every parameter: tiny, huge, a subnormal, negative zero; and the negative
#: huge value for the parameters of any sign (the lengths l_L ... l_K)
VALUES = ("1e-300", "1e300", "5e-324", "-0.0")
SIGNED = [f.name for f in fields(Params) if f.metadata["range"] == "finite"]
CASES = [(f.name, v) for f in fields(Params) for v in VALUES] + [(n, "-1e300") for n in SIGNED]

#: the paper's world at dt 20 ms: 1,000 MuJoCo steps of fig9 per run that is not refused (about 0.15 s)
RUN = ["simulate", "--scenario", "fig9", "--model", "mujoco", "--dt", "0.02", "--no-log", "--out", "o"]
#: the first failed check of a run whose numbers broke, in the words of the run's checks
BROKEN = ("no MuJoCo warnings", "no divergence", "is not finite", "contacts carry the robot's weight")


def _first_failure(err: str) -> str:
    m = re.search(r"the first: (.*)", err)
    return m.group(1) if m else err


def test_the_case_list_covers_every_parameter():
    assert {n for n, _ in CASES} == set(Params.__dataclass_fields__) and len(CASES) >= 4 * 29, len(CASES)


@pytest.mark.parametrize("name,value", CASES, ids=[f"{n}={v}" for n, v in CASES])
def test_an_absurd_value_is_refused_by_name_or_runs(tmp_path, record_property, name, value):
    r = run_in_process(RUN[:-2] + ["--set", f"{name}={value}"] + RUN[-2:], tmp_path)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    assert r.returncode in (0, 1, 2), r
    if r.returncode == 2:
        assert re.search(rf"\b{name}\b", r.stderr), r.stderr
        if "computable here" in r.stderr:
            # the parameter, its value, the range that computes and the physical range, in one message
            assert re.search(rf"{name} = \S+.* \(computable here: about {name} [<>]= \S+.*physically allowed ",
                             r.stderr), r.stderr
        assert not (tmp_path / "o").exists()
    elif r.returncode == 1:
        first = _first_failure(r.stderr)
        assert not first.startswith(BROKEN), f"{name}={value}: a run whose numbers broke is exit 1: {first}"
    record_property(HOSTILE, OUTCOME[r.returncode])


def test_every_absurd_value_in_a_steady_state_is_refused_by_name_or_finite(tmp_path, record_property):
    """The same values in both analytic models' steady state of case C (the CoG ahead of the axle: the rigid
    model's own terms): exit 2 naming the parameter, or 0 with finite values (the rigid model's solver used to
    end U_0 = 1e308 in 'internal error'). One loop: 240 inputs, about 3 s of CPU."""
    for model in ("paper", "rigid"):
        for name, value in CASES:
            r = run_in_process(["steady-state", "--case", "C", "--model", model, "--set", f"{name}={value}", "--json"],
                               tmp_path)
            what = f"{model} {name}={value}: exit {r.returncode}: {r.stderr[-400:]}"
            assert r.returncode in (0, 2) and "internal error" not in r.stderr and "Traceback" not in r.stderr, what
            if r.returncode == 2:
                assert re.search(rf"\b{name}\b", r.stderr), what
            else:
                assert "null" not in r.stdout and "errors" not in r.stdout, what
            record_property(HOSTILE, OUTCOME[r.returncode])


@pytest.mark.parametrize("argv,says", [
    # the inputs: each one used to be exit 1 (a check failed) or MuJoCo's own text
    (["--set", "m=1e300"], r"m = 1e\+300 kg \(computable here: about m <= \d\S* kg.*MuJoCo warns mjWARN_INERTIA"),
    (["--set", "J_T=1e300"], r"J_T = 1e\+300 kg\*m\^2 \(computable here: about J_T <= .*settled robot carries"),
    (["--set", "k_v=1e300"], r"the analytic paper model at --dt 0.02: k_v = 1e\+300 kg/s \(computable here"),
    (["--set", "r=1e-30"], r"r = 1e-30 m \(computable here: about r >= \S+ m.* mjMINVAL"),
    (["--physics", "real", "--set", "h_T=1e300"],
     r"--physics real\): h_T = 1e\+300 m \(computable here: about h_T <= \S+ m"),
])
def test_the_named_inputs(tmp_path, record_property, argv, says):
    # the robot of real parts at its contact law needs the default dt (at 20 ms the preset itself chatters)
    run = [a for a in RUN if a not in ("--dt", "0.02")] if "real" in argv else RUN
    r = run_in_process(run + argv, tmp_path)
    assert r.returncode == 2 and re.search(says, r.stderr), r.stderr
    record_property(HOSTILE, OUTCOME[2])


def test_the_range_found_computes_and_a_value_beyond_it_does_not():
    """The limit the message states is one the probe passes; twice it (on the refused side) the probe fails."""
    from diffbot_mj.computable import computable_limit, probe_mujoco

    probe = probe_mujoco(0.02, "rk4", "plugin", "paper")
    base = PAPER.replace(l_L=0.05, l_P=0.05)
    lim = computable_limit(base.replace(m=1e300), base, "m", probe)
    assert 1e3 < lim < 1e300 and probe(base.replace(m=lim)) is None and probe(base.replace(m=2 * lim)) is not None


def test_values_that_each_break_the_numbers_are_named_together(tmp_path):
    """Two values each of which breaks the probe: putting back one does not help, so both are named."""
    from diffbot_mj.computable import check_computable, computable_limit
    from diffbot_mj.errors import UsageError

    def probe(p):                                  # a stand-in model: computes while R and K stay small
        return None if p.R < 1e3 and p.K < 1e3 else "R or K overflows"

    with pytest.raises(UsageError, match=r"with R = 10000, K = 10000 R or K overflows; these values .* putting back "
                       r"the preset's value of any one of them does not help"):
        check_computable(PAPER.replace(R=1e4, K=1e4), PAPER, ["R", "K"], probe, "a test")
    with pytest.raises(UsageError, match=r"a test: K = 10000 N\*m/A = V\*s/rad \(computable here: about K <= 1e\+03 "):
        check_computable(PAPER.replace(R=3.0, K=1e4), PAPER, ["R", "K"], probe, "a test")   # R computes: not named
    # the limit: the bisection of log K from the preset's 0.1 to 1e4 in 12 halvings, within 10^(5 / 4096)
    assert 1e3 * 10 ** (-5 / 4096) <= computable_limit(PAPER.replace(K=1e4), PAPER, "K", probe) < 1e3
    check_computable(PAPER.replace(R=999.0), PAPER, ["R"], probe, "a test")                # computes: nothing raised
    # a probe the preset fails too (the run's dt, not the user's values): left to the run's own checks
    check_computable(PAPER.replace(R=1e4), PAPER, ["R"], lambda p: "fails whatever the values", "a test")


# ---------------------------------------------------------------------------- up-front estimates


def test_info_estimates_its_memory_and_time_under_v(tmp_path):
    from mcap.writer import Writer

    with open(tmp_path / "a.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="tests")
        w.finish()
    r = run_in_process(["-v", "info", "a.mcap"], tmp_path)
    n = (tmp_path / "a.mcap").stat().st_size
    assert re.search(rf"info of FILE 'a.mcap': estimated 0.125 GB of memory \({n:,} bytes x 5.5", r.stderr), r.stderr
    assert "info of a.mcap: about " in r.stderr and " of CPU" in r.stderr, r.stderr


def test_run_all_estimates_its_plan_under_v(tmp_path):
    """--max-steps below the estimate stops run-all before its output folder exists; -v shows the plan."""
    r = run_in_process(["-v", "run-all", "--only", "fig9", "--only", "holds", "--max-steps", "1e5", "--out", "o"],
                       tmp_path)
    assert r.returncode == 2 and not (tmp_path / "o").exists(), r
    assert "run-all --only fig9 --only holds: fig9 20 s x 6, holds fig9 (real) 5 s x 1" in r.stderr, r.stderr
    plan = r.stderr.split("--only holds: ", 1)[1].splitlines()[0]
    steps = sum(round(float(t) / 1e-3) * int(k) for t, k in re.findall(r" (\d+(?:\.\d+)?) s x (\d+)", plan))
    assert f"estimated {steps:.3g} MuJoCo steps" in r.stderr, (steps, r.stderr)
    fast = run_in_process(["-v", "run-all", "--fast", "--only", "fig9", "--max-steps", "1e5", "--max-memory-gb",
                           "0.5", "--out", "o"], tmp_path)
    assert fast.returncode == 2 and "estimated 0.602 GB of memory (the longest run's 2,001 samples" in fast.stderr


def test_an_integer_of_400_digits_in_a_parameter_file_is_named(tmp_path, record_property):
    """tomllib reads it as a Python int; float() of it overflows (it was 'internal error')."""
    (tmp_path / "big.toml").write_text("R = " + "1" * 400 + "\n")
    r = run_in_process(["params", "--params", "big.toml"], tmp_path)
    assert r.returncode == 2 and "--params big.toml: parameter R = an integer of about 400 digits is not finite" \
        in r.stderr, r
    record_property(HOSTILE, OUTCOME[2])
