import math
import os

import numpy as np
import pytest
from hypothesis import strategies as st

import analytic
import diffbot_mj  # noqa: F401 - first: its OpenGL default must precede any test module's import of mujoco
from analytic import PAPER


def _loguniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def valid_params(draw):
    """Random valid parameter sets: each positive quantity within x0.2..x5 of the paper's."""
    p = PAPER
    scaled = {n: draw(_loguniform(0.2 * getattr(p, n), 5 * getattr(p, n)))
              for n in ("R", "L", "K", "U_0", "J", "k_r", "p_G", "r", "m", "k_v", "J_T", "k_omega")}
    l_L = draw(st.floats(0.0, 0.15))
    l_P = draw(st.floats(0.0, 0.15).filter(lambda v: l_L + v > 0.02))
    return p.replace(**scaled, l_L=l_L, l_P=l_P, R_z=draw(st.floats(0.0, 1.0)),
                     l_T=draw(st.floats(-0.05, 0.05)), l_K=draw(st.floats(0.01, 0.1)))


def slowest_time_constant(p) -> float:
    """1/|slowest eigenvalue| of the reduced model [s]."""
    ev = np.linalg.eigvals(analytic.reduced_state_space(p).A)
    return float(1.0 / np.min(np.abs(ev.real)))


def energy_balance(tr, p):
    """(stored energy (n,), cumulative supply - losses (n,)) along a trajectory [J].

    Supply: the two amplifier outputs u_x U_0 i_x. Losses: R i^2 in each winding,
    R_z (i_L + i_P)^2 in the source, k_r w^2 in each rotor, k_v v_B^2 and
    k_w w_B^2 on the chassis. Stored: L i^2/2, J w^2/2, m v_B^2/2 + J_B w_B^2/2
    (also the rigid body's exact kinetic energy m|v_T|^2/2 + J_T w_B^2/2).
    """
    iL, iP, wL, wP, v, w = (tr[c] for c in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B"))
    supply = p.U_0 * (tr["u_L"] * iL + tr["u_P"] * iP)
    losses = (p.R * (iL**2 + iP**2) + p.R_z * (iL + iP) ** 2 + p.k_r * (wL**2 + wP**2)
              + p.k_v * v**2 + p.k_omega * w**2)
    stored = 0.5 * (p.L * (iL**2 + iP**2) + p.J * (wL**2 + wP**2) + p.m * v**2 + p.J_B * w**2)
    t = tr.t
    # Trapezoid per step. The inputs are piecewise constant and right-continuous:
    # the step [t_k, t_k+1] runs on the input sampled at t_k, so both ends of the
    # step use u[k] (the currents are continuous, the inputs are not).
    uL, uP = tr["u_L"][:-1], tr["u_P"][:-1]
    f_left = p.U_0 * (uL * iL[:-1] + uP * iP[:-1]) - losses[:-1]
    f_right = p.U_0 * (uL * iL[1:] + uP * iP[1:]) - losses[1:]
    h = np.diff(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * h * (f_left + f_right))])
    # The trapezoid rule's own error, h^3/12 |f''| per step, with f'' from second
    # differences of f (inside one input segment; the input switches are few).
    f = p.U_0 * (tr["u_L"] * iL + tr["u_P"] * iP) - losses
    f2 = np.abs(np.diff(f, 2)) / h[0] ** 2
    same = (np.diff(tr["u_L"], 2) == 0) & (np.diff(tr["u_P"], 2) == 0)
    f2 = np.where(same, f2, 0.0)
    budget = np.concatenate([[0.0, 0.0], np.cumsum(h[0] ** 3 / 12 * f2)])
    return stored - stored[0], cum, budget


def missing(reason: str) -> None:
    """Something scripts/setup.sh installs is absent: a failure under CI (a skip would hide the broken
    install step), a skip with the reason on a developer's partial setup."""
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (CI runs scripts/setup.sh, which installs it: the install step is broken)")
    pytest.skip(reason)


