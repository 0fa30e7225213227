"""What ``diffbot compare``, a refused sweep and a sweep's workers import: nothing they do not use.

A compare writes its log, CSV and metrics, and draws nothing: matplotlib (0.4 s at start), scipy.signal and
scipy.stats (0.5 s together) would be paid by every compare for nothing, and by every run of the seeded
fault tests, whose trials are compare processes. Measured on this machine at load 6: a compare of fig9 at
dt 0.01 took 6.2-7.0 s with them and 4.3-4.4 s without. The list of deferred imports is in
docs/architecture.md ("Imports deferred for their cost").
"""

from __future__ import annotations

import os
import subprocess
import sys

NOT_FOR_COMPARE = ("matplotlib", "scipy.signal", "scipy.stats", "PIL", "markdown_it", "imageio_ffmpeg")


def test_compare_imports_neither_matplotlib_nor_scipy_signal_nor_stats(tmp_path):
    code = ("import sys\n"
            "from diffbot_mj.cli import main\n"
            f"rc = main(['compare', '--scenario', 'fig9', '--dt', '0.01', '--out', {str(tmp_path / 'o')!r}])\n"
            "print('RC', rc)\n"
            f"print('IMPORTED', sorted(k for k in sys.modules if k.startswith({NOT_FOR_COMPARE!r})))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ), timeout=300)
    assert "RC 0" in r.stdout, r.stdout + r.stderr
    assert (tmp_path / "o" / "metrics.json").is_file()
    imported = eval(r.stdout.split("IMPORTED ", 1)[1])
    assert imported == [], imported


def test_a_refused_sweep_and_a_sweeps_worker_import_no_matplotlib(tmp_path):
    """A sweep refused before it runs loads neither matplotlib nor the simulator; a Ray worker imports what
    ``sweep._ray_engine.WARM_MODULES`` names (the chunk's module), and nothing of it draws: only the driver, when it
    writes the report, imports ``sweep_figures`` and matplotlib."""
    code = ("import sys\n"
            "from diffbot_mj.cli import main\n"
            f"rc = main(['sweep', '--scenario', 'fig9', '--grid', 'bogus=1', '--out', {str(tmp_path / 'o')!r}])\n"
            "print('RC', rc)\n"
            "print('REFUSED', sorted(k for k in sys.modules if k.startswith(('matplotlib', 'mujoco'))))\n"
            "import importlib\n"
            "from diffbot_mj.sweep._ray_engine import WARM_MODULES\n"
            "for m in WARM_MODULES:\n"
            "    importlib.import_module(m)\n"
            "print('WORKER', sorted(k for k in sys.modules if k.startswith(('matplotlib', 'diffbot_mj.sweep._figures'))))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ), timeout=300)
    assert "RC 2" in r.stdout, r.stdout + r.stderr
    assert not (tmp_path / "o").exists()
    assert eval(r.stdout.split("REFUSED ", 1)[1].splitlines()[0]) == []
    assert eval(r.stdout.split("WORKER ", 1)[1].splitlines()[0]) == []
