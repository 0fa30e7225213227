#!/usr/bin/env bash
# Set up, then run the main job: every experiment of the paper on the default parameters.
# Its own default folder runs/default is replaced on every run (--overwrite); a folder
# given as the argument is refused if it holds earlier results.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ $# -eq 0 ]; then
  exec .venv/bin/diffbot run-all --overwrite --out runs/default
fi
exec .venv/bin/diffbot run-all --out "$1"
