"""report.md -> report.html: anchors, figures with captions, file modes (the browser test: test_run_all.py)."""

import os
import stat

import pytest

from diffbot_mj.outdir import write_atomic
from diffbot_mj.report import markdown_to_html, slug


def test_headings_get_the_anchors_the_links_use():
    html = markdown_to_html("Contents: [Open in Foxglove](#open-in-foxglove)\n\n## Open in Foxglove\n\n"
                            "### fig9 (Fig. 9 (Table IV inputs)) — pass\n")
    assert "<h2 id='open-in-foxglove'>" in html and "href='#open-in-foxglove'" in html
    assert slug("fig9 (Fig. 9 (Table IV inputs)) — pass") == "fig9-fig-9-table-iv-inputs--pass"


def test_an_image_with_an_italic_line_becomes_a_captioned_figure():
    html = markdown_to_html("![fig9_dynamics](fig9/fig9_dynamics.png)\n\n*fig9: currents. Vector version: "
                            "[fig9_dynamics.svg](fig9/fig9_dynamics.svg).*\n")
    assert ("<figure><img alt='fig9_dynamics' src='fig9/fig9_dynamics.png'><figcaption>fig9: currents. Vector "
            "version: <a href='fig9/fig9_dynamics.svg'>fig9_dynamics.svg</a>.</figcaption></figure>") in html
    assert "<em>" not in markdown_to_html("**bold** text\n") and "<b>bold</b>" in markdown_to_html("**bold**\n")


def test_write_atomic_gives_a_readable_file_and_leaves_nothing_on_failure(tmp_path):
    p = write_atomic(tmp_path / "report.md", "x\n")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    with pytest.raises(TypeError):
        write_atomic(tmp_path / "bad.md", None)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["report.md"]
