"""Table VI — steady state D: a MuJoCo run from rest until settled, against (15) and the rigid-body steady state.

    python comparisons/table_vi.py --out DIR [--fast] [--set name=value]

Writes DIR/caseD/metrics.json and trajectory.csv. The same code as `diffbot run-all`.
"""

import sys

from diffbot_mj.cli import run_one

if __name__ == "__main__":
    sys.exit(run_one("D"))
