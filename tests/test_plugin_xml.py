"""mjcf/diffbot/diffbot_plugin.xml: generated from scene.xml + diffbot.xml, equal to the built plugin model."""

import mujoco
import numpy as np
import pytest

from analytic import PAPER
from diffbot_mj import native, robot


@pytest.fixture(scope="module", autouse=True)
def _loaded():
    native.load()


def test_plugin_xml_is_up_to_date():
    assert native.PLUGIN_XML.read_text() == native.plugin_xml_text(PAPER), (
        "mjcf/diffbot/diffbot_plugin.xml is stale (scene.xml, diffbot.xml or the plugin config changed): "
        "regenerate it with `.venv/bin/python -m diffbot_mj.native`")


def test_plugin_xml_equals_the_built_plugin_model():
    a = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML))
    b = robot.build_model(PAPER, 1e-3, "rk4", "plugin").model
    differ = []
    for name in dir(a):
        if name.startswith("_"):
            continue
        try:
            x, y = getattr(a, name), getattr(b, name)
        except Exception:
            continue
        if isinstance(x, np.ndarray):
            if x.shape != y.shape:
                differ.append(name)
            elif x.dtype.kind == "f":
                if not np.allclose(x, y, rtol=1e-12, atol=0.0):
                    differ.append(name)
            elif not np.array_equal(x, y):
                differ.append(name)
    assert differ == []
    for f in ("timestep", "integrator", "tolerance", "impratio", "cone", "iterations"):
        assert getattr(a.opt, f) == getattr(b.opt, f), f
    np.testing.assert_array_equal(a.opt.gravity, b.opt.gravity)


def test_plugin_xml_declares_one_instance_for_both_motors():
    m = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML))
    assert m.nplugin == 1
    assert [m.actuator(i).name for i in range(m.nu)] == list(native.ACTUATORS)
    assert list(m.actuator_plugin) == [0, 0]
    assert list(m.actuator_actnum) == [1, 1]
    np.testing.assert_array_equal(m.actuator_gear[:, 0], [PAPER.p_G, PAPER.p_G])
    # plugin_attr: the instance's values, NUL-separated, in the plugin's attribute order
    values = bytes(m.plugin_attr).decode().split("\0")
    order = ("R", "L", "K", "R_z", "U0", "site", "k_v", "k_omega")
    cfg = native.plugin_config(PAPER)
    assert values[:len(order)] == [cfg[k] for k in order]


def test_plugin_xml_steps_fig9():
    m = mujoco.MjModel.from_xml_path(str(native.PLUGIN_XML))
    d = mujoco.MjData(m)
    d.ctrl[:] = [0.0, 1.0]
    for _ in range(2000):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos)) and d.act[1] > 1.0 > abs(d.act[0])
    yaw = 2 * np.arctan2(d.qpos[6], d.qpos[3])
    assert yaw > 0.1  # right motor only: turns left (counter-clockwise)
