"""The native MuJoCo plugin ``diffbot.dcmotor``: loader and MjSpec helpers.

The plugin (``native/diffbot_dcmotor.c``, built by ``pip install -e .`` into
``diffbot_mj/_native/libdiffbot_dcmotor.so``) is the C twin of the Python
callbacks of :mod:`diffbot_mj.motors`: ONE instance drives both wheel
actuators, because the supply resistance R_z couples their currents
(eq. 11a,b)::

    L di_x/dt = u_x U_0 - K w_x - R i_x - R_z (i_L + i_P),   force_x = K i_x

(``i_x`` = ``d.act``, ``u_x`` = ``d.ctrl`` = duty in [-1, 1], ``w_x`` =
``d.actuator_velocity`` = gear * wheel speed = motor speed; the gear p_G takes
the torque to the wheel), and the same instance adds the chassis drag
-k_v v_B h at site B and -k_omega w_B about the vertical to ``qfrc_passive``.
No Python runs inside ``mj_step``.

Use::

    from diffbot_mj import native
    bm = diffbot_mj.robot.build_model(params, motor="plugin")   # the robot driven by it
    native.apply_to_spec(spec, params)    # or convert any spec of the robot (loads the library)

Installed, the package registers :func:`register` under the ``mujoco.plugins`` entry
point group, so ``import mujoco`` loads the library by itself and MuJoCo's own viewer
opens the plugin robot: ``python -m mujoco.viewer --mjcf=mjcf/diffbot/diffbot_plugin.xml``.
"""

from __future__ import annotations

import json
import math
import os
import re
import threading
from pathlib import Path

from typing import TYPE_CHECKING

from .resources import mjcf_dir


__all__ = ["PLUGIN_NAME", "LIBRARY_NAME", "BUILD_INFO", "INSTANCE", "ACTUATORS", "SITE", "ENV_LIBRARY",
           "ENV_AUTOLOAD", "MJCF_DIR", "PLUGIN_XML", "PluginError", "library_path", "build_info", "check_version",
           "load", "register", "plugin_config", "apply_to_spec", "plugin_xml_text", "write_plugin_xml"]


# mujoco and analytic are imported where they are used: register() runs inside
# ``import mujoco`` (the mujoco.plugins entry point) and must load nothing but the library
if TYPE_CHECKING:
    import mujoco

    from analytic import Params

PLUGIN_NAME = "diffbot.dcmotor"
LIBRARY_NAME = "libdiffbot_dcmotor.so"
BUILD_INFO = "build_info.json"
INSTANCE = "dcmotor"
ACTUATORS = ("left_motor", "right_motor")
SITE = "B"
#: override the library location (a path to the .so); for development only
ENV_LIBRARY = "DIFFBOT_DCMOTOR_LIBRARY"
#: ``0`` turns off loading the library on ``import mujoco`` (the entry point)
ENV_AUTOLOAD = "DIFFBOT_DCMOTOR_AUTOLOAD"

# package data (the repository's top-level mjcf/), wherever diffbot-mj is installed
MJCF_DIR = mjcf_dir()
PLUGIN_XML = MJCF_DIR / "diffbot_plugin.xml"

_LOCK = threading.Lock()
_LOADED: Path | None = None


class PluginError(RuntimeError):
    """The native plugin is missing, was built for another MuJoCo, or failed to register."""


# --------------------------------------------------------------------------- finding and loading

def _candidates() -> list[Path]:
    env = os.environ.get(ENV_LIBRARY)
    if env:
        return [Path(env)]
    import diffbot_mj

    # an editable install (scikit-build-core, redirect mode) puts the build
    # output in site-packages/diffbot_mj/_native, and lists that directory in
    # diffbot_mj.__path__ beside the source tree; a normal install has one entry
    dirs = [Path(p) for p in getattr(diffbot_mj, "__path__", [])] + [Path(__file__).resolve().parent]
    out: list[Path] = []
    for d in dirs:
        c = d / "_native" / LIBRARY_NAME
        if c not in out:
            out.append(c)
    return out


