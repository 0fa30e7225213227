"""mujoco.sysid on the MuJoCo robot (diffbot_mj.identify._mjsysid): it reaches the plugin's parameters and recovers them.

The coverage over replicates is benchmarks/bench_identify_coverage.py --engines sysid; here a
1.5 s fig9 log (100 Hz) so the fits cost a few seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

import analytic
import diffbot_mj
from analytic import identify as I
from diffbot_mj.identify import _mjsysid as mjsysid

SC = analytic.get_scenario("fig9")
TRUTH = SC.params().replace(R=2.4, K=0.11, R_z=0.35)


@pytest.fixture(scope="module")
def log() -> I.LogData:
    tr = diffbot_mj.simulate_scenario(SC, TRUTH, dt=1e-3, t_end=1.5)
    full = I.LogData.from_trajectory(tr)
    k = slice(None, None, 10)
    return I.LogData(full.t[k], full.u[k], full.y[k])


def test_extra_installed():
    """The setup installs mujoco-core[sysid]: without it sysid has no optimize."""
    assert mjsysid.available() is None


def test_recovers_plugin_parameters(log):
    """Noiseless log of the same model: R and R_z (plugin config attributes) back to the truth.

    Budget: the rollout is the log's own model and step, so the residual at the truth is 0 to
    roundoff; measured on a 4 s log: relative error <= 2e-11 (1e-8 asked: the optimiser stops on its
    gradient tolerance, not at roundoff).
    """
    start = TRUTH.replace(R=0.8 * TRUTH.R, R_z=1.2 * TRUTH.R_z)
    f = mjsysid.fit(log, SC, start, ["R", "R_z"])
    for n in ("R", "R_z"):
        assert f.estimates[n] == pytest.approx(getattr(TRUTH, n), rel=1e-8)
        lo, hi = f.interval95[n]
        assert lo <= f.estimates[n] <= hi
    assert f.residual_calls > 2 and f.offsets == {}


def test_bias_on_a_signal(log):
    """sysid's apply_bias: an offset of 2 % of i_L's peak on the log comes back as that offset."""
    y = log.y.copy()
    off = 0.02 * np.max(np.abs(y[:, 0]))
    y[:, 0] += off
    f = mjsysid.fit(I.LogData(log.t, log.u, y), SC, TRUTH.replace(K=0.9 * TRUTH.K), ["K"], offsets=True)
    assert f.estimates["K"] == pytest.approx(TRUTH.K, rel=1e-7)
    assert f.offsets["i_L"] == pytest.approx(off, rel=1e-6)
    assert set(f.offsets) == set(I.SIGNALS)
    assert max(abs(v) for s, v in f.offsets.items() if s != "i_L") < 1e-9


def test_unreachable(log):
    with pytest.raises(mjsysid.SysidError, match="plugin's config attributes only"):
        mjsysid.fit(log, SC, TRUTH, ["m"])
    with pytest.raises(mjsysid.SysidError, match="not a whole multiple"):
        mjsysid.fit(log, SC, TRUTH, ["R"], dt=3e-3)


def test_without_the_extra(monkeypatch, log):
    """Without the extra's modules sysid has no optimizer: said, naming what is missing and the extra to install."""
    import importlib.metadata

    import mujoco.sysid

    monkeypatch.delattr(mujoco.sysid, "optimize")
    real = importlib.metadata.distribution

    def distribution(name):
        if name == "absl-py":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "distribution", distribution)
    why = mjsysid.available()
    assert why and "mujoco-core[sysid]==" in why and "absl-py is missing" in why
    with pytest.raises(mjsysid.SysidError, match="no optimizer"):
        mjsysid.fit(log, SC, TRUTH, ["R"])
