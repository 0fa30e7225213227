"""Open the plugin-driven robot in MuJoCo's own interactive viewer.

    .venv/bin/python -m diffbot_mj.view                 # mjcf/diffbot/diffbot_plugin.xml
    .venv/bin/python -m diffbot_mj.view --mjcf FILE     # any MJCF that uses diffbot.dcmotor
    .venv/bin/python -m diffbot_mj.view --check         # no window: load, step 1 s, print

``python -m mujoco.viewer --mjcf=...`` alone cannot open these files: MuJoCo
knows the plugin only after its library is loaded into the process, which is
what this wrapper does first (:func:`diffbot_mj._plugin.load`), then it hands
over to ``mujoco.viewer.launch_from_path`` (drag the robot, set the two motor
controls = duties in [-1, 1] in the viewer's Control panel).
"""

from __future__ import annotations

import argparse
import os
import sys

from . import _plugin


def check(path: str, seconds: float = 1.0, duty: tuple[float, float] = (0.0, 1.0)) -> dict:
    """Load ``path`` with the plugin and step it ``seconds`` (headless); a summary dict."""
    import mujoco

    _plugin.load()
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    d.ctrl[:2] = duty
    n = int(round(seconds / m.opt.timestep))
    for _ in range(n):
        mujoco.mj_step(m, d)
    return {"file": path, "nplugin": int(m.nplugin), "steps": n, "time": float(d.time),
            "act": [float(a) for a in d.act], "qpos": [float(q) for q in d.qpos[:3]]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m diffbot_mj.view", description=__doc__.split("\n\n")[0])
    ap.add_argument("--mjcf", default=str(_plugin.PLUGIN_XML), help="MJCF file (default: %(default)s)")
    ap.add_argument("--check", action="store_true", help="no window: load the file, step 1 s, print a summary")
    args = ap.parse_args(argv)
    path = os.path.expanduser(args.mjcf)
    try:
        lib = _plugin.load()
    except _plugin.PluginError as e:
        print(f"diffbot_mj.view: {e}", file=sys.stderr)
        return 2
    if args.check:
        s = check(path)
        print(f"ok: {s['file']} with {lib.name}: {s['nplugin']} plugin instance(s), {s['steps']} steps, "
              f"t = {s['time']:g} s, currents {s['act']}, B at {s['qpos'][:2]}")
        return 0
    import mujoco.viewer

    mujoco.viewer.launch_from_path(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
