"""The main job's section "Closed loop": the controller designed on (16)-(18) on the robot.

Step responses of v_B and omega_B predicted by the linear model against MuJoCo; the square in the
paper's world (MuJoCo, rigid and paper closed loops, which must agree: the targets of
:data:`diffbot_mj.closedloop.TARGETS`) and on the robot of real parts (what breaks, where, why).
Files under ``OUT/closed_loop/``: per experiment ``metrics.json`` and ``controller.csv``, the plots
``steps.png/svg`` and ``square_paths.png/svg``, and (rendered in the worker) ``square_chase.mp4``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analytic.closedloop import LOG_COLUMNS
from analytic.scenarios import CLOSED_LOOP_SCENARIOS
from analytic.control import design

from ..outdir import write_atomic, write_json


__all__ = ["FAST_T_END", "T_END", "REAL_T_END", "SECTION_CSV", "ClosedLoopSection", "write_controller_csv", "run_closed_loop",
           "closed_loop_markdown"]


#: fast mode (tests): durations [s]
FAST_T_END = {"step_v": 3.0, "step_w": 3.0, "square": 6.0}
#: the main job's durations [s]: the steps until twice the predicted 2 % settling time (4.24 s), the whole square
T_END = {"step_v": 8.0, "step_w": 8.0, "square": None}
#: the square on the robot of real parts: long enough for what breaks first (at the contact law the caster lifts at
#: 0.67 s and the chassis rears up; both wheels leave the ground at 6.60 s; the wheels' slip at 21.6 s, measured on the whole
#: 100 s run, is left to ``diffbot compare --scenario square --physics real``), short for the main job's budget
REAL_T_END = 10.0


@dataclass
class ClosedLoopSection:
    """What the section shows: per experiment its metrics, failures and files.

    Attributes:
        metrics: experiment name -> its metrics.
        failures: the failed checks, each named by its experiment.
        files: the files written (metrics and controller CSVs).
        images: the figures drawn (and the video's poster, once rendered).
        renders: a list for the section's renders (nothing in the package fills it; the video is queued on
            the main job's pool, ``renders`` of :func:`run_closed_loop`).
    """

    metrics: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)
    files: list = field(default_factory=list)
    images: list = field(default_factory=list)
    renders: list = field(default_factory=list)


def _plot_steps(results: dict, stem: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, (name, sig, unit) in zip(axes, (("step_v", "v_B", "m/s"), ("step_w", "omega_B", "rad/s"))):
        res = results.get(name)
        if res is None:
            continue
        d = res.metrics["closed_loop"]
        t_end = float(res.trajectory.t[-1])
        tp, Y, _ = res.design_step
        j = 0 if sig == "v_B" else 1
        k = slice(None, None, 10)         # every T_s: the curves are smooth at 10 ms
        ax.plot(tp[k], Y[k, j], color="0.2", lw=2.5, label="linear prediction (16)-(18), ZOH")
        ax.plot(res.trajectory.t[k], res.trajectory[sig][k], color="tab:blue", lw=1.0, label="MuJoCo (plugin, rk4)")
        pm = d["prediction"]["steps"][sig]
        ax.axhline(pm["step"], color="0.6", lw=0.8, ls=":")
        ax.set_xlim(0, t_end)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{sig} [{unit}]")
        rel = d.get("step_vs_prediction", {}).get("relative_difference", {})
        ax.set_title(f"{sig} step {pm['step']:g} {unit}: rise {pm['rise']:.3f} s predicted"
                     + (f", MuJoCo differs {max(v for v in rel.values() if v is not None):.1e}" if rel else ""),
                     fontsize=9)
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save_fig(fig, stem)


def _plot_paths(paper_res, real_run, stem: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    log = paper_res.logs["mujoco"]
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    for ax, title in zip(axes, ("paper world: every model", "robot of real parts (--physics real)")):
        ax.plot(log[::5, c["x_ref"]], log[::5, c["y_ref"]], color="0.6", lw=4, label="reference")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(title, fontsize=9)
    ax = axes[0]
    for name, tr, col, lw in (("MuJoCo", paper_res.trajectory, "tab:blue", 2.0),
                              ("rigid", paper_res.references["rigid"], "tab:orange", 1.2),
                              ("paper", paper_res.references["paper"], "tab:green", 0.6)):
        ax.plot(tr["x_B"][::50], tr["y_B"][::50], color=col, lw=lw, label=f"{name} (B)")   # 4 mm apart at 0.08 m/s
    ax.legend(fontsize=8)
    if real_run is not None:
        tr = real_run.trajectory
        axes[1].plot(tr["x_B"][::50], tr["y_B"][::50], color="tab:red", lw=1.2, label="MuJoCo, real parts (B)")
        axes[1].plot(real_run.col("x_odo"), real_run.col("y_odo"), color="tab:purple", lw=0.8, ls="--",
                     label="its odometry")
        axes[1].legend(fontsize=8)
    for ax in axes:
        # a path along one axis (the first side of the square, as in a --fast run) would otherwise get a
        # span of 1e-17 m there: give each axis at least 40 % of the other's span, centred on the path
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        span = 0.4 * max(x1 - x0, y1 - y0)
        if x1 - x0 < span:
            ax.set_xlim((x0 + x1) / 2 - span / 2, (x0 + x1) / 2 + span / 2)
        if y1 - y0 < span:
            ax.set_ylim((y0 + y1) / 2 - span / 2, (y0 + y1) / 2 + span / 2)
    fig.tight_layout()
    return _save_fig(fig, stem)


def write_controller_csv(path, log: np.ndarray, stride: int = 1, digits: int = 10) -> None:
    """Write the controller's log as CSV (atomically), every ``stride``-th sample and the last.

    Args:
        path: the CSV file.
        log: (n_samples, len(LOG_COLUMNS)) the controller's log (:data:`analytic.closedloop.LOG_COLUMNS`, the
            header row).
        stride: keep every ``stride``-th sample (and the last).
        digits: significant digits of each value.
    """
    rows = np.unique(np.r_[np.arange(0, len(log), stride), len(log) - 1]) if len(log) else np.arange(0)
    fmt = f"{{:.{digits}g}}"
    lines = [",".join(LOG_COLUMNS)] + [",".join(fmt.format(v) for v in log[k]) for k in rows]
    write_atomic(path, "\n".join(lines) + "\n")


#: the main job's controller CSVs: every 2nd sample (50 Hz at T_s = 10 ms), 8 digits (the square's was 2.7 MB
#: at every sample and 10 digits, 8 % of the main job's output budget)
SECTION_CSV = {"stride": 2, "digits": 8}


def run_closed_loop(out: Path, params, fast: bool, timer, progress, renders=None) -> ClosedLoopSection:
    """Run the main job's "Closed loop" section into ``out/closed_loop``.

    The three scenarios (step_v, step_w, square) in the paper's world, then the square on the robot of real
    parts; each one's metrics.json and controller CSV, then the figures.

    Args:
        out: the main job's output folder.
        params: the base physical parameters.
        fast: shortened runs (:data:`FAST_T_END`; a step cut before it settles is not checked for its settling).
        timer: ``timer(phase)``: a context manager that counts its block's time in the run's phase.
        progress: its ``step(message)`` is called after each run.
        renders: the main job's ``(pool, pending)`` for the square's video; None: no video.

    Returns:
        The section: metrics, failures, files and images.
    """
    from ._mujoco import scores, simulate_closed_loop
    from ._compare import compare_closed_loop

    d = Path(out) / "closed_loop"
    d.mkdir(parents=True, exist_ok=True)
    sec = ClosedLoopSection()
    results = {}

    predictions = {}              # by the scenario's parameters: the three share their geometry
    for name in ("step_v", "step_w", "square"):
        sc = CLOSED_LOOP_SCENARIOS[name]
        with timer("closed loop"):
            key = tuple(sorted(sc.params(params).as_dict().items()))
            if key not in predictions:
                predictions[key] = design(sc.params(params)).predictions()
            res = compare_closed_loop(sc, params, t_end=FAST_T_END[name] if fast else T_END[name],
                                      prediction=predictions[key])
            res.design_step = None
            if name.startswith("step"):
                pm = res.metrics["closed_loop"]["prediction"]["steps"]
                r = (pm["v_B"]["step"], 0.0) if name == "step_v" else (0.0, pm["omega_B"]["step"])
                # the prediction on the run's own grid: for the plot
                res.design_step = design(sc.params(params)).step_response(r, float(res.trajectory.t[-1]), 1e-3)
            write_json(d / f"{name}_metrics.json", res.metrics)
            write_controller_csv(d / f"{name}_controller.csv", res.logs["mujoco"], **SECTION_CSV)
        sec.files += [d / f"{name}_metrics.json", d / f"{name}_controller.csv"]
        failures = list(res.failures)
        if fast:
            # short runs check the pipeline: a step cut before it settles has no settling time
            failures = [f for f in failures if not f.startswith("step metrics")]
        sec.failures += [f"{name}: {f}" for f in failures]
        sec.metrics[name] = res.metrics
        results[name] = res
        progress.step(f"closed loop {name}: {'ok' if not failures else 'FAILED'}")
    sq = CLOSED_LOOP_SCENARIOS["square"]
    p = sq.params(params)
    if renders is not None:
        # queued as soon as the square has run: the worker renders it while the rest goes on
        from .. import render

        res = results["square"]
        job = render.closed_loop_job("square", d, res.trajectory, res.logs["mujoco"], p, 1e-3, "rk4",
                                     title=render.video_title("square", sq.figure),
                                     video_seconds=render.EXTRA_VIDEO_SECONDS)
        renders[1].append((renders[0].submit_closed_loop(job), sec.images, sec.files))
    with timer("closed loop"):
        real = simulate_closed_loop(sq, params, physics="real", t_end=FAST_T_END["square"] if fast else REAL_T_END)
        from ..events import emergent

        ev = emergent(real.trajectory, p)
        sec.metrics["square_real"] = {"scores": scores(real, sq, p), "t_end": float(real.trajectory.t[-1]),
                                      "events": [{"kind": e.kind, "contact": e.contact, "t": e.t, "note": e.note}
                                                 for e in ev],
                                      "max_tilt": float(np.nanmax(real.trajectory["tilt"])),
                                      "t_tilt_01": _first(real.trajectory, "tilt", 0.1),
                                      "diverged_at": real.trajectory.meta.get("diverged_at")}
        write_json(d / "square_real_metrics.json", sec.metrics["square_real"])
        write_controller_csv(d / "square_real_controller.csv", real.log, **SECTION_CSV)
        sec.files += [d / "square_real_metrics.json", d / "square_real_controller.csv"]
    progress.step("closed loop square on real parts")
    with timer("plots"):
        sec.images += _plot_steps(results, d / "steps")
        sec.images += _plot_paths(results["square"], real, d / "square_paths")
    return sec


def _save_fig(fig, stem: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=110)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths


def _first(tr, col: str, level: float):
    k = np.flatnonzero(np.asarray(tr[col]) >= level)
    return float(tr.t[k[0]]) if k.size else None


def _mm(x) -> str:
    return "–" if x is None else f"{x * 1e3:.3f}"


def closed_loop_markdown(sec: ClosedLoopSection, out: Path) -> str:
    """The report section (Markdown), links relative to ``out``.

    Args:
        sec: the section of :func:`run_closed_loop`.
        out: the report's folder.

    Returns:
        The section's Markdown.
    """
    m = sec.metrics
    pr = m["step_v"]["closed_loop"]["prediction"]
    lines = ["## Closed loop: the controller designed on the paper's model", "",
             "A discrete LQR with integral action on (v_B, omega_B), designed on the exact zero-order-hold "
             f"discretisation of (16)-(18) at T_s = {pr['T_s'] * 1e3:g} ms, with |u| <= 1 and anti-windup, under a "
             "Kanayama path follower on (9) steering by wheel odometry; one controller object drives MuJoCo (native "
             "plugin, a rollout of T_s between samples), the rigid model and the paper's (derivation and budgets: "
             "`docs/control.md`).", "",
             f"Predicted: spectral radius {pr['spectral_radius']:.5f}; loop-at-a-time margins at the plant input "
             f"{pr['margins']['u_L']['gain_margin_db']:.1f} dB / {pr['margins']['u_L']['phase_margin_deg']:.1f} deg; "
             f"largest step without saturation v_B {pr['steps']['v_B']['largest_step_unsaturated']:.4f} m/s, "
             f"omega_B {pr['steps']['omega_B']['largest_step_unsaturated']:.3f} rad/s.", "",
             "| step | rise predicted [s] | rise MuJoCo [s] | settling predicted [s] | settling MuJoCo [s] | "
             "worst relative difference | MuJoCo vs rigid loop (worst signal / peak) |", "|---|---|---|---|---|---|---|"]
    for name in ("step_v", "step_w"):
        cl = m[name]["closed_loop"]
        sv = cl.get("step_vs_prediction", {})
        rel = [v for v in sv.get("relative_difference", {}).values() if v is not None]
        worst = max(e["max_rel"] or 0.0 for e in cl["mujoco_vs"]["rigid"]["signals"].values())
        lines.append(f"| {name} | {sv['predicted']['rise']:.4f} | {sv['mujoco']['rise']:.4f} | "
                     f"{_f(sv['predicted']['settling'])} | {_f(sv['mujoco']['settling'])} | "
                     f"{f'{max(rel):.2e}' if rel else 'not defined'} | {worst:.2e} |")
    lines += ["", "![step responses](closed_loop/steps.png)", "",
              "*Closed-loop steps of v_B and omega_B: the linear model's prediction from (16)-(18) against MuJoCo, "
              "with the duties the controller commands.*", ""]
    cl = m["square"]["closed_loop"]
    lines += ["### The square in the paper's world", "",
              "| model | position RMS [mm] | position max [mm] | heading max [mrad] | u RMS | saturated [s] | "
              "odometry drift [mm] |", "|---|---|---|---|---|---|---|"]
    for k, s in cl["models"].items():
        t, o = s.get("tracking", {}), s.get("odometry_drift", {})
        lines.append(f"| {k} | {_mm(t.get('position_rms'))} | {_mm(t.get('position_max'))} | "
                     f"{_mm(t.get('heading_max'))} | {s['effort']['u_rms']:.3f} | {s['saturation']['time']:.2f} | "
                     f"{_mm(o.get('position_max'))} |")
    vs = cl["mujoco_vs"]["rigid"]
    worst = max(vs["signals"].items(), key=lambda kv: kv[1]["max_rel"] or 0.0)
    lines += ["", f"MuJoCo against the rigid closed loop: worst signal {worst[0]} {worst[1]['max_rel']:.2e} of its "
              f"peak (target 1e-4), B's paths at most {_mm(vs['path_max'])} mm apart (target 0.5 mm). The loop does "
              "not amplify MuJoCo's open-loop contact residual (2e-5 of the peak in fig9): the integral action "
              "rejects it as a disturbance.", "",
              "![square paths](closed_loop/square_paths.png)", "",
              "*The paths of B: left, the paper's world, the reference against MuJoCo and both analytic closed "
              "loops; right, the robot of real parts, MuJoCo's path against the odometry it steered by.*", ""]
    r = m["square_real"]
    lines += [f"### The square on the robot of real parts ({r['t_end']:g} s)", ""]
    if r["events"]:
        lines += ["| event | contact | MuJoCo t [s] | note |", "|---|---|---|---|"]
        lines += [f"| {e['kind']} | {e['contact']} | {e['t']:.3f} | {e['note']} |" for e in r["events"]]
        lines.append("")
    tilt = r["t_tilt_01"]
    lines += [("What breaks: " + (f"the chassis tips (tilt 0.1 rad at t = {tilt:.3f} s, up to {r['max_tilt']:.2f} rad). "
                                  if tilt is not None else "nothing tips. ")
               + "The first samples ask for duties near 0.8: about 4 A, 0.4 N m per motor, 10 N m at each wheel "
               "through the gearbox; its reaction on the chassis exceeds the weight's restoring moment m g l_K "
               "(0.49 N m) twenty times, so the caster lifts and the robot rears up. The reduced model (16)-(18) "
               "has no pitch: nothing in the design can see it (docs/limits.md: the open-loop runs break the same "
               "way)."), ""]
    tr = r["scores"].get("tracking", {})
    if tr:
        lines += [f"Tracking on real parts: position RMS {_mm(tr['position_rms'])} mm, max {_mm(tr['position_max'])} "
                  f"mm; odometry drift {_mm(r['scores']['odometry_drift']['position_max'])} mm (the wheels turn but "
                  "the robot does not follow them).", ""]
    return "\n".join(lines) + "\n"


def _f(x) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.4f}"
