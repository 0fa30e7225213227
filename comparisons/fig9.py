"""fig9 — Fig. 9 (10 V on the right motor only, Table IV inputs): MuJoCo against the paper's and the rigid-body model.

    python comparisons/fig9.py --out DIR [--fast] [--set name=value]

Writes DIR/fig9/: trajectories (MuJoCo, rigid, paper), metrics.json, the redrawn
figure with an error panel (PNG, SVG), an OSMesa top-down frame and chase GIF,
and run.mcap. The same code as `diffbot run-all`.
"""

import sys

from diffbot_mj.cli import run_one

if __name__ == "__main__":
    sys.exit(run_one("fig9"))
