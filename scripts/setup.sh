#!/usr/bin/env bash
# Set up diffbot-mj on a fresh Debian 12 machine (as root) or an existing one:
# system packages (OSMesa for offscreen rendering, Node.js for the MCAP client test),
# a virtual environment at .venv with the project installed (editable) and its test extras.
# Idempotent: a second run only checks.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
python3 -c 'import ensurepip, venv' 2>/dev/null || need_apt+=(python3-venv)
have_lib libOSMesa.so || need_apt+=(libosmesa6)
have_lib libGL.so.1 || need_apt+=(libgl1)
# the native MuJoCo plugin (native/) is compiled by pip install; scikit-build-core
# fetches CMake and Ninja from PyPI when the machine has none, but not a C compiler
command -v cc >/dev/null 2>&1 || need_apt+=(gcc libc6-dev)
command -v node >/dev/null 2>&1 || need_apt+=(nodejs)
command -v npm >/dev/null 2>&1 || need_apt+=(npm)
# the report's browser test (tests/test_report_browser.py) drives Debian's chromium with playwright
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing system packages: ${need_apt[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
  else
    echo "setup: missing system packages ${need_apt[*]} and cannot apt-get install them (not root?)" >&2
    exit 1
  fi
fi

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
# The project depends on mujoco-core alone. A venv made for an older release holds the `mujoco`
# meta-package (mujoco-core + mujoco-studio), which owns mujoco/__init__.py too: upgrading only
# mujoco-core would leave it pinned to the old core, and uninstalling it later would delete that file.
# Remove the stale set first so that mujoco-core is installed whole.
core_pin=$(.venv/bin/python -c 'import tomllib; print(*[r for r in tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"] if r.startswith("mujoco-core==")])')
if .venv/bin/python -m pip show -q mujoco >/dev/null 2>&1 \
   && [ "mujoco-core==$(.venv/bin/python -m pip show mujoco-core 2>/dev/null | sed -n 's/^Version: //p')" != "$core_pin" ]; then
  echo "setup: replacing the mujoco meta-package by $core_pin"
  .venv/bin/python -m pip uninstall -q -y mujoco mujoco-studio mujoco-studio-wasm mujoco-core
fi
.venv/bin/python -m pip install -q -e ".[test]"
# the second simulator (diffbot simulate --model drake); optional: without it those commands exit 2
# and say how to install it. 1.51.1 is the newest release with a wheel for Python 3.11.
drake_req=$(.venv/bin/python -c 'import tomllib; print(*tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["drake"])')
.venv/bin/python -m pip install -q $drake_req || echo "setup: the optional extra diffbot-mj[drake] ($drake_req) is not installed" >&2

if [ -f tests/node/package.json ]; then
  (cd tests/node && if [ -f package-lock.json ]; then npm ci --silent --no-audit --no-fund; else npm install --silent --no-audit --no-fund; fi)
fi
# A wheelhouse of the project's build and runtime dependencies, so that the
# install test (tests/test_install_wheel.py) builds the wheel and installs it
# into a fresh virtual environment with no registry (pip --no-index). Refilled
# only when the requirement list changes.
wheelhouse=build/wheelhouse
reqs=$(.venv/bin/python - <<'PY'
import shutil, tomllib
t = tomllib.load(open("pyproject.toml", "rb"))
reqs = t["build-system"]["requires"] + t["project"]["dependencies"]
# scikit-build-core takes cmake and ninja from PyPI only when the machine has none
reqs += [n for n in ("cmake", "ninja") if shutil.which(n) is None]
print("\n".join(r.split("#")[0].strip() for r in reqs))
PY
)
if [ ! -f "$wheelhouse/requirements.txt" ] || [ "$(cat "$wheelhouse/requirements.txt")" != "$reqs" ]; then
  echo "setup: filling $wheelhouse"
  mkdir -p "$wheelhouse"
  printf '%s\n' "$reqs" > "$wheelhouse/requirements.in"
  .venv/bin/python -m pip download -q --only-binary=:all: -d "$wheelhouse" -r "$wheelhouse/requirements.in"
  printf '%s' "$reqs" > "$wheelhouse/requirements.txt"
fi

# The wheel a package index accepts (manylinux, libmujoco not vendored), in build/dist; rebuilt only
# when a source file is newer than it.
wheel=$(ls build/dist/diffbot_mj-*.whl 2>/dev/null | head -n 1 || true)
if [ -z "$wheel" ] || [ -n "$(find pyproject.toml LICENSE analytic diffbot_mj native mjcf foxglove -newer "$wheel" \
     -type f ! -path '*/__pycache__/*' 2>/dev/null | head -n 1)" ]; then
  echo "setup: building the wheel into build/dist"
  .venv/bin/python scripts/build_wheel.py --out build/dist
fi

test -x .venv/bin/diffbot
echo "setup: ok ($(.venv/bin/python -c 'import mujoco, numpy, scipy; print("mujoco", mujoco.__version__, "numpy", numpy.__version__, "scipy", scipy.__version__)'))"
