"""report.md -> report.html: anchors, figures with captions, file modes (the browser test: test_run_all.py)."""

import os
import stat
from pathlib import Path

import pytest

from diffbot_mj.outdir import write_atomic
from diffbot_mj.report._document import CONTENTS, md_cell, slug
from diffbot_mj.report import ScenarioResult, markdown_to_html, render_markdown, with_contents


def test_headings_get_the_anchors_the_links_use():
    html = markdown_to_html("Contents: [Open in Foxglove](#open-in-foxglove)\n\n## Open in Foxglove\n\n"
                            "### fig9 (Fig. 9 (Table IV inputs)) — pass\n")
    assert '<h2 id="open-in-foxglove">' in html and 'href="#open-in-foxglove"' in html
    assert slug("fig9 (Fig. 9 (Table IV inputs)) — pass") == "fig9-fig-9-table-iv-inputs--pass"
    assert f'<h3 id="{slug("fig9 (Fig. 9 (Table IV inputs)) — pass")}">' in html


def test_an_image_with_an_italic_line_becomes_a_captioned_figure():
    html = markdown_to_html("![fig9_dynamics](fig9/fig9_dynamics.png)\n\n*fig9: currents. Vector version: "
                            "[fig9_dynamics.svg](fig9/fig9_dynamics.svg).*\n")
    assert ('<figure><img src="fig9/fig9_dynamics.png" alt="fig9_dynamics" /><figcaption>fig9: currents. Vector '
            'version: <a href="fig9/fig9_dynamics.svg">fig9_dynamics.svg</a>.</figcaption></figure>') in html
    assert "<em>" not in markdown_to_html("**bold** text\n") and "<strong>bold</strong>" in markdown_to_html("**bold**\n")


def test_a_bar_in_a_cell_stays_in_its_cell_and_tables_scroll():
    md = ("| event | note |\n|---|---|\n| slip | " + md_cell("|F| / N >= 0.999 mu") + " |\n")
    html = markdown_to_html(md)
    row = html.split("<tbody>")[1].split("</tr>")[0]
    assert row.count("<td>") == 2 and "|F| / N" in row, row
    assert "<div class='scroll'><table>" in html and "overflow-x:auto" in html
    assert "<meta name='viewport' content='width=device-width, initial-scale=1'>" in html


def test_contents_name_every_section_and_no_cell_says_nan():
    md = with_contents("# t\n\n" + CONTENTS + "\n\n## A b\n\ntext\n\n## Where the paper's model holds\n")
    assert "Contents: [A b](#a-b) · [Where the paper's model holds](#where-the-papers-model-holds)" in md
    nan = float("nan")
    sr = ScenarioResult("fig9", "Fig. 9", True, [], [
        {"signal": "v_B", "model": "rigid", "max_abs": 1.23456e-3, "max_rel": 2e-6, "tol": 2e-5, "passed": True},
        {"signal": "L final distance [m]", "model": "paper", "max_abs": nan, "max_rel": nan, "tol": None}], [], [], [])
    md = render_markdown(Path("/tmp"), [sr], [], {}, {"total": 1.0}, False)
    assert "nan" not in md.lower().replace("nanometre", "")
    assert "| L final distance [m] | paper | not reached (no contact) | — | — | ✓ |" in md
    assert "| v_B | rigid | 0.001235 | 2e-06 | 2e-05 | ✓ |" in md
    assert md.index("## Summary") < md.index("## Steady states") and "- fig9 (Fig. 9), MuJoCo against" in md


def test_the_runs_status_is_shown_with_its_cause():
    """A scenario whose run cannot be trusted shows the experiment's typed status in the summary and its section."""
    ok = ScenarioResult("fig9", "Fig. 9", True, [], [], status="ok")
    bad = ScenarioResult("fig10", "Fig. 10", False, ["no divergence: stopped"], [], status="diverged",
                         status_reason="no divergence: simulation diverged at t = 1.5 s | chassis speed")
    md = render_markdown(Path("/tmp"), [ok, bad], [], {}, {"total": 1.0}, False)
    assert "- fig10 (Fig. 10), MuJoCo against the rigid-body model over the run: **FAIL** (the run diverged)" in md
    assert "The run: **diverged**: no divergence: simulation diverged at t = 1.5 s \\| chassis speed" in md
    assert "The run: **ok**" in md and "fig9 (Fig. 9), MuJoCo against the rigid-body model over the run: pass (" in md


def test_raw_html_video_passes_through():
    html = markdown_to_html("<video controls poster='a.png'><source src='a.mp4' type='video/mp4'></video>\n")
    assert "<video controls poster='a.png'><source src='a.mp4' type='video/mp4'></video>" in html


def test_write_atomic_gives_a_readable_file_and_leaves_nothing_on_failure(tmp_path):
    p = write_atomic(tmp_path / "report.md", "x\n")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    with pytest.raises(TypeError):
        write_atomic(tmp_path / "bad.md", None)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["report.md"]
