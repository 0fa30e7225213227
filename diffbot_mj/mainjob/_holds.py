"""The main job's section "Where the paper's model holds".

Three pieces, each a finding (run-all fails on them only when a run cannot be
trusted: a MuJoCo warning, divergence, contacts that do not carry the weight):

* fig9 and case C on the robot of real parts (``--physics real``): what happens,
  when, the predicted events (rigid-body loads, :mod:`analytic.limits`) beside the
  ones MuJoCo shows (:func:`diffbot_mj.events.emergent`), with a plot of the
  normal loads;
* convergence verdicts (physics or artifact) of fig9 at mu = 1 on the paper's
  world and of fig9 on the real one (:func:`diffbot_mj.events.verdicts`);
* a validity map of fig9 over mu and U_0 on the paper's world, when the sweep
  provides it (:func:`validity_map`).
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path


import analytic
from analytic.conventions import DEFAULT_INTEGRATOR
from analytic import Params
from analytic.limits import REAL_DEFAULTS

from ..checks import timed
from ..comparison import judge_run, case_scenario
from ..experiment import LABELS, event_verdict, label_rows
from .. import drake, events as ev, sweep as sw
from ..simulation import simulate_scenario
from ..events import events_side_by_side, first_event_status
from ._holds_figures import plot_loads, plot_stiffness


__all__ = ["RealRun", "HoldsResult", "run_holds", "holds_markdown",
           "REAL_T_END", "REAL_VIDEOS", "VERDICT_T_END", "THREE_WAY_T_END", "validity_map",
           "three_way_markdown", "drake_track", "render_real_video"]


#: simulated time of the real-physics runs [s]: the first events come within 0.1 s (fig9: the caster lifts at
#: 18 ms predicted, 65 ms in MuJoCo at the contact law) and case C tips while it settles; 5 s shows the aftermath
REAL_T_END = {"fig9": 5.0, "C": 5.0}
#: simulated time of each convergence run [s] (4 runs each; the mu = 1 slip starts at 0.226 s)
VERDICT_T_END = 1.0
#: the validity map of fig9 on the paper's world: mu across fig9's peak friction demand (5.586) and the
#: supply voltage around the paper's 10 V (the demand grows with U_0); 9 points, ~1.1 s each on 2 threads
MAP_GRID = {"mu": [5.0, 5.7, 8.0], "U_0": [8.0, 10.0, 12.0]}
#: simulated time of each run of the three-way verdict at the contact law [s]: the first crossings come
#: within 0.07 s at every stiffness (fig9: 65 ms at the law, 10-25 ms stiffer); ~6 s of CPU with Drake
THREE_WAY_T_END = 0.08


@dataclass
class RealRun:
    """One run on the robot of real parts (``--physics real``) for the section.

    Attributes:
        name: the experiment (``fig9`` or ``C``).
        t_end: its simulated time [s].
        events: the event rows, predicted beside MuJoCo's (:func:`diffbot_mj.events.events_side_by_side`).
        events_note: why there is no load prediction; empty when there is one.
        failures: why the run cannot be trusted (messages); empty: it can.
        findings: what happened that breaks the paper's assumptions (messages).
        images: the plots (and, once the worker is done, the video's poster).
        videos: the render worker's RenderResults of its videos.
    """
    name: str
    t_end: float
    events: list
    events_note: str
    failures: list
    findings: list
    images: list = field(default_factory=list)
    videos: list = field(default_factory=list)        # the render worker's RenderResults of its videos


@dataclass
class HoldsResult:
    """The section's results.

    Attributes:
        real: the runs on the robot of real parts (:class:`RealRun`).
        verdicts: {what: convergence verdicts} (:func:`diffbot_mj.events.verdicts`).
        failures: the runs that cannot be trusted, as messages (they fail run-all).
        images: every plot of the section.
        map_md: the validity map's Markdown; empty without it.
        three_way: name -> diffbot_mj.experiment.event_verdict result.
    """
    real: list
    verdicts: dict
    failures: list
    images: list = field(default_factory=list)
    map_md: str = ""
    three_way: dict = field(default_factory=dict)     # name -> diffbot_mj.experiment.event_verdict result


def _scenario(name: str, params: Params):
    return case_scenario(analytic.get_case(name), params) if name in analytic.CASES else analytic.get_scenario(name)


#: the real-physics runs with a video (``holds/NAME_real_chase.mp4``): fig9's robot rises onto its wheels
#: and somersaults, the paper's model (a ghost) stays flat, Drake's robot of the same parts (a ghost) tilts
#: at its own pace
REAL_VIDEOS = ("fig9",)


def drake_track(name: str, params: Params, dt: float, t_end: float):
    """Drake's run of ``name`` as a render track, with notes for the report.

    The run is on the robot of real parts at the contact law over [0, t_end] at ``dt`` [s].

    Args:
        name: the experiment (a scenario or a case).
        params: the parameters of the robot of real parts.
        dt: the step [s].
        t_end: the run's length [s].

    Returns:
        (the :class:`render.Track` of the run, or None; notes for the report: why there is none, or what
        went wrong).
    """
    from .. import render

    try:
        drake.require_drake()
    except drake.DrakeMissing as e:
        return None, [f"the second simulator is missing from the video: {e}"]
    sc = _scenario(name, params)
    try:
        tr = drake.simulate_drake(sc, params, dt=dt, t_end=t_end, physics="real", contact="law")
    except (RuntimeError, ValueError) as e:
        # Drake's own failure (its solver, a model it refuses) is not the render worker's: the video is made
        # without it and says why, instead of the run-all error that blames a missing OSMesa
        return None, [f"the second simulator is missing from the video: Drake's run failed ({type(e).__name__}: "
                      f"{e})"]
    notes = []
    if tr.meta.get("diverged_at") is not None:
        notes.append(f"Drake's run diverged at t = {tr.meta['diverged_at']:.4g} s ({tr.meta['diverged_why']}): "
                     "its robot stops there in the video")
    if tr.meta.get("stalled_at") is not None:
        notes.append(f"Drake's SAP solver stalled from t = {tr.meta['stalled_at']:.4g} s (docs/limits.md section 10)")
    return render.Track.from_trajectory(tr, sc.params(params)), notes


def render_real_video(job, name: str, params: Params):
    """In the render worker: Drake's run of the same experiment joins ``job``'s tracks, then the video is rendered.

    Drake's run covers the video's span (:func:`drake_track`); without Drake the video is rendered without
    it and the result's notes say so.

    Args:
        job: the render job of the MuJoCo run.
        name: the experiment.
        params: the parameters of the robot of real parts.

    Returns:
        The :class:`render.RenderResult`, its ``seconds`` Drake's run included.
    """
    import time
    from dataclasses import replace

    from .. import render

    t0 = time.perf_counter()
    track, notes = drake_track(name, params, job.dt, job.t_end)
    if track is not None:
        job = replace(job, tracks={"mujoco": job.tracks["mujoco"], "drake": track,
                                   **{k: v for k, v in job.tracks.items() if k != "mujoco"}})
    r = render.render_experiment(job)
    return replace(r, seconds=time.perf_counter() - t0, notes=tuple(notes))


def _real_video(name: str, sc, p: Params, tr, T: float, d: Path, renders, images: list, real_p: Params,
                videos: list) -> None:
    """Queue the video of a real-physics run on the main job's render worker: the MuJoCo robot of real parts,
    Drake's robot of the same parts (run there, :func:`render_real_video`) and the paper's model (its
    prediction for the same inputs) as ghosts; the worker's result joins ``videos``."""
    from .. import render

    paper = analytic.simulate(p, sc.u_L, sc.u_P, T, dt=1e-3, model="paper", alpha0=sc.alpha0)
    job = render.RenderJob(f"{name}_real", d, {"mujoco": render.Track.from_trajectory(tr, p),
                                                "paper": render.Track.from_trajectory(paper, p)},
                           p, float(tr.t[1] - tr.t[0]), DEFAULT_INTEGRATOR, float(tr.t[-1]), video_seconds=render.EXTRA_VIDEO_SECONDS,
                           title=render.video_title(name, sc.figure, "the robot of real parts (--physics real)"),
                           physics="real", still=False)
    pool, pending = renders
    pending.append((pool.call(render_real_video, job, name, real_p), images, [], videos))


def run_holds(out: Path, params: Params, fast: bool, timer, progress, renders=None) -> HoldsResult:
    """Run the section into ``out/holds/`` (see the module doc).

    Args:
        out: the main job's folder.
        params: the base parameters (the real runs apply :data:`REAL_DEFAULTS` on them).
        fast: short runs (for tests).
        timer: the main job's phase clock.
        progress: the main job's progress lines.
        renders: the main job's (pool, pending) for the videos of :data:`REAL_VIDEOS`; None: no videos.

    Returns:
        The section's runs, verdicts, failures, images and validity map.
    """
    d = out / "holds"
    d.mkdir(parents=True, exist_ok=True)
    real_p = params.replace(**REAL_DEFAULTS)
    runs, failures, images = [], [], []
    for name in ("fig9", "C"):
        sc = _scenario(name, real_p)
        T = 1.0 if fast else REAL_T_END[name]
        p = sc.params(real_p)
        with timer("simulation"):
            tr = simulate_scenario(sc, real_p, t_end=T, model_kwargs={"physics": "real"})
            fails, finds = timed(judge_run(tr, p, "real")[0])
            pred, rows, note = events_side_by_side(sc, real_p, "real", tr)
        with timer("plotting"):
            imgs = plot_loads(tr, pred, p, d / f"{name}_real_loads",
                               f"{name} on the robot of real parts (--physics real, mu = {p.mu:g}): "
                               "normal loads, predicted (dashed) and MuJoCo")
        failures += [f"holds {name} (real): {m}" for _, m in fails]
        runs.append(RealRun(name, T, rows, note, [m for _, m in fails], [m for _, m in finds], list(imgs)))
        images += imgs
        if renders is not None and name in REAL_VIDEOS:
            # the poster joins the run's images when the worker is done (the report shows the video with it)
            _real_video(name, sc, p, tr, T, d, renders, runs[-1].images, real_p, runs[-1].videos)
        progress.step(f"holds: {name} on --physics real")
    verdict_runs = {}
    with timer("simulation"):
        T = 0.3 if fast else VERDICT_T_END
        verdict_runs["fig9, mu = 1, --physics paper"] = ev.verdicts("fig9", params.replace(mu=1.0), "paper", t_end=T)
        verdict_runs["fig9, --physics real"] = ev.verdicts("fig9", real_p, "real", t_end=T)
    # the real fig9 run's first event gets the verdict of its MuJoCo onset (same dt, contacts, cone): a
    # disagreement whose onset moves under the simulator's refinements is the simulator's, and is named so
    for r in runs:
        if r.name == "fig9":
            ev.attach_verdict(r.events, verdict_runs["fig9, --physics real"])
    progress.step("holds: convergence verdicts")

    three_way = {}
    with timer("simulation"):
        for name in ("fig9", "C"):
            three_way[name] = event_verdict(_scenario(name, real_p), real_p, t_end=THREE_WAY_T_END)
    # the real runs' first events carry the label at the contact law they ran (the three-way verdict)

    for r in runs:
        if r.name in three_way:
            label_rows(r.events, three_way[r.name])
    with timer("plotting"):
        for name, v in three_way.items():
            if v["stiffness_curve"]:
                imgs = plot_stiffness(v, d / f"{name}_onset_vs_stiffness")
                v["images"] = [str(i.relative_to(out)) for i in imgs]
                images += imgs
    progress.step("holds: three-way verdicts (prediction, MuJoCo, Drake)")
    map_md, map_imgs, map_fail = validity_map(d / "map", params, fast, timer)
    failures += map_fail
    progress.step("holds: validity map")
    return HoldsResult(runs, verdict_runs, failures, images + map_imgs, map_md, three_way)


def three_way_markdown(h: HoldsResult) -> list[str]:
    """The report's three-way table: prediction, MuJoCo and Drake at the contact law, the label, the curve.

    Args:
        h: the section's results (its ``three_way`` verdicts).

    Returns:
        The Markdown lines.
    """
    lines = ["### Physics or simulator: prediction, MuJoCo and Drake at the contact law", "",
             "Both simulators run the same robot with the contact law of `Params` (wheel k = "
             f"{_g(next(iter(h.three_way.values()), {}).get('contact_law', {}).get('k_wheel'))} N/m, caster k = "
             f"{_g(next(iter(h.three_way.values()), {}).get('contact_law', {}).get('k_caster'))} N/m; "
             "docs/limits.md \"Contact law\"). Each first event is timed by its first crossing, converged in dt "
             "(halved until it moves less than max(5 ms, 2 %)), and over a stiffness sweep (k x s, damping ratio kept). "
             f"Labels ({', '.join(LABELS)}): docs/limits.md \"Event verdicts\". The full study: "
             "`.venv/bin/python benchmarks/bench_drake_events.py`.", ""]
    for name, v in h.three_way.items():
        lines += [f"**{name}**: **{v['label']}**: {v['note']}", ""]
        if v.get("second_opinion"):
            lines += [f"The second opinion is missing ({v['second_opinion']}).", ""]
        if not v["law"]:
            continue
        sims = list(v["law"])
        lines += ["| | prediction | " + " | ".join(sims) + " |", "|---|---|" + "---|" * len(sims)]

        def cell(c):
            e = c["event"]
            t = "none" if e is None else f"{e['kind']} {e['contact']} {e['t'] * 1e3:.2f} ms"
            return t + ("" if c["converged"] else f" (not converged at dt = {c['dt'] * 1e3:g} ms)")

        pe = v["prediction"]
        ptxt = "none" if pe is None else f"{pe['kind']} {pe['contact']} {pe['t'] * 1e3:.2f} ms"
        lines.append("| at the law | " + ptxt + " | " + " | ".join(cell(v["law"][s]) for s in sims) + " |")
        for i, pt in enumerate(next(iter(v["stiffness_curve"].values()), [])):
            lines.append(f"| stiffness x{pt['scale']:g} | | " + " | ".join(cell(v["stiffness_curve"][s][i])
                                                                           for s in sims) + " |")
        lines.append("")
        if v.get("events"):
            lines += [f"Every event in the studies' first {v['t_end']:g} s, each judged as the first one (its own first "
                      "crossing in the same runs):", "",
                      "| event | contact | prediction [ms] | " + " | ".join(f"{s} [ms]" for s in sims) + " | label |",
                      "|---|---|---|" + "---|" * len(sims) + "---|"]
            for e in v["events"]:
                ms = [_ms(e.get(f"{s}_t")) + ("" if e["converged"].get(s, True) else " (not converged)") for s in sims]
                lines.append(f"| {e['kind']} | {e['contact']} | {_ms(e['predicted_t'])} | " + " | ".join(ms)
                             + f" | {e['label'] or '— (' + e['note'] + ')'} |")
            lines.append("")
        for img in v.get("images", []):
            if img.endswith(".png"):
                lines += [f"![{name}: first event against contact stiffness]({img})", "",
                          f"*{name}: each simulator's converged first onset against the contact stiffness (x: not "
                          f"converged in dt), the rigid prediction in red.*", ""]
    return lines


def validity_map(out: Path, params: Params, fast: bool, timer) -> tuple[str, list, list]:
    """fig9 over :data:`MAP_GRID` on the paper's world through ``diffbot sweep``'s own code.

    Args:
        out: the map's folder (the sweep's outputs go there).
        params: the base parameters.
        fast: short runs (2 s, for tests).
        timer: the main job's phase clock.

    Returns:
        (Markdown, images, failures): a point whose simulation cannot be trusted is a
        failure; a point where the paper's model does not hold is a finding, drawn on the map.
    """
    import csv

    with timer("simulation"):
        spec = sw.make_spec("fig9", {k: list(v) for k, v in MAP_GRID.items()}, params, t_end=2.0 if fast else None,
                            physics="paper")
        # the main job reads no throughput: the floor's whole-run rollout on every core would cost ~0.5 s of it
        oc = sw.run_to_folder(spec, out, progress=None, title="fig9 validity map (--physics paper)", measure_floor=False)
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    lines = ["### Validity map: fig9 over mu and U_0 (--physics paper)", "",
             "Each cell is a MuJoCo run of fig9 in the paper's world with that friction coefficient and supply "
             "voltage; `predicted` is the first event the rigid-body loads predict (`valid`: none), `emergent` "
             "the first one MuJoCo's contacts show.", "",
             "| mu | U_0 [V] | predicted | emergent | first event t predicted / MuJoCo [s] | "
             "max rel. error vs rigid | status |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mu']} | {r['U_0']} | {r['predicted'] or '—'} | {r['emergent'] or '—'} | "
                     f"{r['first_event_t_predicted'] or '—'} / {r['first_event_t_mujoco'] or '—'} | "
                     f"{_g(float(r['max_rel_error_vs_rigid'])) if r['max_rel_error_vs_rigid'] else '—'} | "
                     f"{r['status']} |")
    agree = sum(r["predicted"] == r["emergent"] for r in rows if r["status"] == "ok")
    lines += ["", f"Prediction and MuJoCo give the same verdict at {agree} of {len(rows)} points.", ""]
    imgs = [out / f for f in ("validity.png", "validity.svg") if (out / f).exists()]
    for i in imgs:
        if i.suffix == ".png":
            lines += [f"![fig9 validity map]({i.relative_to(out.parent.parent)})", "",
                      "*fig9 validity map: the largest relative error of MuJoCo against the rigid-body model (log "
                      "colour scale), the cells the prediction calls not valid hatched, the predicted boundary in "
                      f"red, MuJoCo's own events marked x. [SVG]({i.with_suffix('.svg').relative_to(out.parent.parent)})*",
                      ""]
    fails = [] if oc.ok else [f"holds map: {oc.failure()}"]
    return "\n".join(lines), imgs, fails


def _ms(t) -> str:
    return "none" if t is None else f"{t * 1e3:.2f}"


def _g(x) -> str:
    if x is None:
        return "—"
    if x == float("inf"):
        return "never"
    return f"{x:.4g}"


def holds_markdown(h: HoldsResult, out: Path) -> str:
    """The report section (Markdown), links relative to ``out``.

    Args:
        h: the section's results.
        out: the main job's folder.

    Returns:
        The section's Markdown.
    """
    lines = ["## Where the paper's model holds", "",
             "The experiments above run in the paper's world (`--physics paper`: mu = 20, an outrigger caster where "
             "the robot would tip, rotors without reaction), where its assumptions are forced true. Here the same "
             "inputs drive the robot of real parts (`--physics real`: rotor bodies geared to the wheels, mu = 1, "
             "the stated contact law of `Params` for every contact, no outrigger). Slip, lift-off and tipping are findings, not "
             "failures; the first event ends the paper model's validity, so prediction and MuJoCo must agree on it "
             "(onsets within max(5 ms, 2 %)). Derivations and thresholds: `docs/limits.md`.", ""]
    for r in h.real:
        lines += [f"### {r.name} on the robot of real parts ({r.t_end:g} s)", ""]
        if r.events_note:
            lines += [f"No load prediction: {r.events_note}", ""]
        if r.events:
            # the label at the contact law (three-way verdict) where the studies judged the event
            labelled = any("label" in e for e in r.events)
            lines += ["| event | contact | predicted t [s] | MuJoCo t [s] | note |" + (" label |" if labelled else ""),
                      "|---|---|---|---|---|" + ("---|" if labelled else "")]
            for e in r.events:
                lab = (f" {e.get('label') or '— (' + e.get('label_note', '') + ')'} |" if labelled else "")
                lines.append(f"| {e['kind']}{' (first)' if e.get('first') else ''} | {e['contact']} | "
                             f"{_g(e['predicted_t'])} | {_g(e['mujoco_t'])} | {e['note'].replace('|', chr(92) + '|')} |"
                             + lab)
            lines.append("")

            status = first_event_status(r.events)
            if status:
                lines += [f"First event: **{status}**" + (
                    " (the prediction and MuJoCo disagree, and MuJoCo's onset moves by more than its tolerance "
                    "under dt/2, half the contact time constant or the other cone: the difference is the "
                    "simulator's contact softness, not a prediction of either side; docs/limits.md section 6)"
                    if status == "simulator-dependent" else
                    " (the label at the contact law from the simulators and the prediction: the table "
                    "\"Physics or simulator\" below)" if status in LABELS else "") + ".", ""]
        else:
            lines += ["No event on either side: the paper's model holds over this run.", ""]
        if r.findings:
            lines += ["What happened (findings):", ""] + [f"- {m}" for m in r.findings] + [""]
        lines += [f"Trust: {'the run can be trusted' if not r.failures else 'FAILED: ' + '; '.join(r.failures)}", ""]
        drawn = {m for v in r.videos for m in v.drawn}
        for i in (i for i in r.images if i.stem.endswith("_chase")):
            mp4 = html.escape(str(i.with_suffix(".mp4").relative_to(out)), quote=True)
            lines += [f"<video controls preload='auto' width='960' height='544' "
                      f"poster='{html.escape(str(i.relative_to(out)), quote=True)}'><source src='{mp4}' "
                      f"type='video/mp4'><a href='{mp4}'>{i.with_suffix('.mp4').name}</a></video>", "",
                      f"*{r.name} on the robot of real parts: the MuJoCo robot (solid blue), "
                      + ("Drake's robot of the same parts and contact law (dark grey outline at its own pose and "
                         "tilt, dashed trails), " if "drake" in drawn else "")
                      + "and the paper's model for the same inputs (green outline, dashed trails), the camera "
                      "following the MuJoCo robot; the wheels' and caster's trails stop where they leave the "
                      "floor.*", ""]
            notes = [n for v in r.videos for n in v.notes]
            if notes:
                lines += ["Video: " + "; ".join(notes) + ".", ""]
        png = [i for i in r.images if i.suffix == ".png" and not i.stem.endswith("_chase")]
        for i in png:
            rel = i.relative_to(out)
            svg = rel.with_suffix(".svg")
            lines += [f"![{r.name}: normal loads on the real robot]({rel})", "",
                      f"*{r.name}: normal loads, predicted (dashed) against MuJoCo, and the tilt. "
                      f"[SVG]({svg})*", ""]
    lines += ["### Physics or artifact: convergence verdicts", "",
              "Each quantity is rerun at dt/2, with the contact time constant halved (MuJoCo's refsafe clamp off "
              "where it would bind) and with the other friction cone; it is a prediction only if every change is "
              "within its tolerance, otherwise it is simulator-dependent. On the robot of real parts only dt is "
              "halved: its contact is the stated law, a property of the wheel whose stiffness the three-way "
              "verdict below varies, and its friction Coulomb's circle (the elliptic cone).", ""]
    for what, vs in h.verdicts.items():
        lines += [f"**{what}**", "", "| quantity | value | largest change | tolerance | verdict |", "|---|---|---|---|---|"]
        for v in vs:
            big = max(v.changes.values()) if v.changes else float("nan")
            lines.append(f"| {v.quantity} | {_g(v.value)} | {_g(big)} | {_g(v.tolerance)} | {v.label} |")
        lines.append("")
    if h.three_way:
        lines += three_way_markdown(h)
    if h.map_md:
        lines += [h.map_md, ""]
    lines += ["A larger map is one command away, e.g. `diffbot sweep --scenario fig9 --grid mu=1,2,4,5,5.5,5.7,6,8 "
              "--grid U_0=5,10,15,20 --out runs/map` (see `docs/scaling.md`).", ""]
    return "\n".join(lines)