#: the outcome a hostile-input test records for each input it feeds the command (``record_property``)
HOSTILE = "hostile input"
OUTCOME = {0: "exit 0 (ran)", 1: "exit 1 (ran, a check failed, named)", 2: "exit 2 (refused, named)"}


def pytest_terminal_summary(terminalreporter):
    """The hostile inputs of this run counted by outcome (every test that records :data:`HOSTILE`; with
    xdist the reports carry the properties to the controller)."""
    from collections import Counter

    counts = Counter(v for key in ("passed", "failed") for rep in terminalreporter.stats.get(key, [])
                     if getattr(rep, "when", None) == "call" for k, v in getattr(rep, "user_properties", ())
                     if k == HOSTILE)
    if counts:
        terminalreporter.write_line(f"hostile inputs by outcome: {', '.join(f'{k}: {v}' for k, v in sorted(counts.items()))}"
                                    f"; total {sum(counts.values())}")
    _file_times(terminalreporter)


#: how many of the costliest test files the run's summary names (:func:`_file_times`)
FILES_SHOWN = 25


def _file_times(terminalreporter) -> None:
    """The test files by their summed time (setup, call and teardown of every test; with xdist each report
    carries its duration to the controller), costliest first: what :data:`LONGEST_FIRST` is ordered by, and
    where the suite's time goes."""
    from collections import defaultdict

    per_file: dict[str, float] = defaultdict(float)
    for reps in terminalreporter.stats.values():
        for rep in reps:
            if isinstance(getattr(rep, "nodeid", None), str) and isinstance(getattr(rep, "duration", None), float):
                per_file[rep.nodeid.split("::", 1)[0]] += rep.duration
    if not per_file:
        return
    total = sum(per_file.values())
    top = sorted(per_file.items(), key=lambda kv: -kv[1])[:FILES_SHOWN]
    terminalreporter.write_line(f"test time by file (summed over tests, {total:.0f} s in all; the {len(top)} "
                                f"costliest): " + ", ".join(f"{f.removeprefix('tests/')} {s:.0f} s" for f, s in top))
#: The test files that cost the most, most first (summed test time of one parallel run, in s, at load 4.3-5
#: from another engineer's work beside it, 1963 s in all: run_all 186, fault_harness_batch 137 (the sweep and
#: run-all chains: a file of its own, so that the two halves of the fault harness run on two workers),
#: fault_harness 111, sweep_ray 108, identify_mujoco 81, install_wheel 77, mujoco_agreement 70, live 65,
#: hostile 56, identify_honest 55, sweep_validity 45, analytic 43, mcap_recover 42, faults 42, limits 38,
#: identify_cli 37, sweep_resume 36, render_video 35, cli_log 34, trust_recover 33, recording 33,
#: architecture 33, plugin_parse 29). scripts/test.sh hands whole files to the xdist workers in collection order
#: (--no-loadscope-reorder): longest first, so that no long file starts last while the other worker runs
#: dry (xdist's own reorder, by number of tests, put the few-test long files last). A file not listed keeps
#: its place after these; a stale list costs time, never a result.
LONGEST_FIRST = ("test_run_all", "test_fault_harness_batch", "test_fault_harness", "test_sweep_ray",
                 "test_identify_mujoco", "test_install_wheel", "test_mujoco_agreement", "test_live", "test_hostile",
                 "test_identify_honest", "test_sweep_validity", "test_analytic", "test_mcap_recover", "test_faults",
                 "test_limits", "test_identify_cli", "test_sweep_resume", "test_render_video", "test_cli_log",
                 "test_trust_recover", "test_recording", "test_architecture", "test_plugin_parse")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))     # stable: a file's own order is kept


@pytest.fixture(autouse=True, scope="session")
def _nothing_written_into_the_checkout():
    """MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory (the checkout, when
    tests run): every rollout routes its warnings (``simulation.mujoco_warnings``), and this fails the run if one
    did not. The file is git-ignored, so only this check sees it."""
    log = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "MUJOCO_LOG.TXT")
    before = os.path.exists(log)
    yield
    assert before or not os.path.exists(log), f"a test left {log}: a MuJoCo rollout whose warnings are not routed"
