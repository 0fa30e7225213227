"""``python -m diffbot_mj ...`` is the ``diffbot`` command (same parser, same exit codes)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
