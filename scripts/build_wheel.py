"""Build the wheel a package index accepts: ``python scripts/build_wheel.py [--out build/dist]``.

1. ``pip wheel`` builds the project (scikit-build-core compiles the native plugin against the mujoco
   wheel it pins) with no registry: its build dependencies come from ``build/wheelhouse`` (scripts/setup.sh).
2. ``auditwheel repair`` checks the plugin's external symbols and retags the wheel ``manylinux_*`` (the
   oldest policy its glibc symbols allow), grafting nothing: the one library it needs besides glibc is
   MuJoCo's own ``libmujoco.so.<version>``, which the mujoco wheel of exactly that version (the runtime
   pin equals the build pin) provides, and which the plugin finds through its RUNPATH
   ``$ORIGIN/../../mujoco``; it is excluded, never vendored a second time.

Prints the wheel's path. Exit 0 built, 1 a step failed (its output shown), 2 bad input.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: MuJoCo's library: supplied by the mujoco wheel at runtime, never copied into ours
EXCLUDE = "libmujoco.so.*"


def _run(cmd: list, what: str) -> str:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(f"build_wheel: {what} failed (exit {r.returncode}):\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}")
        raise SystemExit(1)
    return r.stdout + r.stderr


def build(out: Path, wheelhouse: Path | None = None, build_dir: Path | None = None) -> Path:
    """Build and repair the wheel into ``out``; return its path."""
    wheelhouse = ROOT / "build" / "wheelhouse" if wheelhouse is None else wheelhouse
    if not (wheelhouse / "requirements.txt").is_file():
        sys.stderr.write(f"build_wheel: no wheelhouse at {wheelhouse}: run scripts/setup.sh first\n")
        raise SystemExit(2)
    auditwheel = shutil.which("auditwheel", path=str(Path(sys.executable).parent)) or shutil.which("auditwheel")
    if auditwheel is None:
        sys.stderr.write("build_wheel: auditwheel is not installed: pip install auditwheel patchelf "
                         "(the test extra has both)\n")
        raise SystemExit(2)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="diffbot-wheel-") as tmp:
        raw = Path(tmp) / "raw"
        _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-index", "--find-links", wheelhouse,
              "-w", raw, "-C", f"build-dir={build_dir or Path(tmp) / 'build'}", ROOT], "pip wheel")
        (wheel,) = raw.glob("diffbot_mj-*.whl")
        for old in out.glob("diffbot_mj-*.whl"):
            old.unlink()
        # patchelf from the same environment as auditwheel
        env = {**os.environ, "PATH": f"{Path(auditwheel).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
        r = subprocess.run([auditwheel, "repair", "--exclude", EXCLUDE, "-w", out, wheel], capture_output=True,
                           text=True, env=env)
        if r.returncode != 0:
            sys.stderr.write(f"build_wheel: auditwheel repair failed (exit {r.returncode}):\n{r.stdout}\n{r.stderr}")
            raise SystemExit(1)
    (repaired,) = out.glob("diffbot_mj-*.whl")
    return repaired


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "build" / "dist"), help="folder of the wheel (default build/dist)")
    ap.add_argument("--wheelhouse", default=None, help="the build dependencies (default build/wheelhouse)")
    ap.add_argument("--build-dir", default=None, help="scikit-build-core's build folder (default: a temporary one)")
    a = ap.parse_args(argv)
    print(build(Path(a.out), Path(a.wheelhouse) if a.wheelhouse else None,
                Path(a.build_dir) if a.build_dir else None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
