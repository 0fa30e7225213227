"""The main job in its fast mode: every plot, render, log and the report are produced."""

import importlib.util
import json
import time

import pytest
from PIL import Image

from analytic import CASES, SCENARIOS
from diffbot_mj.mainjob import run_all
from video import read_video


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runall")
    t0 = time.perf_counter()
    rc = run_all(out, fast=True)
    WALL_S["run_all"] = time.perf_counter() - t0
    return out, rc


#: the wall time of the fixture's run_all [s], measured around the call
WALL_S: dict[str, float] = {}


def test_exit_status_and_summary(fast_run):
    out, rc = fast_run
    summary = json.loads((out / "summary.json").read_text())
    assert rc == (0 if summary["ok"] else 1)
    assert set(summary["scenarios"]) == set(SCENARIOS) and set(summary["cases"]) == set(CASES)
    assert summary["ok"], summary["failures"]
    # every phase did work; the phases of this process fit in the total, and the total in the wall time
    # measured around the call (rendering is summed over the render workers, so it may exceed the total)
    t = summary["timings_s"]
    assert 0 < t["total"] <= WALL_S["run_all"], (t, WALL_S)
    for phase in ("simulation", "plotting", "logging", "report"):
        assert 0 < t[phase] <= t["total"], (phase, t)
    assert t["rendering"] > 0, t


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_scenario_artifact(fast_run, name):
    from diffbot_mj.mainjob import VIDEOS

    out, _ = fast_run
    d = out / name
    for f in (f"{name}_dynamics.png", f"{name}_dynamics.svg", f"{name}_trajectory.png", f"{name}_trajectory.svg",
              f"{name}_topdown.png", "run.mcap", "metrics.json", "trajectory.csv"):
        assert (d / f).stat().st_size > 0, f
    for f in ra.REFERENCE_CSVS:            # only with --reference-csv: run.mcap carries the references
        assert not (d / f).exists(), f
    top = Image.open(d / f"{name}_topdown.png")
    assert top.size == (640, 640)
    if name in VIDEOS:
        meta, frames = read_video(d / f"{name}_chase.mp4")
        assert tuple(meta["size"]) == (960, 544) and meta["fps"] == 30 and len(frames) == 240, meta
        assert Image.open(d / f"{name}_chase.png").size == (960, 544)


#: whether Drake is installed: the real-physics video then has Drake's robot as a ghost too
DRAKE = importlib.util.find_spec("pydrake") is not None
#: the main job's videos, the colour classes of their ghosts (tests/video.py), and whether the fast run is
#: long enough for every trail to leave the robot's footprint in each frame of its last third: fig10 (12 s)
#: and the square (6 s) are; fig9 (2 s; turning on the spot) and the robot of real parts (1 s, rising onto
#: its wheels) hardly leave it, so their trails are judged on those frames together (the Drake trail:
#: measured 670-740 pixels a frame in them)
MAIN_VIDEOS = {"fig9/fig9_chase.mp4": (("rigid", "paper"), False),
               "fig10/fig10_chase.mp4": (("rigid", "paper"), True),
               "holds/fig9_real_chase.mp4": (("paper", "drake") if DRAKE else ("paper",), False),
               "closed_loop/square_chase.mp4": (("reference",), True)}