def library_path() -> Path:
    """Path of the built plugin library; :class:`PluginError` if it was not built.

    Returns:
        The first of the candidate places that holds the library.

    Raises:
        PluginError: it is in none of them (the message names where it looked).
    """
    cands = _candidates()
    for c in cands:
        if c.is_file():
            return c
    raise PluginError(
        f"the {PLUGIN_NAME} plugin library {LIBRARY_NAME} is not built (looked in: "
        f"{', '.join(str(c.parent) for c in cands)}); build it with `pip install -e .` in the project root")


def build_info(lib: Path | None = None) -> dict:
    """What the library was built against (``build_info.json`` written by CMake next to it).

    Args:
        lib: the library file; None: :func:`library_path`.

    Returns:
        The file's content (``mujoco_version``, ``mujoco_version_header``, ...).

    Raises:
        PluginError: the file cannot be read or parsed (or the library was not built).
    """
    lib = library_path() if lib is None else Path(lib)
    f = lib.parent / BUILD_INFO
    try:
        return json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise PluginError(f"{f}: cannot read the plugin's build information ({e}); rebuild with `pip install -e .`")


def check_version(info: dict, version: int | None = None, version_string: str | None = None) -> None:
    """Raise :class:`PluginError` unless the library was built for the running MuJoCo.

    Args:
        info: the library's build information (:func:`build_info`).
        version: the running MuJoCo's ``mj_version()``; None: asked of MuJoCo.
        version_string: the running MuJoCo's ``mj_versionString()``; None: asked of MuJoCo.

    Raises:
        PluginError: either version differs from the one it was built for.
    """
    import mujoco

    version = mujoco.mj_version() if version is None else version
    version_string = mujoco.mj_versionString() if version_string is None else version_string
    built = info.get("mujoco_version_header")
    if built != version or info.get("mujoco_version") != version_string:
        raise PluginError(
            f"the {PLUGIN_NAME} plugin was built against MuJoCo {info.get('mujoco_version')} "
            f"({built}) but this process runs MuJoCo {version_string} ({version}); the plugin reads "
            "mjModel/mjData directly and must be rebuilt for it: `pip install -e .` in the project root")


def load() -> Path:
    """Load and register the plugin into this process' MuJoCo once; returns the library path.

    Idempotent and thread-safe. Refuses (:class:`PluginError`, before loading
    anything) a library built for another MuJoCo version.

    Returns:
        The library's path.

    Raises:
        PluginError: not built, built for another MuJoCo, or loaded without registering the plugin.
    """
    global _LOADED
    import mujoco

    with _LOCK:
        if _LOADED is not None:
            return _LOADED
        lib = library_path()
        check_version(build_info(lib))
        mujoco.mj_loadPluginLibrary(str(lib))
        import ctypes

        # the handle is the one mj_loadPluginLibrary opened (same file): no second init
        handle = ctypes.CDLL(str(lib))
        if handle.diffbot_dcmotor_version_header() != mujoco.mj_version():
            raise PluginError(f"{lib}: built for MuJoCo {handle.diffbot_dcmotor_version_header()}, "
                              f"running {mujoco.mj_version()}; rebuild with `pip install -e .`")
        status = handle.diffbot_dcmotor_status()
        if status != 0:
            why = {1: f"the running MuJoCo {mujoco.mj_versionString()} is not the one it was built for",
                   2: "another copy of the library (another path) registered it first"}.get(status, f"status {status}")
            raise PluginError(f"{lib} loaded but did not register the plugin {PLUGIN_NAME}: {why}")
        _LOADED = lib
        return lib


