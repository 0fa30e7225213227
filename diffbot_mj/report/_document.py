"""report.md and report.html of a run-all: agreement per scenario and signal, the
steady states beside the paper's printed tables, images, logs, versions, parameters."""

from __future__ import annotations

import html
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from markdown_it import MarkdownIt

from analytic import PAPER
from analytic.reproduction import (KEYS, PRINTED, UNITS, case_tables, claims, half_ulp, match_mark,
                                   own_balance_residuals, printed_matches, rounding_budget, scenario_final_states,
                                   single_parameter_search)

from ..outdir import write_atomic
from ..provenance import git_commit, versions as _versions


__all__ = ["ROUNDOFF_ZERO", "reproduction_markdown", "write_reproduction", "ScenarioResult", "SteadyResult",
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


# ---------------------------------------------------------------------------- the paper's tables


#: below this (SI: 1 nA, 1 nrad/s, 1 nm, 1 nN*m) a computed value is the roundoff of an exact zero
#: (case A's omega_B ~1e-16, fig8's x_B ~1e-12 m after 20 s): its digits change with the BLAS code
#: path (threads, CPU), so it is printed as 0. No value the tables print legitimately is below 1e-5.
ROUNDOFF_ZERO = 1e-9


def _fmt6(v: float) -> str:
    return "0" if abs(v) < ROUNDOFF_ZERO else f"{v:.6g}"


def reproduction_markdown(known: dict | None = None) -> str:
    """docs/paper-reproduction.md: the tables and checks of :mod:`analytic.reproduction` in Markdown.

    Args:
        known: analytic runs already made (:func:`analytic.reproduction.scenario_final_states`); None: they are
            run here.

    Returns:
        The Markdown.
    """
    tabs = case_tables()
    L: list[str] = []
    w = L.append
    w("# Paper reproduction: Tables III-VI and the text's claims\n")
    w("Generated by `python comparisons/paper_tables.py` (or `diffbot reproduce`); every number here is "
      "computed by `analytic/reproduction.py` except the printed tables themselves. Parameters: Tables I and II "
      "as printed (`analytic.PAPER`), with each case's l_L, l_P. The errata these findings lead to are in "
      "[errata.md](errata.md).\n")
    w("Reading guide: *computed* is eq. (15) with row 6 corrected to -r_G k_omega (errata E2); "
      "*(15) as printed* uses the printed -k_omega; *rigid* is the steady state of the rigid-body model "
      "(CoG-offset terms kept, l_T = 0.02 m). Speeds are motor side. A ✓ marks a printed value that the "
      "computed value reproduces to the printed digits after the scale noted in the last column.\n")
    scale_note = {"i_L": 1, "i_P": 1, "omega_L": 10, "omega_P": 10, "M_L": 10, "M_P": 10, "v_B": 10,
                  "omega_B": 10 / (2 * math.pi)}
    for name, t in tabs.items():
        c, comp = t["case"], t["computed"]
        w(f"## {c.table}: steady state {name} (u_L = {c.u_L:g}, u_P = {c.u_P:g}, l_L = {c.l_L:g} m, "
          f"l_P = {c.l_P:g} m)\n")
        w("| signal | unit | printed | computed | computed / printed | match after scale | (15) as printed | rigid |")
        w("|---|---|---|---|---|---|---|---|")
        for k in KEYS:
            pr = PRINTED[name][k]
            pv = float(pr)
            ratio = comp[k] / pv if pv != 0 else float("nan")
            sc = scale_note[k]
            if name == "A" and k == "v_B":
                sc = 100
            mark = match_mark(comp[k], pr, sc)
            w(f"| {k} | {UNITS[k]} | {pr} | {_fmt6(comp[k])} | {_fmt6(ratio) if pv else '-'} | "
              f"{mark}" + (f" (÷{sc:.5g})" if pv else "") + f" | {_fmt6(t['as_printed_15'][k])} | {_fmt6(t['rigid'][k])} |")
        w("")

    # --- findings ---------------------------------------------------------
    w("## Findings\n")
    cur_ok = all(printed_matches(tabs[n]["computed"][k], PRINTED[n][k]) for n in tabs for k in ("i_L", "i_P"))
    cur_bad = {n: (tabs[n]["as_printed_15"]["i_L"], tabs[n]["as_printed_15"]["i_P"]) for n in ("B", "C", "D")}
    w("### F1. The tables were computed with r_G k_omega, not the printed k_omega of (13c)/(15) row 6\n")
    w(f"All eight printed currents are reproduced to their last printed digit by (15) with -r_G k_omega: "
      f"**{'yes' if cur_ok else 'no'}**. With the printed -k_omega the currents would be "
      + ", ".join(f"{n}: i_L = {a:.4f}, i_P = {b:.4f}" for n, (a, b) in cur_bad.items())
      + " A — nothing like the tables. (16c) of the paper also carries k_omega r_G^2/(l_L + l_P), which is what "
        "dividing (13c)'s first line by p_G/r gives. So row 6 and the second line of (13c) drop a factor r_G "
        "(errata E2); test: `tests/test_reproduction.py::test_tables_currents_need_rG_komega`.\n")

    w("### F2. Motor speeds, torques and v_B are printed ten times too small\n")
    rows, exc = 0, []
    for n in tabs:
        for k in ("omega_L", "omega_P", "M_L", "M_P", "v_B"):
            rows += 1
            if match_mark(tabs[n]["computed"][k], PRINTED[n][k], 10) == "✗":
                exc.append(f"{n}.{k}")
    w(f"{rows - len(exc)} of {rows} printed motor speeds, torques and v_B equal the computed value / 10 to the "
      f"printed digits (rounded, or truncated as Table III's 6.75 for 6.7565). The exceptions are "
      f"{', '.join(exc)}: see F4-F6. "
      "The printed rows are not self-consistent at the printed scale: with the printed currents and speeds the "
      "motor voltage balance (11a,b) leaves residuals of")
    for n in tabs:
        r1, r10 = own_balance_residuals(n, 1.0), own_balance_residuals(n, 10.0)
        w(f"- {n}: (11a) {r1['11a']:+.3f} V, (11b) {r1['11b']:+.3f} V as printed; "
          f"{r10['11a']:+.4f} V, {r10['11b']:+.4f} V with the speeds x10")
    w("\nof a 10 V supply; with the speeds multiplied by 10 the residuals drop to the rounding of the printed "
      f"digits (at most (R + R_z) x 0.00005 A + R_z x 0.00005 A + K x 10 x 0.00005 rad/s = {rounding_budget('C'):.5f} V), "
      "except Table IV's omega_P (F5), Table VI (F6) and Table III, whose 6.75 is truncated (0.0066 V = K x 10 x 0.0065). "
      "The factor applies to motor speeds, torques and v_B alike, so it is a scaling slip in the tabulation, "
      "not a different parameter: any parameter change that scaled the speeds would also move the currents, "
      "which match.\n")

    w("### F3. omega_B is printed as 2π/10 times the computed value\n")
    rat = [tabs[n]["computed"]["omega_B"] / float(PRINTED[n]["omega_B"]) for n in ("B", "C", "D")]
    w(f"computed/printed = {', '.join(f'{r:.5f}' for r in rat)} for B, C, D; 10/(2π) = {10 / (2 * math.pi):.5f}. "
      "Equivalently, the printed omega_B equals 2π times (14b) evaluated on the printed (÷10) motor speeds: "
      + ", ".join(f"{n}: 2π x {own_balance_residuals(n, 1.0)['omega_B_from_14b']:.5f} = "
                  f"{2 * math.pi * own_balance_residuals(n, 1.0)['omega_B_from_14b']:.4f} (printed {PRINTED[n]['omega_B']})"
                  for n in ("B", "C", "D"))
      + ". A revolutions-to-radians conversion applied to a value already in rad/s. Table IV's printed omega_B "
        "matches the *computed* omega_P, not its own printed 6.7818 (F5): omega_B was tabulated before omega_P was "
        "corrupted. Correct: "
      + ", ".join(f"{n}: {tabs[n]['computed']['omega_B']:.4f} rad/s" for n in ("B", "C", "D")) + ".\n")

    w("### F4. Table III's v_B has one more factor of 10\n")
    rA = own_balance_residuals("A", 1.0)
    w(f"Table III prints v_B = {PRINTED['A']['v_B']} m/s; (14a) on its own printed speeds gives "
      f"{rA['v_B_from_14a']:.6f} m/s (the x10 slip of F2), the computed value is "
      f"{tabs['A']['computed']['v_B']:.6f} m/s = 100 x printed. In Tables IV-VI, v_B printed = (14a) of the "
      "printed speeds; only III has the extra digit shift.\n")

    w("### F5. Three entries of Table IV are not reproducible\n")
    rB = own_balance_residuals("B", 10.0)
    search = single_parameter_search("B")
    w(f"Table IV's omega_P = {PRINTED['B']['omega_P']}, M_L = {PRINTED['B']['M_L']}, M_P = {PRINTED['B']['M_P']} "
      f"against computed/10 = {tabs['B']['computed']['omega_P'] / 10:.4f}, {tabs['B']['computed']['M_L'] / 10:.6f}, "
      f"{tabs['B']['computed']['M_P'] / 10:.6f}. They contradict the table's own currents: (11b) with the printed "
      f"i_L, i_P and 10 x the printed omega_P leaves {rB['11b']:+.3f} V. C and D (the same physics with B moved, "
      "and the mirror) print 6.4721 and ±0.00334, as computed. No single parameter reproduces the printed row: "
      "searching each parameter of (15) over x0.03..x30, the best worst-case mismatch of the four printed "
      "currents and speeds is "
      + ", ".join(f"{n} = {v:.4g} → {e * 100:.1f} %" for n, v, e in search[:3])
      + " (the printed currents alone are matched to 0.02 %). A transcription error; the computed row is "
        "self-consistent (residuals of (11)-(14) at machine precision, `tests/test_reproduction.py`).\n")

    w("### F6. Table VI's motor speeds are Table V's, swapped\n")
    cC, cD = tabs["C"]["computed"], tabs["D"]["computed"]
    w(f"Case D (B at the left wheel, right motor on) is not the mirror image of case C (B at the left wheel, "
      f"left motor on): the drag k_v acts at B, which is under the powered wheel in C and under the idle one in D. "
      f"Computed: C omega_L = {cC['omega_L']:.5f}, omega_P = {cC['omega_P']:.5f}; D omega_L = {cD['omega_L']:.5f}, "
      f"omega_P = {cD['omega_P']:.5f} rad/s. Table VI prints {PRINTED['D']['omega_L']}, {PRINTED['D']['omega_P']} "
      f"(x10 = {10 * float(PRINTED['D']['omega_L']):.3f}, {10 * float(PRINTED['D']['omega_P']):.3f}): Table V's "
      f"{PRINTED['C']['omega_P']}, {PRINTED['C']['omega_L']} swapped, {abs(cD['omega_P'] - 10 * float(PRINTED['D']['omega_P'])) / (20 * half_ulp(PRINTED['D']['omega_P'])):.0f} units of "
      "the last printed digit off D's own value, while Table VI's currents, torques and v_B are D's own. "
      "(11b) on Table VI's row with speeds x10 leaves "
      f"{own_balance_residuals('D', 10.0)['11b']:+.5f} V, more than the {rounding_budget('D'):.5f} V that the "
      "rounding of its printed digits can explain; on Table V's row it is "
      f"{own_balance_residuals('C', 10.0)['11a']:+.5f} V (budget {rounding_budget('C'):.5f} V).\n")

    # --- claims ------------------------------------------------------------
    cl = claims()
    w("## The text's claims, checked\n")
    ev = cl["eigenvalues"]
    w(f"- *Motor dynamics is negligible compared with the chassis*: eigenvalues of (18) for fig9: "
      f"{', '.join(f'{e:.4g}' for e in ev)} 1/s — the electrical modes are {abs(ev[0] / ev[-1]):.0f}x to "
      f"{abs(ev[1] / ev[-2]):.0f}x faster. True.")
    lo, hi = cl["fig9_omega_L_range"]
    tchg = cl["fig9_omega_L_sign_change_t"]
    w(f"- *The unpowered wheel rotates and may change direction (Fig. 9)*: in fig9 omega_L ranges "
      f"{lo:.4g} .. {hi:.4g} rad/s" + (f", changing sign at t = {tchg:.3f} s." if tchg else ", no sign change."))
    w(f"- *Wheel trajectories do not depend on the position of B*: fig9 with B mid-axle vs B at the left wheel "
      f"(same wheels, same start): the wheel traces differ by at most {cl['wheel_trace_gap_B_position'] * 1e3:.3f} mm "
      f"over {cl['wheel_travel_fig9']:.2f} m of travel. Nearly true, but only because the reflected rotor "
      f"inertia p_G^2 J = {PAPER.p_G ** 2 * PAPER.J:.1f} kg m^2 dwarfs the chassis (B carries the drag k_v and "
      "the mass m, so moving B does change the dynamics slightly).")
    w("- *The position of the centre of gravity does not affect the steady state*: true of the paper's model "
      "(l_T enters only J_B), not of rigid-body dynamics, where m l_T omega_B^2 and m l_T v_B omega_B persist "
      "in a steady turn. Case B:")
    w("\n| l_T [m] | v_B paper [m/s] | v_B rigid [m/s] | omega_B paper [rad/s] | omega_B rigid [rad/s] | omega_L paper | omega_L rigid |")
    w("|---|---|---|---|---|---|---|")
    for lT, a, b in cl["cog_steady"]:
        w(f"| {lT:g} | {a['v_B']:.7g} | {b['v_B']:.7g} | {a['omega_B']:.7g} | {b['omega_B']:.7g} | "
          f"{a['omega_L']:.6g} | {b['omega_L']:.6g} |")
    w("")

    # --- dynamic scenarios -------------------------------------------------
    w("## The dynamic scenarios (Figs. 8-11), analytic models\n")
    w("Start at rest, B at the origin, heading +y, l_L = l_P = 0.05 m. Final state:\n")
    w("| scenario | model | t_end [s] | i_L [A] | i_P [A] | omega_L [rad/s] | omega_P [rad/s] | v_B [m/s] | "
      "omega_B [rad/s] | x_B [m] | y_B [m] | alpha [rad] |")
    w("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, model, t_end, last in scenario_final_states(known):
        w(f"| {name} | {model} | {t_end:g} | " + " | ".join(
            _fmt6(last[k]) for k in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "x_B", "y_B",
                                       "alpha")) + " |")
    w("")
    return "\n".join(L) + "\n"


def write_reproduction(path: str | Path, known: dict | None = None) -> Path:
    """Write :func:`reproduction_markdown` to ``path`` (atomically; its folder made if absent).

    Args:
        path: the Markdown file.
        known: as for :func:`reproduction_markdown`.

    Returns:
        ``path`` as a path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, reproduction_markdown(known))
