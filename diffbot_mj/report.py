"""report.md and report.html of a run-all: agreement per scenario and signal, the
steady states beside the paper's printed tables, images, logs, versions, parameters."""

from __future__ import annotations

import html
import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from analytic._reproduction import KEYS, PRINTED, UNITS


@dataclass
class ScenarioResult:
    name: str
    figure: str
    ok: bool
    failures: list[str]
    agreement: list[dict]            # rows: signal, model, max_abs, max_rel, tol, passed
    findings: list[str] = field(default_factory=list)
    images: list[Path] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


@dataclass
class SteadyResult:
    case: str
    table: str
    values: dict[str, dict[str, float]]   # model -> key -> value (paper, rigid, mujoco)
    ok: bool
    failures: list[str]
    files: list[Path] = field(default_factory=list)


def versions() -> dict[str, str]:
    """The versions the report names (:func:`diffbot_mj.outdir.versions`) and the git commit."""
    from .outdir import git_commit, versions as _versions

    v = _versions(("diffbot-mj", "mujoco", "numpy", "scipy", "matplotlib"), missing="not installed")
    sha = git_commit()
    v["git commit"] = "unknown" if sha is None else (sha.replace("-dirty", " (uncommitted changes)"))
    return v


def _g(x: float) -> str:
    return f"{x:.4g}"