def register() -> None:
    """Entry point of the ``mujoco.plugins`` group: load the library into the MuJoCo being imported.

    MuJoCo calls it at the end of ``import mujoco`` (its ``_load_all_bundled_plugins``),
    so MuJoCo's own tools (``python -m mujoco.viewer --mjcf=...``) know ``diffbot.dcmotor``
    without importing this project. It loads the shared library only (no numpy, scipy
    or analytic model). ``DIFFBOT_DCMOTOR_AUTOLOAD=0`` turns it off; a failure is
    reported by MuJoCo as a RuntimeWarning naming this entry point and the reason (also a value
    of ``DIFFBOT_DCMOTOR_AUTOLOAD`` other than 0 or 1: then nothing is loaded).
    """
    value = os.environ.get(ENV_AUTOLOAD, "1")
    if value.strip() not in ("0", "1"):
        raise PluginError(f"{ENV_AUTOLOAD}={value!r}: allowed 0 (do not load the {PLUGIN_NAME} library on "
                          "`import mujoco`) or 1 (load it, the default); nothing was loaded")
    if value.strip() == "0":
        return
    load()


# --------------------------------------------------------------------------- MjSpec

def _paper() -> Params:
    from analytic import PAPER

    return PAPER


def _num(x: float) -> str:
    # repr round-trips a float exactly through the plugin's strtod
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r} is not finite")
    return repr(x)


def plugin_config(p: Params | None = None, drag: bool = True, site: str = SITE) -> dict[str, str]:
    """The instance's config attributes for ``p`` (default: the paper's; strings that parse back to the exact floats).

    Args:
        p: the parameters; None: the paper's.
        drag: also configure the chassis drag (``site``, ``k_v``, ``k_omega``).
        site: the site the drag acts at.

    Returns:
        {attribute: value text}: R, L, K, R_z, U0 (and site, k_v, k_omega with ``drag``).
    """
    p = _paper() if p is None else p
    cfg = {"R": _num(p.R), "L": _num(p.L), "K": _num(p.K), "R_z": _num(p.R_z), "U0": _num(p.U_0)}
    if drag:
        cfg.update(site=site, k_v=_num(p.k_v), k_omega=_num(p.k_omega))
    return cfg


def apply_to_spec(spec: mujoco.MjSpec, p: Params | None = None, actuators: tuple[str, str] = ACTUATORS,
                  site: str = SITE, drag: bool = True, instance: str = INSTANCE) -> mujoco.MjSpec:
    """Turn the robot's two motor actuators of ``spec`` into ONE ``diffbot.dcmotor`` instance (in place).

    Keeps each actuator's name, joint and gear (= p_G); sets ``actdim = 1``
    (the current), dyntype none, and points it at the instance configured from
    ``p``. ``drag=True`` also makes the instance apply the chassis drag at
    ``site`` (then no Python passive callback is needed). Loads the plugin.

    Args:
        spec: the robot's spec, changed in place.
        p: the parameters; None: the paper's.
        actuators: the names of the left and right motor actuators.
        site: the site the drag acts at.
        drag: let the instance apply the chassis drag.
        instance: the plugin instance's name.

    Returns:
        ``spec``.

    Raises:
        ValueError: the spec has no actuator of one of the names.
        PluginError: the plugin cannot be loaded.
    """
    import mujoco

    p = _paper() if p is None else p
    load()
    spec.activate_plugin(PLUGIN_NAME)
    plg = spec.add_plugin(name=instance, plugin_name=PLUGIN_NAME, active=True)
    plg.config = plugin_config(p, drag, site)
    for name in actuators:
        a = spec.actuator(name)
        if a is None:
            raise ValueError(f"spec has no actuator {name!r}")
        # gain/bias/dynprm are not used by a plugin actuator: left as they are
        a.dyntype = mujoco.mjtDyn.mjDYN_NONE
        a.actdim = 1
        a.actlimited = 0
        a.actearly = 0
        a.plugin = plg
        a.plugin.active = True
    return spec


_ACTUATOR_BLOCK = re.compile(r"<actuator>.*?</actuator>", re.S)
_INCLUDE = '<include file="diffbot.xml"/>'


