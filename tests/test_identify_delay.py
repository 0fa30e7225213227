"""A transport delay between the inputs and the signals, as a nuisance parameter of identify.

The delayed models are checked against an independent simulation whose input itself
starts late (a PulseTrain's phase, integrated by analytic.simulate with the edge as a
breakpoint), with the log recording the undelayed command, as a real robot's log does.
A fit without the delay calls the log model_error; with ``--nuisance delay`` it is ok
and the delay's interval covers the truth.

Cost: three paper-model fits, 120 s for four at a load average of 15 on the shared 2
cores (a fit is 2-4 s on a quiet machine).
"""

import json

import numpy as np
import pytest

import analytic
from analytic import fitmodels, inputs
from analytic import identify as I
from diffbot_mj.cli import main

FREE = ["R", "L", "K", "R_z", "k_omega"]
SC = analytic.get_scenario("fig9")
# l_T = 0: the robot the paper model describes exactly (see tests/test_identify_honest.py)
TRUTH = SC.params().replace(R=2.4, L=0.04, R_z=0.35, k_v=0.15, k_omega=0.945, K=0.11, l_T=0.0)
START = TRUTH.replace(**{n: 0.8 * getattr(TRUTH, n) for n in FREE})
TAU = 0.015                                     # 1.5 samples at 100 Hz


def delayed(model, tau, t_end=20.0, params=TRUTH):
    """fig9 whose u_P step reaches the robot ``tau`` late; the log's u_P is the command, 1 from t = 0."""
    u_p = inputs.PulseTrain(amplitude=1.0, period=100.0, duty=0.5, phase=tau)
    tr = analytic.simulate(params, SC.u_L, u_p, t_end, dt=1e-2, model=model, alpha0=SC.alpha0)
    log = I.LogData.from_trajectory(tr)
    u = log.u.copy()
    u[:, 1] = 1.0
    return I.LogData(log.t, u, log.y)


@pytest.mark.parametrize("model, tau, tol", [
    # measured: paper 3.2e-16 (roundoff of two matrix exponentials), rigid 4.4e-9 (DOP853 at rtol = atol =
    # 1e-12 with its dense output, ~1e-9 in analytic.fitmodels)
    ("paper", 0.015, 1e-14), ("paper", 0.02, 1e-14), ("rigid", 0.015, 2e-8), ("rigid", 0.02, 2e-8)])
def test_the_delayed_models_match_a_simulation_whose_input_starts_late(model, tau, tol):
    log = delayed(model, tau, t_end=2.0)
    y = fitmodels.signals(model, [TRUTH], log.dt, log.u, delay=tau)[0]
    err = np.max(np.abs(y - log.y), axis=0) / np.max(np.abs(log.y), axis=0)
    assert np.all(err < tol), dict(zip(I.SIGNALS, err))
    # and the delay matters: without it the same log is 6-10 % of the peak off
    y0 = fitmodels.signals(model, [TRUTH], log.dt, log.u)[0]
    assert np.max(np.abs(y0 - log.y)) > 0.05 * np.max(np.abs(log.y))


@pytest.mark.parametrize("tau", [-1e-3, float("nan"), float("inf")])
def test_a_negative_or_non_finite_delay_is_refused(tau):
    with pytest.raises(ValueError, match="transport delay is finite and >= 0"):
        fitmodels.signals("paper", [TRUTH], 0.01, np.zeros((10, 2)), delay=tau)


def test_a_delay_is_model_error_without_its_nuisance_parameter_and_recovered_with_it(tmp_path):
    """1 % white noise on the 15 ms-delayed log. Measured: without the delay both seeds are model_error (the
    currents' input correlation, p ~ 1e-70; the first seed checked here); with it ok, delay 14.87 and 14.84 ms, intervals +-0.42 ms
    covering 15 ms, the physical parameters within 2.6 standard errors. The second seed through the CLI."""
    log = delayed("paper", TAU)
    peak = np.max(np.abs(log.y), axis=0)
    misses = np.zeros(len(FREE))
    for seed in range(2):
        y = log.y + 0.01 * peak * np.random.default_rng(seed).standard_normal(log.y.shape)
        noisy = I.LogData(log.t, log.u, y)
        if seed == 0:
            bad = I.fit(noisy, START, FREE, "paper")
            assert "model_error" in bad.status.split("+"), bad.status
            good = I.fit(noisy, START, FREE, "paper", nuisance=("delay",))
            assert good.ok, good.messages
            est, iv = good.estimates, {**good.interval95, **good.nuisance_interval95}
        else:
            path = tmp_path / "log.csv"
            cols = ["t", "u_L", "u_P", *I.SIGNALS]
            a = np.column_stack([noisy.t, noisy.u, noisy.y])
            path.write_text(",".join(cols) + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in a) + "\n")
            out = tmp_path / "fit"
            sets = [x for n in ("l_L", "l_P", "l_T", "k_v") for x in ("--set", f"{n}={getattr(TRUTH, n)!r}")]
            start = [x for n in FREE for x in ("--set", f"{n}={getattr(START, n)!r}")]
            assert main(["identify", "--log", str(path), "--free", ",".join(FREE), "--nuisance", "delay",
                         "--out", str(out), *sets, *start]) == 0
            d = json.loads((out / "identify.json").read_text())
            assert d["status"] == "ok"
            est = d["estimates"]
            iv = {**d["interval95"], "delay": d["nuisance"]["delay"]["interval95"]}
            assert "| delay | s |" in (out / "identify.md").read_text()
        assert iv["delay"][0] <= TAU <= iv["delay"][1], iv["delay"]
        misses += [not iv[n][0] <= getattr(TRUTH, n) <= iv[n][1] for n in FREE]
        assert all(abs(est[n] / getattr(TRUTH, n) - 1) < 0.05 for n in FREE), est
    # a 95 % interval misses both of two seeds with probability 0.25 %
    assert np.all(misses <= 1), dict(zip(FREE, misses))