#: what each image of a scenario shows (by the suffix of its name)
CAPTIONS = {
    "_dynamics": "currents i_L, i_P, motor speeds omega_L, omega_P, v_B and omega_B over time: MuJoCo, the "
                 "rigid-body model and the paper's model, and MuJoCo's error against each",
    "_trajectory": "paths of the wheel contacts L, P, the caster K and the centre of gravity T in the plane",
    "_topdown": "orthographic MuJoCo render from above, with a scale bar and a legend: the robot at the end (solid) "
                "and the start (faint), the analytic models as ghosts at their end poses, and the wheel, caster and "
                "CoG traces of MuJoCo beside the rigid-body model's",
    "_chase": "the last frame of the run's video (1280x720, 30 fps, H.264, linked under Files): the MuJoCo robot "
              "solid, the analytic models as ghosts, the trails of both wheels and the caster, a clock and a legend",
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
    """The anchor of a heading (GitHub's rule: lower case, punctuation dropped, spaces to '-')."""
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")


SECTIONS = ("Steady states", "Scenarios", "Open in Foxglove", "Time", "Versions", "Parameters")


def render_markdown(out: Path, scenarios: list[ScenarioResult], steady: list[SteadyResult], params: dict,
                    timings: dict[str, float], fast: bool) -> str:
    """report.md of a run-all in ``out``: every link relative to ``out``, so the folder is the report."""
    L: list[str] = []
    w = L.append
    ok = all(s.ok for s in scenarios) and all(s.ok for s in steady)
    w("# diffbot-mj run-all report\n")
    w(f"**Overall: {'PASS' if ok else 'FAIL'}**" + (" (fast mode: shortened runs)" if fast else "") + "\n")
    w("MuJoCo, given the robot's parts, against the paper's model and the rigid-body model "
      "(the paper's plus the centre-of-gravity terms it drops). Tolerances and the error budgets behind them: "
      "the project README, section *Agreement*.\n")
    w("This folder is the report: every image, log and file below is linked relative to it, so keep "
      "report.html with its subfolders when copying it. Also here: "
      + ", ".join(f"[{n}]({n})" for n in ("report.md", "summary.json", "paper-reproduction.md", LAYOUT_NAME)
                  if (out / n).exists() or n in ("report.md", "summary.json")) + ".\n")
    w("Contents: " + " · ".join(f"[{t}](#{slug(t)})" for t in SECTIONS) + "\n")
    w("## Steady states\n")
    w("Tables III-VI: each case run from rest until its slowest mode decayed to 1e-6"
      + (" (fast mode: 8 s, not settled)" if fast else "") + ", the final sample against both models' "
      "steady states.\n")
    for s in steady:
        w(f"### {s.table}: case {s.case} — {'pass' if s.ok else 'FAIL'}\n")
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
    w("The printed tables are off by the factors explained in docs/paper-reproduction.md (speeds, torques and "
      "v_B x1/10, omega_B x2π/10, plus three transcription errors).\n")
    w("## Scenarios\n")
    if scenarios and not any(Path(f).name == "trajectory_rigid.csv" for s in scenarios for f in s.files):
        w("Each scenario's `trajectory.csv` is the MuJoCo run. The analytic models on the same time grid, at "
          "full precision, are in its `run.mcap` (topics `/rigid/state`, `/paper/state`); as CSV files beside "
          "it: `diffbot run-all --reference-csv` (`trajectory_rigid.csv`, `trajectory_paper.csv`), or one "
          "model alone: `diffbot simulate --scenario NAME --model rigid --out DIR`.\n")
    for s in scenarios:
        w(f"### {s.name} ({s.figure}) — {'pass' if s.ok else 'FAIL'}\n")
        if s.agreement:
            w("| signal | against | max abs error | max rel error (of peak) | tolerance | |")
            w("|---|---|---|---|---|---|")
            for r in s.agreement:
                tol = r.get("tol")
                w(f"| {r['signal']} | {r['model']} | {_g(r['max_abs'])} | {_g(r['max_rel'])} | "
                  f"{_g(tol) if tol is not None else '-'} | {'✓' if r.get('passed', True) else '✗'} |")
            w("")
        for f in s.findings:
            w(f"- {f}")
        for f in s.failures:
            w(f"- **FAIL**: {f}")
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
    w("```json\n" + json.dumps(params, indent=1) + "\n```\n")
    return "\n".join(L) + "\n"


_IMAGE_LINE = re.compile(r"^!\[([^\]]*)\]\(([^)]+)\)$")


def markdown_to_html(md: str, title: str = "diffbot-mj report") -> str:
    """A small, dependency-free converter for the subset of Markdown the report uses.

    Headings get GitHub's anchors (:func:`slug`), so ``#section`` links work in both;
    an image alone on its line followed by an ``*italic*`` line becomes a figure with
    that caption.
    """
    out = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
           # no favicon request: a report opened from disk has none
           "<link rel='icon' href='data:,'>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
           "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 6px;"
           "font-size:90%}img{max-width:100%}pre{background:#f4f4f4;padding:.5em;overflow:auto}"
           "figure{margin:1em 0}figcaption{font-size:90%;color:#333}</style>",
           "</head><body>"]
    lines = md.splitlines()
    i = 0

    def inline(s: str) -> str:
        s = html.escape(s)
        s = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r"<img alt='\1' src='\2'>", s)
        s = re.sub(r"\[([^\]]+)\]\(([^)]+)\)", r"<a href='\2'>\1</a>", s)
        s = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)
        s = re.sub(r"(?<![\w*])\*([^*]+)\*(?![\w*])", r"<em>\1</em>", s)
        s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
        return s

    while i < len(lines):
        ln = lines[i]
        if ln.startswith("```"):
            j = i + 1
            block = []
            while j < len(lines) and not lines[j].startswith("```"):
                block.append(lines[j])
                j += 1
            out.append("<pre>" + html.escape("\n".join(block)) + "</pre>")
            i = j + 1
            continue
        if ln.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip("|").split("|")])
                i += 1
            out.append("<table>")
            for r_i, r in enumerate(rows):
                if r_i == 1 and all(set(c) <= set("-: ") for c in r):
                    continue
                tag = "th" if r_i == 0 else "td"
                out.append("<tr>" + "".join(f"<{tag}>{inline(c)}</{tag}>" for c in r) + "</tr>")
            out.append("</table>")
            continue
        m = _IMAGE_LINE.match(ln.strip())
        if m:
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            cap = lines[j].strip() if j < len(lines) else ""
            if len(cap) > 2 and cap.startswith("*") and cap.endswith("*") and not cap.startswith("**"):
                out.append(f"<figure>{inline(ln.strip())}<figcaption>{inline(cap[1:-1])}</figcaption></figure>")
                i = j + 1
                continue
        if ln.startswith("#"):
            n = len(ln) - len(ln.lstrip("#"))
            text = ln[n:].strip()
            out.append(f"<h{n} id='{html.escape(slug(text))}'>{inline(text)}</h{n}>")
        elif ln.startswith("- "):
            out.append(f"<ul><li>{inline(ln[2:])}</li></ul>")
        elif re.match(r"^\d+\. ", ln):
            out.append(f"<ol start='{ln.split('.')[0]}'><li>{inline(ln.split('. ', 1)[1])}</li></ol>")
        elif ln.strip():
            out.append(f"<p>{inline(ln)}</p>")
        i += 1
    out.append("</body></html>")
    return "\n".join(out)


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to a temporary file beside ``path`` and rename it: never half-written.

    Mode 0644 (0666 less the umask), not mkstemp's 0600: a report is for reading.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
