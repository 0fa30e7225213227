"""examples/quickstart.ipynb runs top to bottom (nbclient, a real kernel) and shows what it says it shows.

Cost: about 15 s (a kernel start, fig9 on MuJoCo and both analytic models, a 90-frame 480x272 video).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"

pytestmark = pytest.mark.slow


def test_the_quickstart_notebook_runs_and_shows_table_plot_and_video(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat", reason="the test extra installs nbformat")
    from nbclient import NotebookClient

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "committed without outputs"
    shutil.copy(NOTEBOOK, tmp_path / NOTEBOOK.name)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outs if o.output_type == "stream")
    assert "motors" in text and "verdict: OK" in text and "90 frames" in text, text[-2000:]
    assert any("image/png" in o.get("data", {}) for o in outs), "the error plot"
    html = [o["data"]["text/html"] for o in outs if "text/html" in o.get("data", {})]
    assert html and "<video" in html[-1] and "base64" in html[-1], "the video, inline"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["quickstart.ipynb", "quickstart.mp4"]
