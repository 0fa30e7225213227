"""What a sweep's rows add up to: one pass over them (:class:`Summary`: counts, the first not-ok points, the
plotted columns), the sweep's outcome, and ``sweep.md`` (the validity map's summary and the rows' table).
The figures drawn from the same summary are :mod:`diffbot_mj.sweep._figures`'.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._files import CSV_NAME
from ._grid import SweepSpec
from ._point import RESULT_COLUMNS, STATUSES, VALIDITY_COLUMNS, VERDICTS
from ..outdir import write_atomic

__all__ = ["MAP_LABELS", "NOT_OK_KEPT", "MD_ROWS", "SweepOutcome", "Summary", "summarise", "boundaries",
           "validity_lines", "write_markdown"]

#: the three-way labels (``verdict`` column, diffbot_mj.experiment.LABELS and "tips at rest") as the validity map
#: letters them
MAP_LABELS = (("physics", "P"), ("contact-dependent", "C"), ("model-disagrees", "M"), ("simulators-disagree", "S"),
              ("unresolved", "U"), ("tips at rest", "T"))
NOT_OK_KEPT = 1000      # not-ok points listed in the manifest and sweep.md; all of them are in sweep.csv
MD_ROWS = 1000          # a longer table is for sweep.csv, not a page


@dataclass
class SweepOutcome:
    """What a sweep did. ``rows`` only when kept in memory (see :func:`diffbot_mj.sweep.run_in_memory`).

    Attributes:
        n_points: points of the grid.
        counts: ``{status: points}``.
        not_ok: ``(index, status, reason)`` of the points not ok, the first ``NOT_OK_KEPT`` of them.
        seconds: wall time of the sweep [s].
        engine: the engine's name (``threads``, ``ray``).
        startup_s: the engine's start-up time [s].
        computed: points computed by this call (the rest were on disk).
        resumed_from: points on disk when a resumed sweep started.
        already_complete: a resumed sweep found every point done.
        rows: the points' rows in grid order (in memory only).
        n_not_ok: points not ok (all of them; ``not_ok`` keeps the first ``NOT_OK_KEPT``).
        throughput: the map's MuJoCo stepping against the plugin's own rollout rate (sweep._cost.Throughput);
            None when no point was computed or point 0's robot could not be built.
    """

    n_points: int
    counts: dict[str, int]
    not_ok: list[tuple[int, str, str]]          # (index, status, reason)
    seconds: float
    engine: str
    startup_s: float = 0.0
    computed: int = 0                           # points computed by this call (the rest were on disk)
    resumed_from: int = 0
    already_complete: bool = False
    rows: list[dict] = field(default_factory=list)
    n_not_ok: int = 0                           # not_ok keeps the first NOT_OK_KEPT of them
    #: the map's MuJoCo stepping against the plugin's own rollout rate (sweep._cost.Throughput); None when no
    #: point was computed or point 0's robot could not be built
    throughput: object = None

    @property
    def ok(self) -> bool:
        return self.n_not_ok == 0

    def summary(self) -> str:
        c = ", ".join(f"{self.counts.get(s, 0)} {s}" for s in STATUSES if self.counts.get(s, 0))
        return f"{self.n_points} point(s): {c}"

    def failure(self) -> str:
        shown = "; ".join(f"point {i} {s} ({r})" for i, s, r in self.not_ok[:10])
        more = f"; and {self.n_not_ok - 10} more (see sweep.csv)" if self.n_not_ok > 10 else ""
        return f"{self.n_not_ok} of {self.n_points} point(s) not ok: {shown}{more}"


class Summary:
    """One pass over the rows: counts, the first not-ok points and rows, the plotted columns.

    Memory: 27 bytes per point (three plotted columns, two verdict codes, the label) plus at most
    MD_ROWS + NOT_OK_KEPT rows.

    Args:
        rows: the rows in grid order, as :func:`diffbot_mj.sweep._files.iter_rows` yields them (read once).
    """

    def __init__(self, rows: Iterator[dict]):
        from array import array

        from ..events import onset_tolerance

        self.counts = {s: 0 for s in STATUSES}
        self.not_ok: list[tuple[int, str, str]] = []
        self.n_not_ok = 0
        self.head: list[dict] = []
        self.vals = {"rigid": array("d"), "paper": array("d"), "err": array("d")}
        # verdict codes: -1 none (not ok, or no prediction), else the index in VERDICTS
        self.codes = {"predicted": array("b"), "emergent": array("b")}
        # the three-way label: -1 none, else the index in MAP_LABELS
        self.labels = array("b")
        names = [n for n, _ in MAP_LABELS]
        # points whose first events are of the same kind on both sides, and those timed apart
        self.n_timed, self.n_late, self.late = 0, 0, []
        self.n = 0
        for r in rows:
            self.n += 1
            self.counts[r["status"]] = self.counts.get(r["status"], 0) + 1
            if r["status"] != "ok":
                self.n_not_ok += 1
                if len(self.not_ok) < NOT_OK_KEPT:
                    self.not_ok.append((r["index"], r["status"], r["status_reason"]))
            if len(self.head) < MD_ROWS:
                self.head.append(r)
            for m in ("rigid", "paper"):
                v = r[f"B_vs_{m}_m"]
                self.vals[m].append(math.nan if v is None else v)
            v = r.get("max_rel_error_vs_rigid")
            self.vals["err"].append(math.nan if v is None else v)
            for k, a in self.codes.items():
                a.append(VERDICTS.index(r[k]) if r.get(k) in VERDICTS else -1)
            self.labels.append(names.index(r["verdict"]) if r.get("verdict") in names else -1)
            tp, tm = r.get("first_event_t_predicted"), r.get("first_event_t_mujoco")
            if tp is not None and tm is not None and r.get("predicted") == r.get("emergent"):
                self.n_timed += 1
                if abs(tm - tp) > onset_tolerance(tp):
                    self.n_late += 1
                    if len(self.late) < 20:
                        self.late.append((r["index"], tp, tm))

    def outcome(self, n_points: int, seconds: float, engine: str) -> SweepOutcome:
        return SweepOutcome(n_points, dict(self.counts), list(self.not_ok), seconds, engine, n_not_ok=self.n_not_ok)


def summarise(rows: Iterator[dict]) -> Summary:
    """One pass over ``rows``: what :func:`write_markdown` and :mod:`diffbot_mj.sweep._figures` draw.

    Args:
        rows: dicts as :func:`diffbot_mj.sweep._files.iter_rows` yields them.

    Returns:
        The summary.
    """
    return Summary(rows)


def boundaries(values, codes) -> list[tuple[float, float, str, str]]:
    """(a, b, left, right): neighbouring grid values a < b whose verdicts differ (1-parameter grids).

    Args:
        values: the grid's values, ascending.
        codes: each point's verdict code (the index in :data:`VERDICTS`; -1: none).

    Returns:
        (a, b, the verdict at a, the verdict at b) for each neighbouring pair where one verdict is ``valid`` and
        the other is not (a pair with no verdict on one side is skipped).
    """
    out = []
    for k in range(len(values) - 1):
        c0, c1 = int(codes[k]), int(codes[k + 1])
        if c0 >= 0 and c1 >= 0 and (c0 == 0) != (c1 == 0):
            out.append((values[k], values[k + 1], VERDICTS[c0], VERDICTS[c1]))
    return out


def validity_lines(spec: SweepSpec, summ: Summary) -> list[str]:
    """The validity map's summary for sweep.md: agreement counts, and the boundaries of a 1-parameter grid.

    Args:
        spec: the sweep.
        summ: the rows' summary.

    Returns:
        The section's Markdown lines.
    """
    pred = np.frombuffer(summ.codes["predicted"], dtype=np.int8)
    em = np.frombuffer(summ.codes["emergent"], dtype=np.int8)
    have = em >= 0
    both = have & (pred >= 0)
    agree = both & (pred == em)
    lines = [f"## Where the {spec.physics}-physics model holds\n",
             f"Predicted (rigid-body loads and friction demand) and emergent (MuJoCo's own contact forces) "
             f"first-event verdicts agree at {int(agree.sum())} of {int(both.sum())} ok point(s) with a "
             f"prediction; {int((have & (pred < 0)).sum())} ok point(s) have no prediction (reason in notes).\n"]
    bad = np.flatnonzero(both & (pred != em))
    if bad.size:
        lines.append("They differ at point(s) " + ", ".join(
            f"{i} ({', '.join(f'{n}={v:g}' for n, v in zip(spec.names, spec.point(int(i))))}: predicted "
            f"{VERDICTS[pred[i]]}, MuJoCo {VERDICTS[em[i]]})" for i in bad[:20])
            + (f" and {bad.size - 20} more" if bad.size > 20 else "") + ".\n")
    if summ.n_timed:
        lines.append(f"Where both sides see the same first event, its onsets agree within max(5 ms, 2 %) at "
                     f"{summ.n_timed - summ.n_late} of {summ.n_timed} point(s)"
                     + ("; apart at " + ", ".join(f"point {i} (predicted {tp:.4g} s, MuJoCo {tm:.4g} s)"
                                                  for i, tp, tm in summ.late)
                        + (f" and {summ.n_late - len(summ.late)} more" if summ.n_late > len(summ.late) else "")
                        if summ.n_late else "") + ".\n")
    if len(spec.names) == 1:
        vals = list(spec.grid[0][1])
        for who, codes in (("predicted", pred), ("MuJoCo", em)):
            b = boundaries(vals, codes)
            lines.append(f"{who}: " + ("; ".join(f"{l} at {spec.names[0]} = {x0:g}, {r} at {x1:g}"
                                                  for x0, x1, l, r in b) or "no boundary inside the grid") + ".")
        lines.append("")
    return lines


def write_markdown(out: Path, spec: SweepSpec, summ: Summary, title: str, oc: SweepOutcome) -> Path:
    """``sweep.md`` from one pass over ``sweep.csv`` (:func:`summarise`); not-ok points are blank, never numbers.

    Args:
        out: the sweep's folder.
        spec: the sweep.
        summ: the rows' summary.
        title: the page's title.
        oc: the sweep's outcome (its counts, engine, time and not-ok points).

    Returns:
        The file written.
    """
    names = spec.names
    num = [*names, "status", *RESULT_COLUMNS, *VALIDITY_COLUMNS]
    lines = [f"# {title}\n", f"{oc.summary()}; {oc.engine} engine; {oc.seconds:.2f} s of rollouts"
             + (f" (resumed at point {oc.resumed_from})" if oc.resumed_from else "") + ".\n"]
    lines += validity_lines(spec, summ)
    rows = summ.head
    if oc.not_ok:
        lines += [f"## Points that are not results ({oc.n_not_ok}"
                  + (f", the first {len(oc.not_ok)} listed" if oc.n_not_ok > len(oc.not_ok) else "") + ")\n", "| index | " + " | ".join(names) + " | status | reason |",
                  "|" + "---|" * (len(names) + 3)]
        lines += [f"| {i} | " + " | ".join(f"{v:.6g}" for v in spec.point(i)) + f" | {s} | {r.replace('|', '/')} |"
                  for i, s, r in oc.not_ok[:MD_ROWS]]
        lines.append("")

    def cell(r, c):
        v = r[c]
        return "" if v is None else (v if isinstance(v, str) else f"{v:.6g}")

    lines += ["## Results\n", "| " + " | ".join(num) + " |", "|" + "---|" * len(num)]
    lines += ["| " + " | ".join(cell(r, c) for c in num) + " |" for r in rows]
    if summ.n > len(rows):
        lines.append(f"\n({summ.n - len(rows)} more rows in {CSV_NAME}.)")
    return write_atomic(out / "sweep.md", "\n".join(lines) + "\n")
