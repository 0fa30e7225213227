"""report.md and report.html of a run-all: agreement per scenario and signal, the
steady states beside the paper's printed tables, images, logs, versions, parameters (the paper's tables
reproduced on their own, docs/reproduction.md: :mod:`diffbot_mj.report._reproduction`)."""

from __future__ import annotations

import html
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from markdown_it import MarkdownIt

from analytic.reproduction import KEYS, PRINTED, UNITS

from ..provenance import git_commit, versions as _versions


__all__ = ["ScenarioResult", "SteadyResult",
           "versions", "CAPTIONS", "FOXGLOVE_DOC", "LAYOUT_NAME", "slug", "render_markdown", "md_cell",
           "CONTENTS", "with_contents",
           "markdown_to_html"]


@dataclass
class ScenarioResult:
    """One scenario's part of the run-all report: its verdict, agreement table, findings and files.

    Attributes:
        name: the scenario (fig8, fig9, fig10).
        figure: the paper's figure it redraws.
        ok: every check passed.
        failures: the failed checks, named (the first is shown in the summary).
        agreement: the agreement table's rows: ``signal``, ``model``, ``max_abs`` (the signal's unit),
            ``max_rel`` (of the peak), ``tol`` (None: none), ``passed``.
        findings: lines listed under the scenario.
        images: its images (``.png`` shown, an ``.svg`` of the same stem linked beside it).
        files: its further files (CSV, ``.mcap``, ``.mp4``), linked relative to the report's folder.
        status: the experiment's status: ``ok`` or why its run cannot be trusted (``checks.CAUSES``).
        status_reason: the reason beside a status that is not ``ok``.
    """
    name: str
    figure: str
    ok: bool
    failures: list[str]
    agreement: list[dict]            # rows: signal, model, max_abs, max_rel, tol, passed
    findings: list[str] = field(default_factory=list)
    images: list[Path] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    status: str = "ok"               # the experiment's status: ok or why its run cannot be trusted (checks.CAUSES)
    status_reason: str = ""


@dataclass
class SteadyResult:
    """One steady-state case's part of the run-all report: the printed table against the computed values.

    Attributes:
        case: the case (A-D).
        table: the paper's table (Tables III-VI).
        values: ``{model: {key: value}}`` (paper, rigid, mujoco), each key's unit that of ``UNITS[key]``.
        ok: every check passed.
        failures: the failed checks, named.
        files: its files, linked relative to the report's folder.
        status: the experiment's status: ``ok`` or why its run cannot be trusted (``checks.CAUSES``).
        status_reason: the reason beside a status that is not ``ok``.
    """
    case: str
    table: str
    values: dict[str, dict[str, float]]   # model -> key -> value (paper, rigid, mujoco)
    ok: bool
    failures: list[str]
    files: list[Path] = field(default_factory=list)
    status: str = "ok"
    status_reason: str = ""


def _status_line(r) -> str:
    """The run's status (the experiment's trust checks, :func:`diffbot_mj.checks.status_of`) as a report line."""
    if r.status == "ok":
        return "The run: **ok** (no MuJoCo warning, no divergence, no jump in B's path, the contacts carry the robot).\n"
    return f"The run: **{r.status}**: {md_cell(r.status_reason)}\n"


def versions() -> dict[str, str]:
    """The versions the report names and the git commit (:mod:`diffbot_mj.provenance`).

    Returns:
        Name -> version ("not installed" where missing), and "git commit" ("unknown" where not known).
    """
    v = _versions(("diffbot-mj", "mujoco", "numpy", "scipy", "matplotlib"), missing="not installed")
    sha = git_commit()
    v["git commit"] = "unknown" if sha is None else (sha.replace("-dirty", " (uncommitted changes)"))
    return v


