"""Debian's chromium driven by playwright (headless): one way to open a page the project wrote and read what a
person's browser shows, for the report tests (tests/test_run_all.py, tests/test_identify_report.py)."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

__all__ = ["CHROMIUM", "IMAGES_JS", "COLUMNS_JS", "WIDTHS_JS", "open_page"]

CHROMIUM = Path("/usr/bin/chromium")
#: [src, loaded, natural width] of every image
IMAGES_JS = "Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])"
#: per table, the number of cells of each row (a '|' inside a cell must not make an extra column)
COLUMNS_JS = "Array.from(document.querySelectorAll('table')).map(t => Array.from(t.rows).map(r => r.cells.length))"
#: [the page's scroll width, the viewport's width]: equal when nothing widens the page
WIDTHS_JS = "[document.documentElement.scrollWidth, document.documentElement.clientWidth]"


@contextmanager
def open_page(html: Path):
    """Yield ``(page, errors, failed)`` for the loaded ``html``: console and page errors, and the URLs of
    requests that failed, collected while the page is open (read them after the block)."""
    try:
        from playwright import sync_api
    except ImportError:
        from conftest import missing

        missing("playwright is not installed (it is in the test extras)")
    assert CHROMIUM.exists(), "chromium missing: scripts/setup.sh installs it"
    errors, failed = [], []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"])
        try:
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))
            page.goto(Path(html).as_uri(), wait_until="load")
            yield page, errors, failed
        finally:
            browser.close()