@pytest.mark.parametrize("rel", list(MAIN_VIDEOS))
def test_the_frame_test_on_the_main_jobs_videos(fast_run, rel):
    """Every 10th frame: the MuJoCo robot, in its blue, spans at least a quarter of the frame height and at
    least half of it is uncovered by any ghost; every trail colour is present in the frames of the last
    third (see MAIN_VIDEOS)."""
    from diffbot_mj.render import _overlay as render_overlay
    from diffbot_mj.render import _video as render_video
    from video import TRAIL_MIN_PX, frame_report

    out, _ = fast_run
    meta, frames = read_video(out / rel)
    ghosts, per_frame = MAIN_VIDEOS[rel]
    boxes = list(render_overlay.video_layout(*meta["size"]).values())
    assert tuple(meta["size"]) == render_video.VIDEO_SIZE and len(frames) >= 240, meta
    reports = {j: frame_report(frames[j], boxes, ghosts) for j in range(0, len(frames), 10)}
    for j, r in reports.items():
        assert r.robot_span >= 0.25, (rel, j, r)
        assert r.uncovered >= 0.5 and r.covered <= 0.5, (rel, j, r)
    late = [r.trail_px for j, r in reports.items() if j >= 2 * len(frames) // 3]
    for c in ("robot",) + ghosts:
        if per_frame:
            assert all(t[c] >= TRAIL_MIN_PX for t in late), (rel, c, late)
        else:
            assert sum(t[c] for t in late) >= TRAIL_MIN_PX, (rel, c, late)


def test_the_real_physics_video_says_which_simulators_it_shows(fast_run):
    out, _ = fast_run
    md = (out / "report.md").read_text()
    assert "holds/fig9_real_chase.mp4" in md
    if DRAKE:
        assert "Drake's robot of the same parts and contact law (dark grey outline" in md
    else:
        assert "the second simulator is missing from the video" in md and "Drake's robot" not in md


def test_report(fast_run):
    out, _ = fast_run
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for c in CASES.values():
        assert c.table in md
    for s in SCENARIOS:
        assert f"{s}/{s}_topdown.png" in md and f'src="{s}/{s}_topdown.png"' in html
        assert f"{s}/run.mcap" in md
    assert "mujoco:" in md and "git commit" in md and '"k_omega"' in md
    assert md.count("| i_L | rigid |") == len(SCENARIOS)
    assert "--reference-csv" in md and "/rigid/state" in md  # where the analytic references are, how to get CSVs
    # the verdicts first, every section in the contents, no nan cell, the printed tables explained before them
    assert md.index("## Summary") < md.index("## Steady states") < md.index("## Scenarios")
    heads = [ln[3:] for ln in md.splitlines() if ln.startswith("## ")]
    contents = next(ln for ln in md.splitlines() if ln.startswith("Contents: "))
    from diffbot_mj.report._document import slug

    assert all(f"(#{slug(h)})" in contents for h in heads), (heads, contents)
    assert "| nan" not in md and "nan |" not in md
    assert md.index("Why the *printed* column differs") < md.index("| signal | unit | printed |")
    for s in SCENARIOS:
        assert f"{s}/layout.json" in [str(p.relative_to(out)) for p in out.glob("*/layout.json")]


def test_where_the_paper_model_holds_section(fast_run):
    """The real-physics runs are findings: trusted, with events predicted beside MuJoCo's, and verdicts."""
    out, _ = fast_run
    summary = json.loads((out / "summary.json").read_text())
    h = summary["holds"]
    assert set(h["real"]) == {"fig9", "C"}
    for name, r in h["real"].items():
        assert r["trusted"], (name, r)
        first = [e for e in r["events"] if e.get("first")]
        assert first, name                                 # the real robot leaves the paper's regime at once
    fig9 = [e for e in h["real"]["fig9"]["events"] if e.get("first")][0]
    assert (fig9["kind"], fig9["contact"]) == ("lift_off", "caster") and fig9["predicted_t"] < 0.05
    # at the stated contact law (the real world's default): 18 ms predicted, 65 ms in MuJoCo (converged in dt
    # and under the other cone), falling toward 18 ms as the contact stiffens in both simulators: the row
    # carries the three-way label, contact-dependent (with Drake; MuJoCo alone: converged, so it does not agree)
    assert fig9["mujoco_t"] == pytest.approx(0.065) and fig9["verdict"] == "converged"
    drake = "drake" in h["three_way"]["fig9"]["law"]
    assert fig9["label"] == ("contact-dependent" if drake else "converged")
    assert h["real"]["fig9"]["first_event"] == ("contact-dependent" if drake else "does not agree")
    # case C's CoG is 15.6 mm outside its support triangle: it tips at rest, reported as such, not as an agreement
    assert h["real"]["C"]["first_event"] == "tips at rest"
    # the three-way verdict at the contact law (prediction, MuJoCo, Drake where installed)
    tw = h["three_way"]
    assert tw["C"]["label"] == "tips at rest"
    assert tw["fig9"]["label"] in ("contact-dependent", "converged"), tw["fig9"]["note"]
    assert "### Physics or simulator: prediction, MuJoCo and Drake at the contact law" in (out / "report.md").read_text()
    assert set(h["verdicts"]) == {"fig9, mu = 1, --physics paper", "fig9, --physics real"}
    for vs in h["verdicts"].values():
        assert vs and all(isinstance(v["converged"], bool) for v in vs)
    md = (out / "report.md").read_text()
    assert "## Where the paper's model holds" in md and "holds/fig9_real_loads.png" in md
    assert ("First event: **contact-dependent**" if drake else "First event: **does not agree**") in md
    # every event row of the real runs carries its label at the law (or why it was not judged)
    assert "| predicted t [s] | MuJoCo t [s] | note | label |" in md
    assert all("label" in e for r in h["real"].values() for e in r["events"])
    assert (out / "holds" / "fig9_real_loads.png").stat().st_size > 0
    # the validity map: every point trusted, prediction and MuJoCo on the same verdict (fast mode: 2 s of fig9,
    # before any slip onset, so every cell is valid on both sides)
    assert "### Validity map: fig9 over mu and U_0" in md and "holds/map/validity.png" in md
    assert "same verdict at 9 of 9 points" in md


def test_one_experiment_script_runs_alone(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(root / "comparisons" / "table_iv.py"), "--out", str(tmp_path / "o"),
                          "--fast"], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "o" / "caseB" / "metrics.json").exists()
    assert not (tmp_path / "o" / "fig9").exists()                    # that experiment alone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