def plugin_xml_text(p: Params | None = None) -> str:
    """The text of ``diffbot_plugin.xml``: scene.xml with diffbot.xml inlined, its motors on the plugin.

    A text transformation (not ``MjSpec.to_xml``, which rounds numbers to 6
    digits and drops the comments): the robot and scene stay exactly the other
    files', only the ``<actuator>`` block is replaced and an ``<extension>``
    block declares the instance configured from ``p``.

    Args:
        p: the parameters of the instance; None: the paper's.

    Returns:
        The XML text, with its generated-file header.

    Raises:
        ValueError: scene.xml does not include the robot exactly once, or diffbot.xml has not exactly one
            ``<actuator>`` block.
    """
    scene = (MJCF_DIR / "scene.xml").read_text()
    robot = (MJCF_DIR / "diffbot.xml").read_text()
    if scene.count(_INCLUDE) != 1:
        raise ValueError(f"scene.xml: expected one {_INCLUDE}")
    body = robot[robot.index(">", robot.index("<mujoco")) + 1:robot.rindex("</mujoco>")]
    if len(_ACTUATOR_BLOCK.findall(body)) != 1:
        raise ValueError("diffbot.xml: expected one <actuator> block")
    cfg = "\n".join(f'        <config key="{k}" value="{v}"/>' for k, v in plugin_config(p).items())
    acts = ("<actuator>\n"
            "    <!-- ONE diffbot.dcmotor instance drives both motors (shared supply resistance R_z):\n"
            "         act = current [A], ctrl = duty u in [-1, 1] (motor voltage u U0), force = K i,\n"
            "         gear = p_G (class motor). dyntype none + actdim 1: the plugin owns the current. -->\n"
            + "".join(f'    <plugin name="{a}" class="motor" joint="{j}" instance="{INSTANCE}" dyntype="none" '
                      f'actdim="1"/>\n' for a, j in zip(ACTUATORS, ("left_wheel_joint", "right_wheel_joint")))
            + "  </actuator>")
    body = _ACTUATOR_BLOCK.sub(lambda _: acts, body)
    ext = (f'<extension>\n    <plugin plugin="{PLUGIN_NAME}">\n      <instance name="{INSTANCE}">\n'
           f"{cfg}\n      </instance>\n    </plugin>\n  </extension>\n")
    header = (
        "<!--\n"
        "  GENERATED by `python -m diffbot_mj.native` (diffbot_mj.native.write_plugin_xml) from\n"
        "  scene.xml + diffbot.xml and analytic.PAPER: do not edit, regenerate (a test checks it).\n\n"
        "  The diffbot robot on its floor (the PAPER preset, dt and integrator of scene.xml), both\n"
        "  motors and the chassis drag computed by ONE instance of the native MuJoCo plugin\n"
        "  diffbot.dcmotor (native/diffbot_dcmotor.c), no Python callback:\n"
        "    L di_x/dt = u_x U0 - K w_x - R i_x - R_z (i_L + i_P),  actuator force K i_x,\n"
        "    x in {left_motor, right_motor}; act = current i_x [A], ctrl = duty u_x in [-1, 1]\n"
        "    (the motor gets u_x U0 volts), gear = p_G, w_x = p_G * wheel speed;\n"
        "    drag -k_v v_B at site B along the heading and -k_omega w_B about the vertical.\n\n"
        "  MuJoCo knows the plugin once its library is loaded; with diffbot-mj installed,\n"
        "  `import mujoco` loads it (the mujoco.plugins entry point, diffbot_mj.native.register).\n"
        "  Interactive viewer, the motors working (set the two duties in its Control panel):\n"
        "    .venv/bin/python -m mujoco.viewer --mjcf=mjcf/diffbot/diffbot_plugin.xml\n"
        "-->\n")
    scene_body = scene.replace(_INCLUDE, ext + "\n  <!-- ===== inlined from diffbot.xml ===== -->" + body.rstrip()
                               + "\n  <!-- ===== end of diffbot.xml ===== -->")
    return header + scene_body


def write_plugin_xml(path: str | Path = PLUGIN_XML, p: Params | None = None) -> Path:
    """(Re)generate ``mjcf/diffbot/diffbot_plugin.xml`` (see :func:`plugin_xml_text`).

    Args:
        path: the file written.
        p: the parameters of the instance; None: the paper's.

    Returns:
        ``path`` as a Path.
    """
    path = Path(path)
    path.write_text(plugin_xml_text(p))
    return path


if __name__ == "__main__":
    print(write_plugin_xml())
