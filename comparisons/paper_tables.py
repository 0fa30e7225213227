"""Tables III-VI: printed beside computed, with the reasons they differ.

    python comparisons/paper_tables.py [--out docs/paper-reproduction.md]
"""

import argparse

from diffbot_mj.report import write_reproduction

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/paper-reproduction.md")
    print(f"wrote {write_reproduction(ap.parse_args().out)}")
