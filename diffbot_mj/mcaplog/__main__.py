"""``python -m diffbot_mj.mcaplog``: write a demo log, check, recover, or (re)generate the layout.

    python -m diffbot_mj.mcaplog run fig10 runs/fig10.mcap       # MuJoCo + paper + rigid
    python -m diffbot_mj.mcaplog demo fig10 runs/fig10.mcap      # paper + rigid + a stand-in "mujoco"
    python -m diffbot_mj.mcaplog check runs/fig10.mcap
    python -m diffbot_mj.mcaplog recover cut.mcap fixed.mcap
    python -m diffbot_mj.mcaplog layout foxglove/diffbot-layout.json
"""

from __future__ import annotations

import argparse
import json
import sys

from .demo import write_demo


def main(argv=None) -> int:
    from . import Rates, check_file, recover, write_layout

    ap = argparse.ArgumentParser(prog="python -m diffbot_mj.mcaplog", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    rn = sub.add_parser("run", help="simulate on MuJoCo and with the analytic models, and log all three")
    rn.add_argument("scenario")
    rn.add_argument("out")
    rn.add_argument("--t-end", type=float, default=None, help="stop early [s]")
    rn.add_argument("--plot-hz", type=float, default=Rates.plot_hz, help="numeric channels; 0: every sample")
    d = sub.add_parser("demo", help="the same with a stand-in for MuJoCo (rigid, perturbed)")
    d.add_argument("scenario")
    d.add_argument("out")
    d.add_argument("--plot-hz", type=float, default=Rates.plot_hz, help="numeric channels; 0: every sample")
    c = sub.add_parser("check")
    c.add_argument("path")
    r = sub.add_parser("recover")
    r.add_argument("src")
    r.add_argument("dst")
    lay = sub.add_parser("layout")
    lay.add_argument("out")
    a = ap.parse_args(argv)
    if a.cmd == "run":
        from .demo import mujoco_trajectories
        from .writer import write_run
        trajs, p, xml = mujoco_trajectories(a.scenario, t_end=a.t_end)
        mj = trajs["mujoco"]
        write_run(a.out, trajs, p, {"scenario": a.scenario, "integrator": mj.meta.get("integrator"),
                                    "dt": mj.meta.get("dt"), "motor": mj.meta.get("motor")},
                  mjcf_xml=xml, rates=Rates(plot_hz=a.plot_hz or None))
        print(json.dumps(check_file(a.out), indent=1))
    elif a.cmd == "demo":
        write_demo(a.out, scenario=a.scenario, rates=Rates(plot_hz=a.plot_hz or None), versions=None)
        print(json.dumps(check_file(a.out), indent=1))
    elif a.cmd == "check":
        print(json.dumps(check_file(a.path), indent=1))
    elif a.cmd == "recover":
        print(recover(a.src, a.dst))
    elif a.cmd == "layout":
        print(write_layout(a.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
