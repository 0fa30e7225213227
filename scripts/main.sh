#!/usr/bin/env bash
# Set up, then run the main job: every experiment of the paper on the default parameters.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/diffbot run-all --out "${1:-runs/default}"