def _g(x: float | None) -> str:
    """4 significant digits; a value that does not exist (None, nan) as a dash, never ``nan``."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:.4g}"


#: what each image of a scenario shows (by the suffix of its name)
CAPTIONS = {
    "_dynamics": "currents i_L, i_P, motor speeds omega_L, omega_P, v_B and omega_B over time: MuJoCo, the "
                 "rigid-body model and the paper's model, and MuJoCo's error against each",
    "_trajectory": "paths of the wheel contacts L, P, the caster K and the centre of gravity T in the plane",
    "_topdown": "orthographic MuJoCo render from above, with a scale bar and a legend: the robot at the end (solid) "
                "and the start (faint), the analytic models as outlines at their end poses (never over the robot), "
                "and the wheel, caster and CoG traces of MuJoCo under the analytic models' narrower ones",
    "_chase": "the last frame of the run's video (960x544, 30 fps, H.264, linked under Files): a camera following "
              "the MuJoCo robot (solid blue), the analytic models as outlined ghosts around it, anti-aliased trails "
              "of both wheels and the caster (the models' dashed), an overview of the whole path, each model's "
              "distance from the robot, a clock and a legend",
}

#: where a run's MCAP log and the Foxglove layout are described
FOXGLOVE_DOC = "docs/foxglove.md"
LAYOUT_NAME = "diffbot-layout.json"


def _caption(img: Path) -> str:
    for suffix, text in CAPTIONS.items():
        if img.stem.endswith(suffix):
            return text
    return img.stem


def _link(path: Path, out: Path) -> str:
    return f"[{Path(path).name}]({os.path.relpath(path, out)})"


def slug(title: str) -> str:
    """The anchor of a heading (GitHub's rule: lower case, punctuation dropped, spaces to '-').

    Args:
        title: the heading's text.

    Returns:
        The anchor, without ``#``.
    """
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")




def _verdict(ok: bool) -> str:
    return "pass" if ok else "**FAIL**"


def render_markdown(out: Path, scenarios: list[ScenarioResult], steady: list[SteadyResult], params: dict,
                    timings: dict[str, float], fast: bool, summary_extra: list[str] = ()) -> str:
    """report.md of a run-all in ``out``: every link relative to ``out``, so the folder is the report.

    It opens with the verdicts (each experiment, pass or fail and why), then the details. The contents line is
    :data:`CONTENTS` until :func:`with_contents` fills it (after every section is appended).

    Args:
        out: the report's folder (links are relative to it; which optional files are linked depends on what
            exists there).
        scenarios: the scenarios' results.
        steady: the steady-state cases' results.
        params: the parameters as JSON-ready data, printed at the end.
        timings: ``{phase: wall time [s]}`` of the run, in the order shown.
        fast: the run was shortened (fast mode), said in the verdict and the steady states' section.
        summary_extra: more lines of the verdicts' list, e.g. where the paper's model holds.

    Returns:
        The Markdown.
    """
    L: list[str] = []
    w = L.append
    ok = all(s.ok for s in scenarios) and all(s.ok for s in steady)
    w("# diffbot-mj run-all report\n")
    w(f"**Overall: {'PASS' if ok else 'FAIL'}**" + (" (fast mode: shortened runs)" if fast else "") + "\n")
    w("## Summary\n")
    for st in steady:
        w(f"- Case {st.case} ({st.table}), steady state against both models: {_verdict(st.ok)}"
          + ("" if st.status == "ok" else f" (the run {st.status})")
          + (f": {st.failures[0]}" if st.failures else " (the rigid model within its tolerance)"))
    for sc in scenarios:
        w(f"- {sc.name} ({sc.figure}), MuJoCo against the rigid-body model over the run: {_verdict(sc.ok)}"
          + ("" if sc.status == "ok" else f" (the run {sc.status})")
          + (f": {sc.failures[0]}" + (f" (and {len(sc.failures) - 1} more)" if len(sc.failures) > 1 else "")
             if sc.failures else " (every signal within its tolerance)"))
    for line in summary_extra:
        w(f"- {line}")
    w("")
    w(CONTENTS + "\n")
    w("MuJoCo, given the robot's parts, against the paper's model and the rigid-body model "
      "(the paper's plus the centre-of-gravity terms it drops). Tolerances and the error budgets behind them: "
      "the project README, section *Agreement*.\n")
    w("This folder is the report: every image, log and file below is linked relative to it, so keep "
      "report.html with its subfolders when copying it. Also here: "
      + ", ".join(f"[{n}]({n})" for n in ("report.md", "summary.json", "paper-reproduction.md", LAYOUT_NAME)
                  if (out / n).exists() or n in ("report.md", "summary.json")) + ".\n")
    w("## Steady states\n")
    w("Tables III-VI: each case run from rest until its slowest mode decayed to 1e-6"
      + (" (fast mode: 8 s, not settled)" if fast else "") + ", the final sample against both models' "
      "steady states.\n")
    w("Why the *printed* column differs from the computed ones, by 10 to 100 times in places: the paper "
      "prints speeds, torques and v_B divided by 10 and omega_B by 10/(2π), and three values are "
      "transcription errors; the computed columns are the paper's own equations (row 6 of eq. 15 with the "
      "r_G k_omega it needs, errata E2). The derivation and each factor: paper-reproduction.md.\n")
    for s in steady:
        w(f"### {s.table}: case {s.case} — {'pass' if s.ok else 'FAIL'}\n")
        w(_status_line(s))
        models = list(s.values)
        w("| signal | unit | printed | " + " | ".join(models) + " |")
        w("|---|---|---|" + "---|" * len(models))
        for k in KEYS:
            w(f"| {k} | {UNITS[k]} | {PRINTED[s.case][k]} | " + " | ".join(_g(s.values[m][k]) for m in models) + " |")
        for f in s.failures:
            w(f"- FAIL: {f}")
        if s.files:
            w("\nFiles: " + ", ".join(_link(f, out) for f in s.files))
        w("")
    w("## Scenarios\n")
    if scenarios and not any(Path(f).name == "trajectory_rigid.csv" for s in scenarios for f in s.files):
        w("Each scenario's `trajectory.csv` is the MuJoCo run. The analytic models on the same time grid are "
          "in its `run.mcap` (topics `/rigid/state`, `/paper/state`, float32: 7 digits); as 14-digit CSV files beside "
          "it: `diffbot run-all --reference-csv` (`trajectory_rigid.csv`, `trajectory_paper.csv`), or one "
          "model alone: `diffbot simulate --scenario NAME --model rigid --out DIR`.\n")
    for s in scenarios:
        w(f"### {s.name} ({s.figure}) — {'pass' if s.ok else 'FAIL'}\n")
        w(_status_line(s))
        if s.agreement:
            w("| signal | against | max abs error | max rel error (of peak) | tolerance | |")
            w("|---|---|---|---|---|---|")
            for r in s.agreement:
                tol = r.get("tol")
                gone = "final distance" in r["signal"] and not math.isfinite(r["max_abs"])
                w(f"| {md_cell(r['signal'])} | {r['model']} | {'not reached (no contact)' if gone else _g(r['max_abs'])} | "
                  f"{_g(r['max_rel'])} | {_g(tol) if tol is not None else '—'} | {'✓' if r.get('passed', True) else '✗'} |")
            w("")
        for f in s.findings:
            w(f"- {f}")
        for f in s.failures:
            w(f"- **FAIL**: {f}")
        for video in (f for f in s.files if Path(f).suffix == ".mp4"):
            poster = next((i for i in s.images if i.suffix == ".png" and i.stem.endswith("_chase")), None)
            rel = html.escape(os.path.relpath(video, out), quote=True)
            w("\n<video controls preload='auto' width='960' height='544'"
              + (f" poster='{html.escape(os.path.relpath(poster, out), quote=True)}'" if poster else "")
              + f"><source src='{rel}' type='video/mp4'><a href='{rel}'>{Path(video).name}</a></video>\n")
        vectors = {img.stem: img for img in s.images if img.suffix == ".svg"}
        for img in s.images:
            if img.suffix not in (".png", ".gif"):
                continue
            cap = f"{s.name}: {_caption(img)}."
            if img.stem in vectors:
                cap += f" Vector version: {_link(vectors[img.stem], out)}."
            w(f"\n![{img.stem}]({os.path.relpath(img, out)})\n")
            w(f"*{cap}*")
        if s.files:
            w("\nFiles: " + ", ".join(_link(f, out) for f in s.files))
        w("")
    w("## Open in Foxglove\n")
    w("Each scenario's log is one MCAP file: the three robots (mujoco, rigid, paper) as plots and in 3D, "
      "their differences, MuJoCo's contact diagnostics, the parameters and the compiled MJCF.\n")
    w("1. Open Foxglove (desktop or web app) and choose *Open local file*: one of the logs below.")
    lay = out / LAYOUT_NAME
    if lay.exists():
        w(f"2. Layouts, *Import from file*: [{LAYOUT_NAME}]({LAYOUT_NAME}) (a copy of the installed layout).")
    else:
        w("2. Layouts, *Import from file*: the installed layout (`diffbot_mj/foxglove/diffbot-layout.json`).")
    w(f"3. What each panel shows: {FOXGLOVE_DOC} in the repository.\n")
    logs = [f for s in scenarios for f in s.files if Path(f).suffix == ".mcap"]
    if logs:
        w("Logs: " + ", ".join(f"[{os.path.relpath(f, out)}]({os.path.relpath(f, out)})" for f in logs) + "\n")
    w("## Time\n")
    w("| phase | seconds |")
    w("|---|---|")
    for k, v in timings.items():
        w(f"| {k} | {v:.1f} |")
    w("")
    w("## Versions\n")
    for k, v in versions().items():
        w(f"- {k}: {v}")
    w("\n## Parameters\n")
    w("SI units, the base set (each experiment sets its own l_L, l_P):\n")
    w("```json\n" + json.dumps(params, indent=1, allow_nan=False) + "\n```\n")
    return "\n".join(L) + "\n"


#: an image alone in its paragraph, then an italic paragraph: a figure with that caption
_FIGURE = re.compile(r"<p>(<img [^>]*>)</p>\s*<p><em>(.*?)</em></p>", re.S)
#: what a table is wrapped in, so that a wide one scrolls instead of widening the page
_TABLE_OPEN, _TABLE_CLOSE = "<div class='scroll'><table>", "</table></div>"

_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}"
        "div.scroll{overflow-x:auto;max-width:100%}table{border-collapse:collapse;margin:.5em 0}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%;vertical-align:top}"
        "img,video{max-width:100%;height:auto}pre{background:#f4f4f4;padding:.5em;overflow:auto}"
        "code{overflow-wrap:anywhere}p,li{overflow-wrap:anywhere}"
        "figure{margin:1em 0}figcaption{font-size:90%;color:#333}.pass{color:#0a6b2d}.fail{color:#b00020}")


def md_cell(text) -> str:
    """``text`` for a Markdown table cell: a ``|`` in it would start a new column.

    Args:
        text: the cell's content (any object, as ``str``).

    Returns:
        The text with every ``|`` escaped.
    """
    return str(text).replace("|", "\\|")


def markdown_to_html(md: str, title: str = "diffbot-mj report") -> str:
    """The report's HTML: CommonMark with GitHub's tables (markdown-it-py), raw HTML kept (the videos).

    Headings get GitHub's anchors (:func:`slug`), so ``#section`` links work in both; an image alone
    in its paragraph followed by an ``*italic*`` paragraph becomes a figure with that caption; tables
    scroll sideways on a narrow screen instead of widening the page.

    Args:
        md: the Markdown.
        title: the page's ``<title>``.

    Returns:
        A whole HTML document (styles inline, no favicon request).
    """

    mdi = MarkdownIt("commonmark", {"html": True}).enable("table")

    def heading_open(renderer, tokens, idx, options, env):
        tokens[idx].attrSet("id", slug(tokens[idx + 1].content))
        return renderer.renderToken(tokens, idx, options, env)

    mdi.add_render_rule("heading_open", heading_open)
    body = mdi.render(md)
    body = _FIGURE.sub(lambda m: f"<figure>{m.group(1)}<figcaption>{m.group(2)}</figcaption></figure>", body)
    body = body.replace("<table>", _TABLE_OPEN).replace("</table>", _TABLE_CLOSE)
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(title)}</title>"
            # no favicon request: a report opened from disk has none
            "<link rel='icon' href='data:,'>"
            f"<style>{_CSS}</style></head><body>\n{body}</body></html>\n")


#: where the report's contents go (:func:`with_contents`)
CONTENTS = "<!-- contents -->"


def with_contents(md: str) -> str:
    """``md`` with :data:`CONTENTS` replaced by links to every second-level section, in order.

    Args:
        md: the Markdown holding :data:`CONTENTS` once.

    Returns:
        The Markdown with its contents line.
    """
    heads = [ln[3:].strip() for ln in md.splitlines() if ln.startswith("## ")]
    return md.replace(CONTENTS, "Contents: " + " · ".join(f"[{t}](#{slug(t)})" for t in heads), 1)
