"""The native plugin re-reads its configuration for a new model at a freed model's address.

The plugin keeps its configuration per mjData and re-reads it when the mjData is stepped with
another model (mujoco.rollout shares a thread's mjData across the rollouts' models). A fit
that recompiles the model per parameter set (mujoco.sysid does) frees a model and compiles the
next one, which glibc places at the same address: a comparison of the pointer alone would keep
the old R_z. The plugin compares the attribute text too.
"""

from __future__ import annotations

import gc

import mujoco
import numpy as np
import pytest

import analytic
from diffbot_mj import native
from diffbot_mj.robot import build_spec

P = analytic.PAPER
I_LP = np.array([1.0, 0.5])      # currents [A]; the robot at rest, so the back-EMF is 0
U_LP = np.array([0.2, 0.3])      # duties


def _set_rz(spec: mujoco.MjSpec, rz: float) -> None:
    plg = spec.plugins[0]
    cfg = dict(plg.config)
    cfg["R_z"] = repr(rz)
    plg.config = cfg


def _act_dot(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    d.act[:] = I_LP
    d.ctrl[:] = U_LP
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return d.act_dot.copy()


def _expected(rz: float) -> np.ndarray:
    # eq. (11a,b) at omega = 0: L di/dt = u U_0 - R i - R_z (i_L + i_P)
    return (U_LP * P.U_0 - P.R * I_LP - rz * I_LP.sum()) / P.L


@pytest.fixture()
def spec() -> mujoco.MjSpec:
    native.load()
    return build_spec(P, motor="plugin")


def test_same_address_new_attributes(spec):
    """The same mjModel pointer with other attribute text (written in place) is re-read."""
    _set_rz(spec, 0.35)
    ma, mb = spec.compile(), spec.compile()
    d = mujoco.MjData(ma)
    np.testing.assert_allclose(_act_dot(mb, d), _expected(0.35), rtol=1e-15)
    text = bytes(mb.plugin_attr.view(np.uint8)).replace(b"0.35\x00", b"0.45\x00", 1)
    assert text != bytes(mb.plugin_attr.view(np.uint8))
    mb.plugin_attr[:] = np.frombuffer(text, dtype=np.int8)
    np.testing.assert_allclose(_act_dot(mb, d), _expected(0.45), rtol=1e-15)
    np.testing.assert_allclose(_act_dot(ma, d), _expected(0.35), rtol=1e-15)


def test_new_model_at_freed_address(spec):
    """A model compiled after another was freed, at its address, with another R_z: its own R_z is used."""
    ma = spec.compile()
    d = mujoco.MjData(ma)
    rz = 0.35
    _set_rz(spec, rz)
    mb = spec.compile()
    for _ in range(20):
        np.testing.assert_allclose(_act_dot(mb, d), _expected(rz), rtol=1e-15)   # d now holds mb's R_z
        addr = mb._address
        del mb
        gc.collect()
        rz += 0.01
        _set_rz(spec, rz)
        mb = spec.compile()
        if mb._address == addr:
            break
    else:
        pytest.skip("the allocator placed none of 20 new models at the freed model's address")
    np.testing.assert_allclose(_act_dot(mb, d), _expected(rz), rtol=1e-15)
