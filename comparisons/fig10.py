"""fig10 — Figs. 10 and 11 (3 V / 20 s and 4 V / 40 s pulse trains): MuJoCo against the paper's and the rigid-body model.

    python comparisons/fig10.py --out DIR [--fast] [--set name=value]

Writes DIR/fig10/: trajectories (MuJoCo, rigid, paper), metrics.json, the redrawn
figure with an error panel (PNG, SVG), an OSMesa top-down frame and chase GIF,
and run.mcap. The same code as `diffbot run-all`.
"""

import sys

from diffbot_mj.cli import run_one

if __name__ == "__main__":
    sys.exit(run_one("fig10"))
