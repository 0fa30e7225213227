"""``python -m diffbot_mj.mcaplog``: check or recover a log, or (re)generate the layout.

    python -m diffbot_mj.mcaplog check runs/fig10/run.mcap
    python -m diffbot_mj.mcaplog recover cut.mcap fixed.mcap
    python -m diffbot_mj.mcaplog layout foxglove/diffbot-layout.json
    python -m diffbot_mj.mcaplog layout --closed-loop foxglove/diffbot-closed-loop-layout.json

Runs to log come from ``diffbot simulate`` / ``diffbot compare`` (this package does not
import the simulator). Exit codes: 0 ok; 1 a check failed or recover lost chunks; 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UsageError
from ._layout import write_closed_loop_layout, write_layout
from ._reader import CheckError, check_file
from ._recover import recover


def main(argv=None) -> int:
    """``python -m diffbot_mj.mcaplog``: check, recover or write a layout (see the module doc).

    Args:
        argv: the arguments after the program name; None: ``sys.argv[1:]``.

    Returns:
        The exit status: 0 ok; 1 a check failed or recover lost chunks; 2 bad input.
    """
    ap = argparse.ArgumentParser(prog="python -m diffbot_mj.mcaplog", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check")
    c.add_argument("path")
    r = sub.add_parser("recover")
    r.add_argument("src")
    r.add_argument("dst")
    lay = sub.add_parser("layout")
    lay.add_argument("out")
    lay.add_argument("--closed-loop", action="store_true", help="the closed-loop runs' layout")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "check":
            print(json.dumps(check_file(a.path), indent=1, allow_nan=False))
        elif a.cmd == "recover":
            rep = recover(a.src, a.dst)
            print(rep)
            return 1 if rep.chunks_lost else 0
        elif a.cmd == "layout":
            print(write_closed_loop_layout(a.out) if a.closed_loop else write_layout(a.out))
    except UsageError as e:
        print(f"mcaplog {a.cmd}: error: {e}", file=sys.stderr)
        return 2
    except (CheckError, OSError, ValueError) as e:
        print(f"mcaplog {a.cmd}: check failed: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
