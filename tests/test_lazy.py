"""A lazy front door loads a package's module only when one of its names is first read."""

import subprocess
import sys

import pytest

from diffbot_mj.lazy import front_door


def test_a_name_is_imported_from_its_module_once_and_an_unknown_one_is_named():
    ns: dict = {}
    getattr_, dir_ = front_door("diffbot_mj", {"front_door": "lazy"}, ns)
    assert getattr_("front_door") is front_door and ns["front_door"] is front_door
    assert "front_door" in dir_()
    with pytest.raises(AttributeError, match="module 'diffbot_mj' has no attribute 'nope'"):
        getattr_("nope")


def test_importing_a_lazy_door_loads_none_of_its_modules():
    code = ("import sys, diffbot_mj.report as r, diffbot_mj.drake as d, diffbot_mj.identify as i\n"
            "print(sorted(m for m in sys.modules if m.startswith(('diffbot_mj.report.', 'diffbot_mj.drake.',"
            " 'diffbot_mj.identify.', 'matplotlib', 'pydrake'))))\n"
            "r.plot_dynamics\n"
            "print('diffbot_mj.report._plots' in sys.modules, 'matplotlib' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True True", out