# ---------------------------------------------------------------- lean outputs: rates, digits, modes

import os
import stat
from pathlib import Path

import numpy as np

import analytic
from analytic.trajectory import COLUMNS, CsvRateError, csv_stride
from diffbot_mj.mainjob import _run_all as ra
from diffbot_mj.outputs import _files as outputs

SIG = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")


def _mode():
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def test_every_output_file_is_readable_like_any_file(fast_run):
    out, _ = fast_run
    want = _mode()
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {"report.html", "report.md", "summary.json", "diffbot-layout.json"} <= {p.name for p in files}
    wrong = {str(p.relative_to(out)): oct(stat.S_IMODE(p.stat().st_mode)) for p in files
             if stat.S_IMODE(p.stat().st_mode) != want}
    assert not wrong, f"expected {oct(want)}: {wrong}"
    assert not [p for p in files if p.name.endswith(".tmp")]


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenario_csvs_at_the_plot_rate_with_their_columns(fast_run, name):
    out, _ = fast_run
    mj = analytic.Trajectory.read_csv(out / name / "trajectory.csv")
    from diffbot_mj import ALL_COLUMNS

    assert mj.columns == tuple(ALL_COLUMNS)
    h = 1.0 / outputs.plot_rate_hz()
    np.testing.assert_allclose(np.diff(mj.t), h, rtol=1e-9)
    assert mj.t[-1] == pytest.approx(ra.FAST_T_END[name])
    # the analytic references are in run.mcap on the same rows (float32)
    from diffbot_mj.mcaplog import read_run

    run = read_run(out / name / "run.mcap", topics=["/rigid/state", "/paper/state"])
    for model in ("rigid", "paper"):
        pos = run.numeric[f"/{model}/state.position_m"]
        np.testing.assert_allclose(pos["t"], mj.t, rtol=0, atol=1e-9)
        assert {"x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K"} <= pos.keys()


def test_reference_csvs_on_request_equal_the_logged_references(tmp_path):
    """--reference-csv writes trajectory_rigid.csv and trajectory_paper.csv on trajectory.csv's rows: the
    trajectories of /rigid/state and /paper/state in run.mcap (float32 there, 14 digits in the CSVs)."""
    from diffbot_mj.cli import main
    from diffbot_mj.mcaplog import read_run

    out = tmp_path / "o"
    assert main(["run-all", "--fast", "--only", "fig8", "--reference-csv", "--out", str(out)]) == 0
    d = out / "fig8"
    mj = analytic.Trajectory.read_csv(d / "trajectory.csv")
    run = read_run(d / "run.mcap", topics=["/rigid/state", "/paper/state"])
    for model in ("rigid", "paper"):
        a = analytic.Trajectory.read_csv(d / f"trajectory_{model}.csv")
        assert a.columns == COLUMNS
        np.testing.assert_array_equal(a.t, mj.t)
        for group, cols in (("current_A", ("i_L", "i_P")), ("motor_speed_rad_s", ("omega_L", "omega_P")),
                            ("position_m", ("x_B", "y_B", "x_K", "y_K"))):
            g = run.numeric[f"/{model}/state.{group}"]
            for c in cols:
                # the logged analytic models are float32 (mcaplog.RunLogger single_precision): 7 digits
                np.testing.assert_allclose(g[c], a[c].astype(np.float32), rtol=2.0**-23, atol=1e-37,
                                           err_msg=(model, c))
    assert "trajectory_rigid.csv" in (out / "report.md").read_text()


