"""Hostile input: the ``diffbot`` command, fed bad input on every subcommand.

Each case asserts the exit code (2 for bad input, usage or environment; 1 for a
run whose result fails a named check), a message that names the problem, no
traceback, and that nothing changed in the working directory (no stray
``MUJOCO_LOG.TXT``, no half-made --out).

Every case runs in this process (``diffbot_run.run_in_process``: ``cli.main`` with
the case's argv); a subset, one of each kind of refusal and each exit code, runs
again as the real console script, a process of its own (signals and faults:
tests/test_faults.py, tests/test_mcap_signals.py). The generated ones (hypothesis,
derandomized so CI sees the same inputs every run) throw arbitrary text at
``--set`` and check the CLI against its own oracle: a plain decimal in the
parameter's range is accepted, anything else is refused with exit 2.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analytic.overrides import NUMBER_RE
from analytic.params import PAPER, ParameterError, Params
from conftest import HOSTILE, OUTCOME
from diffbot_run import check_case, run_in_process, run_subprocess

SIM = ["simulate", "--scenario", "fig9"]
SIM_MJ = SIM + ["--model", "mujoco"]
CMP = ["compare", "--scenario", "fig9"]
SWP0 = ["sweep", "--scenario", "fig9", "--grid", "R_z=0,0.1"]          # each option once: a repeat is refused
SWP = SWP0 + ["--t-end", "0.01"]

#: (argv, exit code, regex the error must contain)
CASES: list[tuple[list[str], int, str]] = [
    # --- the command line itself
    ([], 2, r"required: COMMAND|the following arguments are required"),
    (["frobnicate"], 2, r"invalid choice: 'frobnicate'"),
    (["--version-nope"], 2, r"unrecognized arguments|invalid choice|required"),
    (["simulate"], 2, r"required: --scenario, --out"),
    (["simulate", "--scenario", "fig9"], 2, r"required: --out"),
    (["simulate", "--scenario", "fig12", "--out", "o"], 2, r"invalid choice: 'fig12'"),
    (["simulate", "--scenario", "fig9", "--model", "bicycle", "--out", "o"], 2, r"invalid choice: 'bicycle'"),
    (SIM_MJ + ["--motor", "stepper", "--out", "o"], 2, r"invalid choice: 'stepper'"),
    (SIM_MJ + ["--integrator", "leapfrog", "--out", "o"], 2, r"invalid choice: 'leapfrog'"),
    (SIM + ["--out", "o", "--bogus"], 2, r"unrecognized arguments: --bogus"),
    (["steady-state"], 2, r"required: --case"),
    (["steady-state", "--case", "E"], 2, r"invalid choice: 'E'"),
    (["steady-state", "--case", "B", "--model", "mujoco"], 2, r"invalid choice: 'mujoco'"),
    (["compare", "--scenario", "fig9"], 2, r"required: --out"),
    (["compare", "--scenario", "Z", "--out", "o"], 2, r"invalid choice: 'Z'"),
    (["recover"], 2, r"required: src, dst"),
    (["recover", "a.mcap"], 2, r"required: dst"),
    (["run-all"], 2, r"required: --out"),
    (["sweep", "--scenario", "fig9", "--out", "o"], 2, r"required: --grid"),
    # --- --params FILE.toml
    (["params", "--params", "nope.toml"], 2, r"--params nope.toml: no such file"),
    (["params", "--params", "dir.toml"], 2, r"--params dir.toml: is a directory"),
    (["params", "--params", "bad.toml"], 2, r"--params bad.toml: not valid TOML"),
    (["params", "--params", "table.toml"], 2, r"table\(s\) \['\[motor\]'\] are not parameters"),
    (["params", "--params", "beside.toml"], 2, r"key\(s\) \['R'\] beside the \[params\] table"),
    (["params", "--params", "unknown.toml"], 2, r"unknown parameter name\(s\) \['Rz'\]"),
    (["params", "--params", "str.toml"], 2, r"parameter R = '2.0' is not a number"),
    (["params", "--params", "bool.toml"], 2, r"parameter R = True is not a number"),
    (["params", "--params", "neg.toml"], 2, r"parameter R = -1.0 is outside its range \(allowed: > 0 ohm\)"),
    (["params", "--params", "nan.toml"], 2, r"parameter R = nan is not finite"),
    (["params", "--params", "inf.toml"], 2, r"parameter L = inf is not finite"),
    (["params", "--params", "nested.toml"], 2, r"table\(s\) \['\[motor\]'\] are not parameters"),
    (["params", "--params", "params_not_table.toml"], 2, r"'params' must be a table"),
    (["params", "--params", "latin1.toml"], 2, r"not valid TOML"),
    (SIM + ["--params", "nope.toml", "--out", "o"], 2, r"--params nope.toml: no such file"),
    (CMP + ["--params", "table.toml", "--out", "o"], 2, r"are not parameters"),
    (["run-all", "--params", "unknown.toml", "--out", "o"], 2, r"unknown parameter name"),
    (["steady-state", "--case", "A", "--params", "dir.toml"], 2, r"is a directory"),
    # --- --set NAME=VALUE
    (["params", "--set", "R"], 2, r"--set 'R': expected name=value"),
    (["params", "--set", "=2"], 2, r"expected name=value"),
    (["params", "--set", "Rz=1"], 2, r"unknown parameter name 'Rz'"),
    (["params", "--set", "R="], 2, r"parameter R = '' is not a number"),
    (["params", "--set", "R=abc"], 2, r"parameter R = 'abc' is not a number"),
    (["params", "--set", "R=0x10"], 2, r"parameter R = '0x10' is not a number"),
    (["params", "--set", "R=1_0"], 2, r"parameter R = '1_0' is not a number"),
    (["params", "--set", "R=inf"], 2, r"parameter R = 'inf' is not a number"),
    (["params", "--set", "R=nan"], 2, r"parameter R = 'nan' is not a number"),
    (["params", "--set", "R=1e999"], 2, r"parameter R = '1e999' overflows"),
    (["params", "--set", "R=2,5"], 2, r"parameter R = '2,5' is not a number"),
    (["params", "--set", "R=0"], 2, r"parameter R = 0.0 is outside its range \(allowed: > 0 ohm\)"),
    (["params", "--set", "R=-2"], 2, r"outside its range \(allowed: > 0 ohm\)"),
    (["params", "--set", "L=0"], 2, r"parameter L = 0.0 is outside its range"),
    (["params", "--set", "R_z=-0.1"], 2, r"parameter R_z = -0.1 is outside its range \(allowed: >= 0 ohm\)"),
    (["params", "--set", "mu=0"], 2, r"parameter mu = 0.0 is outside its range"),
    (["params", "--set", "p_G=0"], 2, r"parameter p_G = 0.0 is outside its range"),
    (["params", "--set", "l_L=-0.06"], 2, r"the track width must be > 0 m"),
    (["params", "--set", "J=0", "--set", "J_T=0", "--set", "l_T=0"], 2, r"at least one inertia must be > 0"),
    (["params", "--set", "R=2", "--set", "R=3"], 2, r"--set R is given twice"),
    (["params", "--set", "r=0"], 2, r"parameter r = 0.0 is outside its range"),
    (["params", "--set", "g=-9.81"], 2, r"parameter g = -9.81 is outside its range"),
    (["params", "--set", "k_v=-1"], 2, r"parameter k_v = -1.0 is outside its range"),
    (["params", "--set", "m=0"], 2, r"parameter m = 0.0 is outside its range"),
    # --- absurd but finite: where the model cannot compute with the value, named with the range that computes
    # (every parameter at 1e-300, 1e300, a subnormal and -0.0: tests/test_trust_numbers.py)
    (["run-all", "--only", "A", "--fast", "--set", "p_G=1e-300", "--out", "o"], 2,
     r"case A: the analytic paper model at --dt 0.001: p_G = 1e-300 \(computable here: about p_G >= "),
    (["run-all", "--only", "A", "--fast", "--set", "l_T=1e308", "--out", "o"], 2,
     r"l_T = 1e\+308 m \(computable here: about l_T <= .*physically allowed any finite value m"),
    (["run-all", "--only", "A", "--fast", "--set", "m=1e300", "--out", "o"], 2,
     r"case A: m = 1e\+300 kg \(computable here: .*\): its run's length \(until the slowest mode settles\) cannot"),
    (["compare", "--scenario", "A", "--set", "p_G=1e-300", "--out", "o"], 2, r"case A: .* p_G = 1e-300 \(computable"),
    (["simulate", "--scenario", "square", "--set", "k_v=1e300", "--out", "o"], 2,
     r"the analytic paper model at --dt 0.001: k_v = 1e\+300 kg/s \(computable here: about k_v <= "),
    (["run-all", "--only", "fig9", "--fast", "--set", "J_T=1e300", "--out", "o"], 2,
     r"run-all \(fig9\): the MuJoCo robot: J_T = 1e\+300 kg\*m\^2 \(computable here: about J_T <= "),
    # --- a value that the experiment fixes
    (SIM + ["--set", "l_L=0.2", "--out", "o"], 2, r"l_L = 0.2 conflicts with scenario fig9, which fixes l_L = 0.05"),
    (SIM + ["--set", "l_P=0.07", "--out", "o"], 2, r"l_P = 0.07 conflicts with scenario fig9"),
    (SIM_MJ + ["--set", "l_L=0.2", "--out", "o"], 2, r"conflicts with scenario fig9"),
    (["simulate", "--scenario", "fig10", "--set", "l_L=0.1", "--out", "o"], 2, r"conflicts with scenario fig10"),
    (["compare", "--scenario", "C", "--set", "l_L=0.05", "--out", "o"], 2,
     r"l_L = 0.05 conflicts with case C, which fixes l_L = 0.0"),
    (CMP + ["--set", "l_P=0.1", "--out", "o"], 2, r"conflicts with scenario fig9"),
    (["steady-state", "--case", "B", "--set", "l_L=0.2"], 2, r"conflicts with case B"),
    (["steady-state", "--case", "D", "--set", "l_P=0.05"], 2, r"conflicts with case D, which fixes l_P = 0.1"),
    # --- options that do not apply
    (SIM + ["--motor", "builtin", "--out", "o"], 2, r"--motor applies to --model mujoco only"),
    (SIM + ["--integrator", "euler", "--out", "o"], 2, r"--integrator applies to --model mujoco only"),
    (SIM + ["--model", "rigid", "--motor", "plugin", "--integrator", "rk4", "--out", "o"], 2,
     r"--motor and --integrator apply to --model mujoco only"),
    (SIM + ["--model", "paper-dae", "--motor", "callback", "--out", "o"], 2, r"--motor applies"),
    (SIM + ["--physics", "real", "--out", "o"], 2, r"--physics applies to --model mujoco only"),
    (SIM_MJ + ["--physics", "wild", "--out", "o"], 2, r"invalid choice: 'wild'"),
    # a contact so soft the robot would sink through its wheels (the law's range, contact_law.MAX_SAG_SHARE)
    (SIM_MJ + ["--physics", "real", "--set", "k_wheel=1e-300", "--out", "o"], 2,
     r"k_wheel = 1e-300 N/m sinks contact P by 3.07e\+300 m .* allowed k_wheel >= 613 N/m"),
    (CMP + ["--physics", "real", "--set", "k_caster=10", "--out", "o"], 2,
     r"k_caster = 10 N/m sinks contact K by 0.613 m .* caster radius"),
    (["sweep", "--scenario", "fig9", "--physics", "real", "--grid", "k_wheel=6e4,100", "--out", "o"], 2,
     r"--grid points with k_wheel=100 \(--physics real\): k_wheel = 100 N/m sinks contact P by 0.0307 m"),
    # --- --dt, the memory guard
    (SIM + ["--dt", "0", "--out", "o"], 2, r"--dt = 0.0: must be a finite number of seconds > 0"),
    (SIM + ["--dt", "-0.001", "--out", "o"], 2, r"--dt = -0.001: must be a finite number"),
    (SIM + ["--dt", "nan", "--out", "o"], 2, r"--dt = nan: must be a finite number"),
    (SIM + ["--dt", "inf", "--out", "o"], 2, r"--dt = inf: must be a finite number"),
    (SIM + ["--dt", "abc", "--out", "o"], 2, r"argument --dt: invalid float value: 'abc'"),
    (SIM + ["--dt", "0.0003", "--out", "o"], 2, r"not a whole number of steps; nearest valid values"),
    (SIM + ["--dt", "30", "--out", "o"], 2, r"--dt = 30.0 s is longer than the run"),
    (SIM + ["--dt", "1e-6", "--out", "o"], 2, r"estimated 16.\d GB of memory .* over --max-memory-gb 4"),
    (SIM_MJ + ["--dt", "1e-6", "--out", "o"], 2, r"GB of memory .* over --max-memory-gb 4"),
    (CMP + ["--dt", "1e-6", "--out", "o"], 2, r"GB of memory .* over --max-memory-gb 4"),
    (CMP + ["--dt", "0", "--out", "o"], 2, r"--dt = 0.0: must be a finite number"),
    (CMP + ["--dt", "0.0007", "--out", "o"], 2, r"not a whole number of steps"),
    (["compare", "--scenario", "A", "--dt", "-1", "--out", "o"], 2, r"--dt = -1.0: must be a finite"),
    (SIM + ["--max-memory-gb", "0", "--out", "o"], 2, r"--max-memory-gb = 0.0: must be a finite number > 0"),
    (SIM + ["--max-memory-gb", "-4", "--out", "o"], 2, r"--max-memory-gb = -4.0"),
    (SIM + ["--max-memory-gb", "nan", "--out", "o"], 2, r"--max-memory-gb = nan"),
    (SIM + ["--dt", "1e-4", "--max-memory-gb", "0.1", "--out", "o"], 2, r"over --max-memory-gb 0.1"),
    # --- a robot the plugin refuses to build (unstable current loop at this dt): bad input, before any output
    (SIM_MJ + ["--dt", "0.1", "--out", "o"], 2, r"cannot be built .* makes the current loop unstable"),
    (SIM_MJ + ["--set", "L=0.0005", "--out", "o"], 2, r"config attribute L = 0.0005 H makes the current loop unstable"),
    (CMP + ["--dt", "0.1", "--out", "o"], 2, r"stable range: L > "),
    # --- --out
    (SIM + ["--out", ""], 2, r"--out is empty"),
    (SIM + ["--out", "   "], 2, r"--out is empty"),
    (SIM + ["--out", "."], 2, r"--out '\.': name a directory of its own"),
    (SIM + ["--out", ".."], 2, r"name a directory of its own"),
    (SIM + ["--out", "/"], 2, r"name a directory of its own"),
    (SIM + ["--out", "afile"], 2, r"--out afile: exists and is not a directory"),
    (SIM + ["--out", "a", "--out", "b"], 2, r"--out is given twice \('a' and 'b'\); give it once"),
    (["run-all", "--out", "a", "--out", "b"], 2, r"--out is given twice"),
    (SIM + ["--out", "afile/sub"], 2, r"its parent .*afile is not a directory"),
    (SIM + ["--out", "full"], 2, r"--out full: holds earlier results; pass --overwrite"),
    (SIM_MJ + ["--out", "full"], 2, r"holds earlier results"),
    (CMP + ["--out", "full"], 2, r"holds earlier results"),
    (CMP + ["--out", ""], 2, r"--out is empty"),
    (CMP + ["--out", "afile"], 2, r"exists and is not a directory"),
    (["run-all", "--out", ""], 2, r"--out is empty"),
    (["run-all", "--out", "full"], 2, r"holds earlier results"),
    (["run-all", "--out", "afile"], 2, r"exists and is not a directory"),
    (["run-all", "--out", "."], 2, r"name a directory of its own"),
    (["reproduce", "--out", "adir"], 2, r"--out adir is a directory"),
    # --- recover
    (["recover", "nope.mcap", "o.mcap"], 2, r"SRC 'nope.mcap': no such file"),
    (["recover", "adir", "o.mcap"], 2, r"SRC 'adir' is a directory"),
    (["recover", "notmcap.mcap", "o.mcap"], 2, r"SRC 'notmcap.mcap' is not an MCAP file"),
    (["recover", "notmcap.mcap", "adir"], 2, r"SRC 'notmcap.mcap' is not an MCAP file"),
    (["recover", "notmcap.mcap", "notmcap.mcap"], 2, r"DST 'notmcap.mcap' is SRC"),
    (["recover", "afile", "o.mcap"], 2, r"SRC 'afile' is not an MCAP file"),
    # --- sweep grid syntax
    (["sweep", "--scenario", "fig9", "--grid", "R_z", "--out", "o"], 2, r"--grid 'R_z': expected name=v1,v2"),
    (["sweep", "--scenario", "fig9", "--grid", "Rz=0,1", "--out", "o"], 2, r"unknown parameter name 'Rz'"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=a,b", "--out", "o"], 2, r"parameter R_z = 'a' is not a number"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=", "--out", "o"], 2, r"expected name=v1,v2"),
    # --- sweep options
    (SWP + ["--threads", "-1", "--out", "o"], 2, r"--threads -1: must be a whole number from 1 to"),
    (SWP + ["--threads", "0", "--out", "o"], 2, r"--threads 0: must be a whole number"),
    (SWP + ["--threads", "abc", "--out", "o"], 2, r"argument --threads: invalid int value: 'abc'"),
    (SWP + ["--dt", "0", "--out", "o"], 2, r"--dt 0.0: the timestep must be a finite number > 0 s"),
    (SWP + ["--dt", "nan", "--out", "o"], 2, r"--dt nan: the timestep must be a finite number"),
    (SWP0 + ["--t-end", "0.0001", "--out", "o"], 2, r"not a whole multiple of --dt 0.001 s .* nearest valid"),
    (SWP0 + ["--t-end", "0.0015", "--out", "o"], 2, r"nearest valid values are 0.001 s and 0.002 s"),
    (SWP0 + ["--t-end", "-1", "--out", "o"], 2, r"--t-end -1.0: must be a finite number > 0 s"),
    (SWP0 + ["--t-end", "inf", "--out", "o"], 2, r"--t-end inf: must be a finite number"),
    (SWP + ["--engine", "spark", "--out", "o"], 2, r"invalid choice: 'spark'"),
    (SWP + ["--resume", "--overwrite", "--out", "o"], 2, r"--resume and --overwrite exclude each other"),
    (SWP + ["--engine", "ray", "--workers", "0", "--out", "o"], 2, r"--workers 0: must be a whole number"),
    (SWP + ["--chunk", "0", "--out", "o"], 2, r"--chunk 0: must be a whole number >= 1"),
    (SWP + ["--address", "127.0.0.1:6379", "--out", "o"], 2, r"--address and --workers are options of --engine ray"),
    (["sweep", "--scenario", "fig9", "--grid", "R_z=-1,0", "--out", "o"], 2,
     r"parameter R_z = -1.0 is outside its range \(allowed: >= 0 ohm\)"),
    (["sweep", "--scenario", "fig9", "--grid", "l_L=0.05", "--grid", "l_L=0.1", "--out", "o"], 2,
     r"--grid l_L is given twice"),
    (SWP + ["--out", "full"], 2, r"full"),
    (SWP + ["--out", ""], 2, r"--out"),
    # --- identify
    (["identify", "--log", "nope.csv", "--free", "R", "--out", "o"], 2, r"nope.csv"),
    (["identify", "--log", "afile", "--free", "R", "--out", "o"], 2, r"afile"),
    (["identify", "--log", "notmcap.mcap", "--free", "R", "--out", "o"], 2, r"notmcap.mcap"),
    (["identify", "--log", "afile", "--free", "", "--out", "o"], 2, r"--free"),
    (["identify", "--log", "afile", "--free", "Rz", "--out", "o"], 2, r"Rz"),
    (["identify", "--log", "afile", "--free", "mu", "--out", "o"], 2, r"mu"),
    (["identify", "--log", "afile", "--free", "R", "--model", "bicycle", "--out", "o"], 2, r"invalid choice"),
    # --- options added this release: --csv-hz, --live/--speed/--live-host, -q/-v, --only, sweep --physics, u_L
    (SIM + ["--csv-hz", "300", "--out", "o"], 2, r"--csv-hz = 300 Hz is not the sample rate .* nearest valid"),
    (SIM + ["--csv-hz", "0", "--out", "o"], 2, r"--csv-hz = 0 Hz: must be in \(0, 1000\] Hz"),
    (SIM + ["--csv-hz", "nan", "--out", "o"], 2, r"--csv-hz = nan Hz"),
    (CMP + ["--csv-hz", "7", "--out", "o"], 2, r"nearest valid: 7.04225 Hz"),
    (["run-all", "--csv-hz", "300", "--out", "o"], 2, r"--csv-hz = 300 Hz"),
    (SIM + ["--live", "70000", "--out", "o"], 2, r"--live = 70000: must be a TCP port 0..65535"),
    (SIM + ["--live", "-1", "--out", "o"], 2, r"--live = -1: must be a TCP port"),
    (SIM + ["--live", "0", "--speed", "0", "--out", "o"], 2, r"--speed = 0.0: must be a finite number > 0"),
    (SIM + ["--speed", "2", "--out", "o"], 2, r"--speed applies to --live only"),
    (CMP + ["--live-host", "127.0.0.1", "--out", "o"], 2, r"--live-host applies to --live only"),
    (SIM + ["--live", "0", "--no-log", "--out", "o"], 2, r"it cannot go with --no-log"),
    (["-q", "-v", "params"], 2, r"-v/--verbose: not allowed with argument -q/--quiet"),
    (["run-all", "--only", "fig11", "--out", "o"], 2, r"argument --only: invalid choice: 'fig11'"),
    # --- options added in the lean-outputs and architecture work: --reference-csv, --integrator implicit
    (["run-all", "--reference-csv=yes", "--out", "o"], 2, r"--reference-csv: ignored explicit argument 'yes'"),
    (["run-all", "--only", "A", "--reference-csv", "--out", "o"], 2,
     r"--reference-csv: --only A runs no scenario, so there is no reference trajectory .*allowed with: fig10, fig8, "
     r"fig9"),
    (CMP + ["--reference-csv", "--out", "o"], 2, r"unrecognized arguments: --reference-csv"),
    # --- compare --video [SECONDS]: a length in [1, 60] s, checked before anything runs; compare only
    (CMP + ["--video", "0", "--out", "o"], 2, r"--video '0': the video's length in seconds; allowed 1 <= SECONDS <= 60"),
    (CMP + ["--video=nan", "--out", "o"], 2, r"--video 'nan': .*allowed 1 <= SECONDS <= 60"),
    (CMP + ["--video", "61", "--out", "o"], 2, r"--video '61': .*allowed 1 <= SECONDS <= 60"),
    (["compare", "--scenario", "square", "--video", "abc", "--out", "o"], 2, r"--video 'abc': .*allowed 1 <= SECONDS"),
    (CMP + ["--video", "5", "--video", "6", "--out", "o"], 2, r"--video is given twice"),
    (SIM + ["--video", "--out", "o"], 2, r"unrecognized arguments: --video"),
    (SIM + ["--model", "mujoco", "--integrator", "implicit-fast", "--out", "o"], 2,
     r"argument --integrator: invalid choice: 'implicit-fast' \(choose from '?rk4'?, '?implicitfast'?, '?implicit'?, "
     r"'?euler'?\)"),
    (["sweep", "--scenario", "fig9", "--grid", "mu=5", "--physics", "wild", "--out", "o"], 2,
     r"argument --physics: invalid choice: 'wild'"),
    (["sweep", "--scenario", "fig9", "--grid", "u_L=2", "--out", "o"], 2, r"--grid u_L=2.0: a constant input is a duty"),
    # --- options of compare, sweep and run-all that simulate's cases above cover
    (CMP + ["--integrator", "leapfrog", "--out", "o"], 2, r"argument --integrator: invalid choice: 'leapfrog'"),
    (CMP + ["--motor", "stepper", "--out", "o"], 2, r"argument --motor: invalid choice: 'stepper'"),
    (CMP + ["--physics", "wild", "--out", "o"], 2, r"argument --physics: invalid choice: 'wild'"),
    (CMP + ["--max-memory-gb", "0", "--out", "o"], 2, r"--max-memory-gb = 0.0: must be a finite number > 0"),
    (CMP + ["--live", "70000", "--out", "o"], 2, r"--live = 70000: must be a TCP port 0..65535"),
    (CMP + ["--speed", "2", "--out", "o"], 2, r"--speed applies to --live only"),
    (SWP + ["--integrator", "leapfrog", "--out", "o"], 2, r"argument --integrator: invalid choice: 'leapfrog'"),
    (SWP + ["--params", "nope.toml", "--out", "o"], 2, r"--params nope.toml: no such file"),
    (SWP + ["--set", "Rz=1", "--out", "o"], 2, r"unknown parameter name 'Rz' in --set 'Rz=1'"),
    (["run-all", "--set", "R=-1", "--out", "o"], 2, r"parameter R = -1.0 is outside its range \(allowed: > 0 ohm\)"),
    # --- closed loop (--controller, --pose-source, --encoder-cpr), the second simulator, nuisance parameters
    (["simulate", "--scenario", "square", "--controller", "pid", "--out", "o"], 2,
     r"argument --controller: invalid choice: 'pid'"),
    (SIM + ["--controller", "lqr", "--out", "o"], 2,
     r"--controller applies to the closed-loop scenarios .* only; scenario fig9 is open loop"),
    (["simulate", "--scenario", "square", "--pose-source", "gps", "--out", "o"], 2,
     r"argument --pose-source: invalid choice: 'gps'"),
    (["simulate", "--scenario", "square", "--encoder-cpr", "-3", "--out", "o"], 2,
     r"--encoder-cpr = -3: must be an integer >= 0"),
    (["compare", "--scenario", "square", "--encoder-cpr", "1.5", "--out", "o"], 2,
     r"argument --encoder-cpr: invalid int value: '1.5'"),
    (["compare", "--scenario", "square", "--controller", "x", "--out", "o"], 2,
     r"argument --controller: invalid choice: 'x'"),
    (CMP + ["--pose-source", "truth", "--out", "o"], 2,
     r"--pose-source applies to the closed-loop scenarios .* only; scenario fig9 is open loop"),
    (CMP + ["--simulators", "bullet", "--out", "o"], 2, r"--simulators 'bullet': unknown simulator\(s\) \['bullet'\]"),
    (CMP + ["--simulators", "drake", "--out", "o"], 2, r"--simulators 'drake': compare always runs MuJoCo"),
    (CMP + ["--simulators", "mujoco,mujoco", "--out", "o"], 2, r"a simulator is named twice"),
    (SWP + ["--simulators", "ode", "--out", "o"], 2, r"--simulators 'ode': unknown simulator\(s\)"),
    (["compare", "--scenario", "square", "--simulators", "drake", "--out", "o"], 2,
     r"--simulators 'drake': compare always runs MuJoCo"),
    (["simulate", "--scenario", "square", "--model", "drake", "--integrator", "euler", "--out", "o"], 2,
     r"--integrator applies to --model mujoco only"),
    (["simulate", "--scenario", "square", "--model", "rigid", "--physics", "real", "--out", "o"], 2,
     r"--physics applies to --model mujoco or drake only"),
    (["identify", "--log", "afile", "--free", "R", "--nuisance", "wobble", "--out", "o"], 2,
     r"--nuisance 'wobble': allowed a comma-separated subset of offsets, gains"),
    (["identify", "--log", "afile", "--free", "R", "--nuisance", "offsets,offsets", "--out", "o"], 2,
     r"--nuisance 'offsets,offsets': allowed .* each once"),
    (["identify", "--log", "afile", "--free", "R", "--bootstrap", "50", "--out", "o"], 2,
     r"--bootstrap 50: the number of bootstrap refits, allowed 100 \.\. 100000"),
    (["identify", "--log", "afile", "--free", "R", "--bootstrap", "100", "--fisher", "--out", "o"], 2,
     r"--bootstrap 100 applies to a fit, and --fisher fits nothing"),
    (["identify", "--log", "afile", "--free", "R", "--nuisance", "delay,offsets,delay", "--out", "o"], 2,
     r"--nuisance 'delay,offsets,delay': allowed a comma-separated subset of offsets, gains, delay, each once"),
    (["identify", "--log", "afile", "--free", "R", "--inputs", "prbs", "--out", "o"], 2,
     r"--inputs 'prbs' applies to --fisher only"),
    (["identify", "--log", "afile", "--free", "R", "--fisher", "--inputs", "wobble", "--out", "o"], 2,
     r"--inputs 'wobble': allowed 'all' or a comma-separated subset of fig8, fig9, fig10, steps, chirp, prbs"),
    (["identify", "--log", "afile", "--free", "R", "--fisher", "--inputs", "prbs,prbs", "--out", "o"], 2,
     r"--inputs 'prbs,prbs': allowed .* each once"),
    # --- --live-wait, info --layout
    (SIM + ["--live-wait", "5", "--out", "o"], 2, r"--live-wait applies to --live only"),
    (CMP + ["--live", "--live-wait", "-1", "--out", "o"], 2, r"--live-wait = -1.0: must be a number of seconds > 0"),
    (CMP + ["--live", "--live-wait", "x", "--out", "o"], 2, r"argument --live-wait: invalid float value: 'x'"),
    (["info", "nope.mcap", "--layout", "l.json"], 2, r"FILE 'nope.mcap': no such file"),
    (["info", "afile", "--layout", "l.json"], 2, r"FILE 'afile': not a readable MCAP file"),
    # --- input files that are not regular files on disk: one check for info, identify and recover
    (["info", "fifo.mcap"], 2, r"FILE 'fifo.mcap' is a FIFO \(named pipe\), not a regular file"),
    (["info", "/dev/null"], 2, r"FILE '/dev/null' is a device, not a regular file"),
    (["info", "null.mcap"], 2, r"FILE 'null.mcap' \(a symbolic link to '/dev/null'\) is a device"),
    (["info", "adir"], 2, r"FILE 'adir' is a directory, not a regular file"),
    (["info", "empty.mcap"], 2, r"FILE 'empty.mcap' is empty \(0 bytes"),
    (["recover", "null.mcap", "o.mcap"], 2, r"SRC 'null.mcap' \(a symbolic link to '/dev/null'\) is a device"),
    (["recover", "fifo.mcap", "o.mcap"], 2, r"SRC 'fifo.mcap' is a FIFO"),
    (["identify", "--log", "fifo.mcap", "--free", "R", "--out", "o"], 2, r"--log 'fifo.mcap' is a FIFO"),
    (["identify", "--log", "/dev/null", "--free", "R", "--out", "o"], 2, r"--log '/dev/null' is a device"),
    (["identify", "--log", "null.mcap", "--free", "R", "--out", "o"], 2,
     r"--log 'null.mcap' \(a symbolic link to '/dev/null'\) is a device"),
    (["identify", "--log", "adir", "--free", "R", "--out", "o"], 2, r"--log 'adir' is a directory"),
    (["identify", "--log", "empty.mcap", "--free", "R", "--out", "o"], 2, r"--log 'empty.mcap' is empty \(0 bytes"),
    (["identify", "--log", "nomsgs.mcap", "--free", "R", "--out", "o"], 2,
     r"--log 'nomsgs.mcap' holds no robot's state .*not a diffbot run log"),
    (["identify", "--log", "latin1.csv", "--free", "R", "--out", "o"], 2,
     r"--log 'latin1.csv': not UTF-8 text \(byte 0xe9 at offset 66, line 2, cannot"),
    # --- up-front work and memory estimates (--max-steps, sweep --max-memory-gb)
    (SIM_MJ + ["--max-steps", "10", "--out", "o"], 2, r"estimated 2e\+04 MuJoCo steps, .* over --max-steps 10"),
    (CMP + ["--max-steps", "0", "--out", "o"], 2, r"--max-steps = 0.0: must be a finite number of steps > 0"),
    (CMP + ["--max-steps", "x", "--out", "o"], 2, r"argument --max-steps: invalid float value: 'x'"),
    (SWP0 + ["--max-steps", "100", "--out", "o"], 2, r"sweep of 2 point\(s\) x 20,000 steps .* over --max-steps 100"),
    (SWP0 + ["--max-memory-gb", "0", "--out", "o"], 2, r"--max-memory-gb = 0.0: must be a finite number > 0"),
    (SWP0 + ["--max-memory-gb", "1e-6", "--out", "o"], 2, r"GB of memory .* over --max-memory-gb 1e-06"),
    (["run-all", "--max-steps", "1e3", "--out", "o"], 2,
     r"run-all \(16 run group\(s\) at dt = 0.001 s; .*\): estimated 2.\d+e\+06 MuJoCo steps, .* over --max-steps 1e\+03"),
    (["run-all", "--fast", "--only", "fig9", "--max-steps", "1e4", "--out", "o"], 2,
     r"run-all --fast --only fig9 \(1 run group\(s\) .*\): estimated 1.2e\+04 MuJoCo steps"),
    (["run-all", "--max-steps", "-1", "--out", "o"], 2, r"--max-steps = -1.0: must be a finite number of steps > 0"),
    (["run-all", "--only", "A", "--max-memory-gb", "0.5", "--out", "o"], 2,
     r"run-all --only A: estimated 0.6\d* GB of memory \(the longest run's .* samples x 1.1 kB, plus 0.3 GB each for "
     r"this process and its render worker\); over --max-memory-gb 0.5"),
    (["run-all", "--max-memory-gb", "nan", "--out", "o"], 2, r"--max-memory-gb = nan: must be a finite number > 0"),
    (["info", "notmcap.mcap", "--max-memory-gb", "1e-9"], 2,
     r"info of FILE 'notmcap.mcap': estimated 0.125 GB of memory \(25 bytes x 5.5 \(the reader's buffers\), plus "
     r"0.125 GB\); over --max-memory-gb 1e-09"),
    (["info", "notmcap.mcap", "--max-memory-gb", "0"], 2, r"--max-memory-gb = 0.0: must be a finite number > 0"),
    # --- parameters the run would ignore: T_s outside the closed loop (the contact law's: every robot of real
    # parts runs the law, and --physics paper refuses them with the real-only parameters)
    (SIM + ["--set", "T_s=0.05", "--out", "o"], 2, r"T_s is the controller's sample period, used by the closed-loop "
     r"scenarios only \(lemniscate, square, step_v, step_w\); simulate fig9 --model paper"),
    (SWP + ["--grid", "T_s=0.01,0.02", "--out", "o"], 2, r"T_s is the controller's sample period.*; sweep fig9"),
    (["steady-state", "--case", "A", "--set", "T_s=0.02"], 2, r"T_s is .*; steady-state --case A ignores it"),
    # --- the memory of recover, identify and a --params file, estimated from the input's size before it is read
    (["recover", "notmcap.mcap", "o.mcap", "--max-memory-gb", "0"], 2, r"--max-memory-gb = 0.0: must be a finite"),
    (["recover", "notmcap.mcap", "o.mcap", "--max-memory-gb", "1e-9"], 2,
     r"recover of SRC 'notmcap.mcap': estimated 0.125 GB of memory \(25 bytes x 2 \(the file and a copy\).* over "
     r"--max-memory-gb 1e-09"),
    (["identify", "--log", "afile", "--free", "R", "--max-memory-gb", "nan", "--out", "o"], 2,
     r"--max-memory-gb = nan: must be a finite number > 0"),
    (["identify", "--log", "latin1.csv", "--free", "R", "--max-memory-gb", "1e-9", "--out", "o"], 2,
     r"identify of --log 'latin1.csv': estimated 0.16 GB of memory \(2 samples \(lines of the CSV\) x 1.23 kB"),
    (SIM + ["--params", "neg.toml", "--max-memory-gb", "1e-9", "--out", "o"], 2,
     r"--params neg.toml: estimated 0.3 GB of memory \(9 bytes of TOML x 4.7"),
    # --- identify --noise: the Fisher report's assumed noise only, in (0, 1)
    (["identify", "--log", "afile", "--free", "R", "--noise", "-5", "--out", "o"], 2,
     r"--noise -5.0 applies to --fisher only"),
    (["identify", "--log", "afile", "--free", "R", "--fisher", "--noise", "-5", "--out", "o"], 2,
     r"--noise -5.0: the noise level as a fraction of each signal's peak, in \(0, 1\)"),
    (["identify", "--log", "afile", "--free", "R", "--fisher", "--noise", "nan", "--out", "o"], 2,
     r"--noise nan: the noise level"),
    # --- a value the model cannot compute with (its first steps probed before anything runs): bad input, named
    # with the range that computes
    (SIM + ["--set", "U_0=1e100", "--dt", "0.1", "--no-log", "--out", "o"], 2,
     r"the analytic paper model at --dt 0.1: U_0 = 1e\+100 V \(computable here: about U_0 <= \d.*e\+\d+ V, found by "
     r"this probe with the other parameters as given; physically allowed > 0 V, the preset's 10\): the paper model's "
     r"i_L, .* are not finite"),
    (SIM_MJ + ["--set", "m=1e300", "--dt", "0.01", "--out", "o"], 2,
     r"the MuJoCo robot \(--dt 0.01, .*\): m = 1e\+300 kg \(computable here: about m <= .* kg, .*physically allowed "
     r"> 0 kg, the preset's 1.25\): MuJoCo warns mjWARN_INERTIA"),
    (SIM_MJ + ["--set", "r=1e-30", "--out", "o"], 2,
     r"r = 1e-30 m \(computable here: about r >= .* m, .*\): the MuJoCo robot cannot be built \(mass and inertia of "
     r"moving bodies must be larger than mjMINVAL"),
    # --- a run whose physics check fails: ran, and the check failed (exit 1); mu = 1 slips in the paper's world
    (SIM_MJ + ["--set", "mu=1", "--dt", "0.01", "--no-log", "--out", "o"], 1,
     r"check failed: simulate fig9: \d+ check\(s\) failed .*the first: "),
    # --- a steady state that is not finite: the parameter named with the range whose steady state is
    (["steady-state", "--case", "B", "--set", "U_0=1e308", "--json"], 2,
     r"steady-state --case B: U_0 = 1e\+308 V \(computable here: about U_0 <= \S+ V, .*\): the paper model's steady "
     r"state is not finite \(i_L, "),
    (["steady-state", "--case", "A", "--set", "U_0=1e308"], 2, r"U_0 = 1e\+308 V .*steady state is not finite"),
    (["steady-state", "--case", "A", "--model", "rigid", "--set", "U_0=1e308"], 2,
     r"the rigid model's steady state (is not finite|cannot be computed)"),
]

#: the cases that also run as the real console script: argparse's usage error, a --params file, --out
#: holding earlier results, MuJoCo's compiler refusing the plugin's robot, a run that fails a check with
#: its --out kept (exit 1), and one without --out (recover's bad input runs as a process in
#: tests/test_mcap_recover.py, a valid --set value below, and the --set values all go through one parser)
IN_A_PROCESS = [
    [],
    ["params", "--params", "bad.toml"],
    SIM + ["--out", "full"],
    SIM_MJ + ["--set", "L=0.0005", "--out", "o"],
    SIM_MJ + ["--set", "mu=1", "--dt", "0.01", "--no-log", "--out", "o"],
    ["steady-state", "--case", "B", "--set", "U_0=1e308", "--json"],
]


def _id(argv: list[str]) -> str:
    return " ".join(argv)[:80] or "(nothing)"


@pytest.mark.parametrize("case", CASES, ids=[_id(c[0]) for c in CASES])
def test_bad_input_is_named_with_its_exit_code(case, tmp_path, record_property):
    check_case(*case, tmp_path)
    record_property(HOSTILE, OUTCOME[case[1]])


@pytest.mark.parametrize("argv", IN_A_PROCESS, ids=[_id(a) for a in IN_A_PROCESS])
def test_the_console_script_in_a_process_of_its_own_agrees(argv, tmp_path, record_property):
    (case,) = [c for c in CASES if c[0] == argv]            # the subset is made of table cases
    r = check_case(*case, tmp_path / "proc", run=run_subprocess)
    assert r == check_case(*case, tmp_path / "here")         # the same exit code, stdout and stderr
    record_property(HOSTILE, OUTCOME[case[1]] + " as a process")


def test_a_valid_value_runs_in_a_process_of_its_own(tmp_path):
    r = run_subprocess(["params", "--set", "R=2.5"], tmp_path)
    assert (r.returncode, r.stderr) == (0, "") and re.search(r"\bR\b.*2\.5", r.stdout), r
    assert r == run_in_process(["params", "--set", "R=2.5"], tmp_path)
    assert list(tmp_path.iterdir()) == []


#: options that take a value without a case here, and why: --live-host serves on any address the user
#: names; a cluster --address is only known bad once connected (tests/test_sweep_ray.py); identify reads
#: the log before its other options, so their cases need a real log (tests/test_identify_cli.py)
WITHOUT_A_CASE = {"simulate": {"--live-host"}, "compare": {"--live-host"}, "sweep": {"--address"},
                  "identify": {"--set", "--robot", "--params"}}


def _help(argv: list[str], tmp: Path) -> str:
    r = run_in_process(argv + ["--help"], tmp)
    assert r.returncode == 0, r
    return r.stdout


def _options_with_a_value(tmp: Path) -> dict[str, set[str]]:
    """Subcommand -> its options that take a value, read from its usage line (``--dt DT``, ``--live [PORT]``)."""
    top = _help([], tmp)
    commands = re.findall(r"^    (\S+)", top.split("\n  COMMAND\n")[1].split("\n\n")[0], re.M)
    out = {}
    for cmd in commands:
        usage = _help([cmd], tmp).split("\n\n")[0]
        out[cmd] = set(re.findall(r"(--[\w-]+)[ =]\[?[A-Z{]", usage))
    return out


def test_every_option_that_takes_a_value_has_a_hostile_case(tmp_path):
    given_: dict[str, set[str]] = {}
    for argv, _, _ in CASES:
        cmd = next((a for a in argv if not a.startswith("-")), None)
        given_.setdefault(cmd, set()).update(a.split("=")[0] for a in argv if a.startswith("--"))
    options = _options_with_a_value(tmp_path)
    assert {"simulate", "sweep", "identify"} <= set(options) and "--dt" in options["simulate"], options
    missing = {cmd: sorted(opts - given_.get(cmd, set()) - WITHOUT_A_CASE.get(cmd, set()))
               for cmd, opts in options.items()}
    missing = {cmd: opts for cmd, opts in missing.items() if opts}
    assert not missing, f"options without a hostile case (add one to CASES): {missing}"


GENERATED = 60

_VALUE_TEXT = st.one_of(
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12),
    st.from_regex(r"\A[ +-]?[0-9_.eExXinfa]{0,10}\Z"),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**400, 10**400).map(str),
)


def _oracle(name: str, text: str) -> bool:
    """Accept exactly: a plain decimal, finite, that Params accepts for ``name``."""
    t = text.strip()
    if "\x00" in text or not NUMBER_RE.fullmatch(t):
        return False
    v = float(t)
    if v != v or v in (float("inf"), float("-inf")):
        return False
    try:
        PAPER.replace(**{name: v})
    except ParameterError:
        return False
    return True


@settings(max_examples=GENERATED, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(name=st.sampled_from([f for f in Params.__dataclass_fields__]), text=_VALUE_TEXT)
def test_generated_set_values_follow_the_oracle(tmp_path_factory, record_property, name, text):
    if "\x00" in text:            # a NUL cannot be passed through execve; the OS refuses it before diffbot
        return
    cwd = tmp_path_factory.mktemp("gen")
    r = run_in_process(["params", "--set", f"{name}={text}"], cwd)
    assert "Traceback" not in r.stderr, r.stderr
    want = 0 if _oracle(name, text) else 2
    assert r.returncode == want, (name, text, r.returncode, r.stderr)
    if want == 2:
        assert re.search(rf"parameters? .*\b{name}\b|--set", r.stderr), r.stderr
    assert list(cwd.iterdir()) == []
    record_property(HOSTILE, OUTCOME[want] + " generated")


#: the hostile inputs of the other files that feed the command bad input (each records its outcome too)
OTHER_FILES = {
    "test_trust_numbers": lambda m: 3 * len(m.CASES),           # simulate, and both models' steady state
    "test_trust_inputs": lambda m: (len(m.test_refused_before_anything_runs.pytestmark[0].args[1])
                                    + m.test_generated_toml_is_read_or_refused_naming_the_file
                                    ._hypothesis_internal_use_settings.max_examples),
}


def test_the_hostile_inputs_number_past_500():
    """The inputs of this file and of the other hostile files, counted from their tables (each test records its
    outcome; the run's summary line prints them by outcome: conftest.pytest_terminal_summary)."""
    import collections
    import importlib

    here = collections.Counter(OUTCOME[c] for _, c, _ in CASES)
    here["generated --set values"] = GENERATED
    here["as a process of its own"] = len(IN_A_PROCESS)
    others = {name: count(importlib.import_module(name)) for name, count in OTHER_FILES.items()}
    total = sum(here.values()) + sum(others.values())
    print(f"hostile inputs: {dict(here)}, {others}; total {total}")
    assert total > 500, (here, others)