def _recomputed(mj, refs):
    """The agreement metrics of compare() from the written trajectories: per model, the largest
    |MuJoCo - model| of each signal and the final distance of each point."""
    got = {}
    for model, a in refs.items():
        got[(model, "max_abs")] = {s: float(np.max(np.abs(mj[s] - a[s]))) for s in SIG}
        got[(model, "final")] = {k: float(np.hypot(mj[f"x_{k}"][-1] - a[f"x_{k}"][-1],
                                                   mj[f"y_{k}"][-1] - a[f"y_{k}"][-1])) for k in "BLPK"}
    return got


def test_metrics_recomputed_from_the_csvs_equal_those_from_memory(tmp_path):
    # Full rate (--csv-hz 1000): the CSV digits (analytic.trajectory.CSV_FORMAT) keep every metric to
    # 4 significant digits, the report's; measured worst relative change 4.2e-6 (fig8/9/10, 20-80 s).
    # Default rate: the final distances are the same (the last sample is always written) and the
    # largest errors on the 200 Hz grid cannot exceed those on every sample.
    import diffbot_mj

    res = diffbot_mj.compare("fig9", dt=1e-3, t_end=ra.FAST_T_END["fig9"])
    m = res.metrics["models"]
    for hz, sub in ((1000.0, "full"), (None, "default")):
        d = tmp_path / sub
        ra.write_scenario_outputs(res, d, 1e-3, hz, reference_csv=True)
        mj = analytic.Trajectory.read_csv(d / "trajectory.csv")
        refs = {k: analytic.Trajectory.read_csv(d / f"trajectory_{k}.csv") for k in ("rigid", "paper")}
        assert len(mj.t) == (len(res.trajectory.t) if hz else (len(res.trajectory.t) - 1) // 5 + 1)
        got = _recomputed(mj, refs)
        for model in refs:
            for k in "BLPK":
                assert got[(model, "final")][k] == pytest.approx(m[model]["points"][k]["final"], rel=1e-4), (sub, k)
            for s in SIG:
                mem = m[model]["signals"][s]["max_abs"]
                if hz:
                    assert got[(model, "max_abs")][s] == pytest.approx(mem, rel=1e-4), (model, s)
                else:
                    assert got[(model, "max_abs")][s] <= mem * (1 + 1e-4), (model, s)


#: The --fast run's output budget, in MB of 10^6 bytes, with the margin of the full-length budget
#: (benchmarks/bench_run_all.py: 34.9 MB measured, 40 MB budget). Measured: 7.73 MB = CSV 2.23, MCAP 2.20,
#: PNG 1.55, SVG 1.05, MP4 0.56, the rest 0.14.
FAST_BUDGET_MB = 9.0


def test_the_fast_runs_output_is_within_its_budget(fast_run):
    """The short version of the main job's output budget (the full-length run is checked by
    benchmarks/bench_run_all.py): every file of the --fast run together is at most FAST_BUDGET_MB."""
    out, _ = fast_run
    files = [p for p in out.rglob("*") if p.is_file()]
    total = sum(p.stat().st_size for p in files)
    by_type: dict[str, int] = {}
    for p in files:
        by_type[p.suffix] = by_type.get(p.suffix, 0) + p.stat().st_size
    sizes = {k: round(v / 1e6, 2) for k, v in sorted(by_type.items(), key=lambda kv: -kv[1])}
    assert total <= FAST_BUDGET_MB * 1e6, f"{total / 1e6:.1f} MB > {FAST_BUDGET_MB} MB: {sizes}"


def test_steady_state_csv_dense_in_the_transient_sparse_when_settled(fast_run):
    # Every sample while the electrical modes (21, 25 ms) live, then one per 1/20 rad of heading.
    # Budget of linear interpolation between the rows, relative to a signal's peak: the turn
    # (h omega_B)^2/8 = 3.06e-4, the slow modes (h/tau_slow)^2/8 = 2e-5, and the fast modes' remainder
    # when the spacing grows (MODE_ALIVE = 1e-4): 4.3e-4. Measured on full 56 s cases B, C: 3.0e-4.
    import diffbot_mj

    out, _ = fast_run
    res = diffbot_mj.compare("B", dt=1e-3, t_end=8.0)
    full = res.trajectory
    csv = analytic.Trajectory.read_csv(out / "caseB" / "trajectory.csv")
    assert csv.columns == full.columns
    assert csv.t[-1] == full.t[-1] and len(csv.t) < len(full.t) / 10
    h = np.diff(csv.t)
    assert np.all(h[csv.t[:-1] < 0.2] == pytest.approx(1e-3))       # the current's rise: every sample
    w = np.max(np.abs(full["omega_B"]))
    # 1/20 rad at the run's fastest turn, floored to whole 1 ms samples (43 ms in this 8 s run, 40 ms settled)
    assert h[csv.t[:-1] > 1.0].max() == pytest.approx(np.floor(1 / (outputs.SAMPLES_PER_TAU * w) / 1e-3) * 1e-3)
    p = analytic.get_case("B").params(analytic.PAPER)
    tau_slow = np.sort(1 / np.abs(np.linalg.eigvals(analytic.reduced_state_space(p).A).real))[2]
    budget = ((h.max() * w) ** 2 + (h.max() / tau_slow) ** 2) / 8 + outputs.MODE_ALIVE
    for s in COLUMNS[1:]:
        y = full[s]
        peak = np.max(np.abs(y))
        if peak == 0:                                                   # u_L of case B
            assert np.all(csv[s] == 0)
            continue
        err = np.max(np.abs(np.interp(full.t, csv.t, csv[s]) - y)) / peak
        assert err <= budget, (s, err, budget)


def test_csv_rate_must_divide_the_sample_rate():
    assert csv_stride(1e-3, 1000) == 1 and csv_stride(1e-3, 200) == 5 and csv_stride(1e-3, None) == 1
    with pytest.raises(CsvRateError, match=r"--csv-hz = 300 Hz .* 333\.333 Hz .* 250 Hz"):
        csv_stride(1e-3, 300)
    for bad in (0, -5, 2000, float("nan")):
        with pytest.raises(CsvRateError, match=r"must be in \(0, 1000\] Hz"):
            csv_stride(1e-3, bad)


@pytest.mark.parametrize("cmd", [["run-all"], ["compare", "--scenario", "fig9"], ["simulate", "--scenario", "fig9"]])
def test_bad_csv_hz_exits_2_before_running(tmp_path, capsys, cmd):
    from diffbot_mj.cli import main

    out = tmp_path / "out"
    assert main(cmd + ["--out", str(out), "--csv-hz", "300"]) == 2
    err = capsys.readouterr().err
    assert "--csv-hz = 300 Hz" in err and "333.333 Hz" in err and "250 Hz" in err
    assert not out.exists()


# ---------------------------------------------------------------- the report in a real browser

@pytest.mark.slow
def test_report_opens_in_a_headless_browser(fast_run):
    """Debian's chromium, driven by playwright: every image loads, no console error, every link resolves."""
    from browser import COLUMNS_JS, IMAGES_JS, WIDTHS_JS, open_page

    out, _ = fast_run
    with open_page(out / "report.html") as (page, errors, failed):
        images = page.evaluate(IMAGES_JS)
        links = page.evaluate("Array.from(document.querySelectorAll('a')).map(a => a.getAttribute('href'))")
        ids = set(page.evaluate("Array.from(document.querySelectorAll('[id]')).map(e => e.id)"))
        captions = page.evaluate("Array.from(document.querySelectorAll('figure')).map(f =>"
                                 " [f.querySelector('img').getAttribute('src'),"
                                 " (f.querySelector('figcaption') || {}).textContent || ''])")
        # every row of a table has its header's number of cells (a '|' in a cell makes no extra column)
        columns = page.evaluate(COLUMNS_JS)
        # every video decodes its first frame (readyState >= 2: HAVE_CURRENT_DATA)
        page.wait_for_function("Array.from(document.querySelectorAll('video')).every(v => v.readyState >= 2)",
                               timeout=60_000)
        videos = page.evaluate("Array.from(document.querySelectorAll('video')).map(v =>"
                               " [v.currentSrc, v.readyState, v.getAttribute('poster')])")
        # on a phone (390 px wide) nothing widens the page: wide tables scroll inside themselves
        page.set_viewport_size({"width": 390, "height": 844})
        widths = page.evaluate(WIDTHS_JS)
    assert not errors and not failed, (errors, failed)
    assert columns and all(len(set(rows)) == 1 for rows in columns), columns
    from diffbot_mj.mainjob import VIDEOS as _videos

    from diffbot_mj.mainjob import REAL_VIDEOS

    assert len(videos) == len(_videos) + len(REAL_VIDEOS) and all(v[1] >= 2 and v[2] for v in videos), videos
    assert widths[0] <= widths[1], f"the page is {widths[0]} px wide at {widths[1]} px"
    # per scenario: dynamics, trajectory, top-down frame and chase video; plus the normal loads of the two
    # real-physics runs in "Where the paper's model holds"
    from diffbot_mj.mainjob import VIDEOS

    # per scenario: dynamics, trajectory, top-down still, and a video poster for each video; plus the normal
    # loads of the two real-physics runs and the validity map in "Where the paper's model holds", and the
    # onset-against-stiffness plot of each three-way verdict that has a stiffness curve (fig9 with Drake)
    three_way = json.loads((out / "summary.json").read_text())["holds"]["three_way"]
    curves = sum(1 for v in three_way.values() if any(i.endswith(".png") for i in v.get("images", [])))
    # and the "Closed loop" section's step responses and square paths
    closed = ("closed_loop/steps.png", "closed_loop/square_paths.png")
    assert all(any(src.endswith(c) for src, _, _ in images) for c in closed), images
    assert len(images) == 3 * len(SCENARIOS) + len(VIDEOS) + 3 + curves + len(closed)
    assert all(ok and width > 0 for _, ok, width in images), [i for i in images if not i[2]]
    assert len(captions) == len(images) and all(len(c) > 40 for _, c in captions), captions
    for href in links:
        if href.startswith("#"):
            assert href[1:] in ids, href
        else:
            target = (out / href).resolve()
            assert target.is_relative_to(out.resolve()) and target.is_file(), href
    for need in ("diffbot-layout.json", "#open-in-foxglove", "fig9/run.mcap", "fig9/fig9_dynamics.svg",
                 "caseB/trajectory.csv", "summary.json"):
        assert need in links, need


def test_metrics_json_has_one_schema_from_compare_and_from_run_all(fast_run, tmp_path):
    """Both write what run_experiment judged: the same keys (events, physics, checks included), and checks
    whose failures are the listed failures."""
    from diffbot_mj.cli import main

    out, _ = fast_run
    assert main(["compare", "--scenario", "fig9", "--no-log", "--out", str(tmp_path / "c")]) == 0
    a = json.loads((out / "fig9" / "metrics.json").read_text())
    b = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert set(a) == set(b), set(a) ^ set(b)
    for m in (a, b):
        assert m["schema_version"] == 3 and m["physics"] == "paper" and "events" in m
        assert [c["message"] for c in m["checks"] if not c["passed"] and c["severity"] == "error"] == m["failures"]
        # the paper's assumptions, the run's own trust beyond them (no jump in B's path, the contacts carry the
        # robot, finite references), 6 signals and 4 points against the rigid model
        assert len(m["checks"]) == len(m["feasibility"]["findings"]) + 3 + 6 + 4
        assert m["status"] == "ok" and m["status_reason"] == "" and all(c["cause"] is None for c in m["checks"])
    # the fast mode's cases stop before they settle: their steady-state checks are shown, not judged
    case = json.loads((out / "caseA" / "metrics.json").read_text())
    steady = [c for c in case["checks"] if c["name"].startswith("steady state vs rigid model")]
    assert len(steady) == 6 and all(c["severity"] == "info" and "not judged" in c["message"] for c in steady)
