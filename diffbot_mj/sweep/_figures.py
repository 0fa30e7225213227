"""A sweep's figures, drawn from one pass over its rows (:class:`diffbot_mj.sweep._report.Summary`): ``sweep.png``
(the final pose's error against both analytic models) and the validity map ``validity.png`` /
``validity.svg``.

matplotlib is imported at the top: no process that runs points imports this module (a Ray worker imports
:mod:`diffbot_mj.sweep._worker`; the driver imports it only when it writes the report, so a sweep refused
before it runs does not pay for matplotlib).
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..outdir import write_atomic  # noqa: E402
from ._grid import SweepSpec  # noqa: E402
from ._report import MAP_LABELS, Summary, boundaries  # noqa: E402

__all__ = ["MAP_NAMES", "write_figures", "write_error_figure", "write_validity_map"]

MAP_NAMES = ("validity.png", "validity.svg")


def write_figures(out: Path, spec: SweepSpec, summ: Summary, title: str) -> list[Path]:
    """``sweep.png`` and, for a grid of one or two names, the validity map: the files written.

    Args:
        out: the sweep's folder.
        spec: the sweep.
        summ: the rows' summary.
        title: the figures' title.

    Returns:
        The files written.
    """
    return [write_error_figure(out, spec, summ, title), *write_validity_map(out, spec, summ, title)]


def write_error_figure(out: Path, spec: SweepSpec, summ: Summary, title: str) -> Path:
    """``sweep.png``: the final |B_MuJoCo - B_model| against both models over the grid.

    A heat map of a 2-name grid, else points over the first name; not-ok points are blank, never numbers.

    Args:
        out: the sweep's folder.
        spec: the sweep.
        summ: the rows' summary.
        title: the figure's title.

    Returns:
        The file written.
    """
    names = spec.names
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for a, model in zip(ax, ("rigid", "paper")):
        val = np.frombuffer(summ.vals[model], dtype=float) * 1e3
        if len(names) == 2:
            xs, ys = list(dict(spec.grid)[names[0]]), list(dict(spec.grid)[names[1]])
            Z = np.asarray(val, float).reshape(len(xs), len(ys)).T
            im = a.imshow(Z, origin="lower", aspect="auto", cmap="viridis",
                          extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
            if len(xs) * len(ys) <= 100:
                a.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
                a.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
                for (yy, xx), v in np.ndenumerate(Z):
                    a.text(xx, yy, "not ok" if np.isnan(v) else f"{v:.3g}", ha="center", va="center", color="w",
                           fontsize=8)
            a.set_xlabel(names[0])
            a.set_ylabel(names[1])
            fig.colorbar(im, ax=a, label="mm")
        else:
            x0 = np.asarray(dict(spec.grid)[names[0]])
            x = x0[(np.arange(summ.n) // (spec.n_points // len(x0))) % len(x0)]
            a.plot(x, val, "o", ms=3)
            a.set_xlabel(names[0] + ("" if len(names) == 1 else " (all other grid values)"))
            a.set_ylabel("mm")
        a.set_title(f"final |B_MuJoCo - B_{model}| (blank: not ok)")
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_atomic(out / "sweep.png", buf.getvalue())


def write_validity_map(out: Path, spec: SweepSpec, summ: Summary, title: str) -> list[Path]:
    """``validity.png`` and ``validity.svg``: max_rel_error_vs_rigid (log scale) with the predicted boundary.

    A 2-parameter grid is a heat map (grey: not ok), the cells the prediction calls not
    valid hatched and the boundary between predicted valid and not valid drawn in red,
    the cells where MuJoCo's own contacts show an event marked x; a 1-parameter grid is a
    line plot with the same marks. Where the sweep ran the three-way verdict (``verdict``), each point is
    lettered with its label (:data:`MAP_LABELS`). Other grids get no map (returns []).

    Args:
        out: the sweep's folder.
        spec: the sweep.
        summ: the rows' summary.
        title: the figure's title.

    Returns:
        The files written.
    """
    names = spec.names
    if len(names) not in (1, 2):
        return []
    err = np.frombuffer(summ.vals["err"], dtype=float)
    pred = np.frombuffer(summ.codes["predicted"], dtype=np.int8)
    em = np.frombuffer(summ.codes["emergent"], dtype=np.int8)
    lab = np.frombuffer(summ.labels, dtype=np.int8)
    letters = [c for _, c in MAP_LABELS]
    pos = err[np.isfinite(err) & (err > 0)]
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    handles = [Line2D([], [], color="red", lw=2.5, label="predicted boundary (valid | event)"),
               Patch(facecolor="none", edgecolor="red", hatch="//", label="predicted: not valid"),
               Line2D([], [], color="k", marker="x", ls="none", ms=8, label="MuJoCo: not valid")]
    if len(names) == 2:
        xs, ys = list(dict(spec.grid)[names[0]]), list(dict(spec.grid)[names[1]])
        nx, ny = len(xs), len(ys)
        Z = err.reshape(nx, ny).T
        P = pred.reshape(nx, ny).T
        E = em.reshape(nx, ny).T
        L = lab.reshape(nx, ny).T
        norm = LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.0001)) if pos.size else None
        cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
        im = ax.pcolormesh(np.arange(nx + 1) - 0.5, np.arange(ny + 1) - 0.5, np.ma.masked_invalid(Z),
                           norm=norm, cmap=cmap)
        fig.colorbar(im, ax=ax, label="max |MuJoCo - rigid| / peak |rigid| (log)")
        for (j, i), c in np.ndenumerate(P):
            if c > 0:
                ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="//", edgecolor="red",
                                           lw=0))
            if E[j, i] > 0:
                ax.plot(i, j, "kx", ms=8)
            if L[j, i] >= 0:
                ax.text(i, j + 0.3, letters[L[j, i]], ha="center", va="center", fontsize=9, fontweight="bold",
                        color="black", bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
            if i + 1 < nx and c >= 0 and P[j, i + 1] >= 0 and (c == 0) != (P[j, i + 1] == 0):
                ax.plot([i + 0.5, i + 0.5], [j - 0.5, j + 0.5], color="red", lw=2.5)
            if j + 1 < ny and c >= 0 and P[j + 1, i] >= 0 and (c == 0) != (P[j + 1, i] == 0):
                ax.plot([i - 0.5, i + 0.5], [j + 0.5, j + 0.5], color="red", lw=2.5)
        step_x, step_y = max(1, nx // 12), max(1, ny // 12)
        ax.set_xticks(range(0, nx, step_x), [f"{v:g}" for v in xs[::step_x]])
        ax.set_yticks(range(0, ny, step_y), [f"{v:g}" for v in ys[::step_y]])
        ax.set_xlim(-0.5, nx - 0.5)
        ax.set_ylim(-0.5, ny - 0.5)
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        handles.append(Patch(facecolor="0.8", label="not ok (no result)"))
    else:
        x = np.asarray(spec.grid[0][1], float)
        ok = np.isfinite(err) & (err > 0)
        ax.plot(x[ok], err[ok], "o-", color="C0", ms=4, label="max rel. error vs rigid")
        # a grid cell reaches halfway to its neighbours
        mid = 0.5 * (x[1:] + x[:-1])
        lo = np.concatenate([[x[0] - (mid[0] - x[0]) if len(x) > 1 else x[0] - 0.5], mid])
        hi = np.concatenate([mid, [x[-1] + (x[-1] - mid[-1]) if len(x) > 1 else x[-1] + 0.5]])
        for k in range(len(x)):
            if pred[k] > 0:
                ax.axvspan(lo[k], hi[k], facecolor="none", edgecolor="red", hatch="//", lw=0)
            if em[k] > 0 and ok[k]:
                ax.plot(x[k], err[k], "kx", ms=8)
            if lab[k] >= 0 and ok[k]:
                ax.annotate(letters[lab[k]], (x[k], err[k]), xytext=(0, 9), textcoords="offset points", ha="center",
                            fontsize=9, fontweight="bold")
        for x0, x1, _, _ in boundaries(list(x), pred):
            ax.axvline(0.5 * (x0 + x1), color="red", lw=2.5)
        if pos.size:
            ax.set_yscale("log")
        ax.set_xlabel(names[0])
        ax.set_ylabel("max |MuJoCo - rigid| / peak |rigid|")
        handles.insert(0, Line2D([], [], color="C0", marker="o", label="max rel. error vs rigid"))
    used = sorted({int(c) for c in lab if c >= 0})
    if used:
        handles.append(Line2D([], [], ls="none", label="label (MuJoCo, Drake, prediction): "
                              + ", ".join(f"{MAP_LABELS[c][1]} {MAP_LABELS[c][0]}" for c in used)))
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.85)
    ax.set_title("validity map: MuJoCo against the rigid-body model", fontsize=10)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    paths = []
    for name, fmt in zip(MAP_NAMES, ("png", "svg")):
        buf = io.BytesIO()
        # an SVG carries its creation date and random element ids unless told not to: equal sweeps, equal files
        with matplotlib.rc_context({"svg.hashsalt": "diffbot-sweep-validity"}):
            fig.savefig(buf, format=fmt, dpi=110, metadata={"Date": None} if fmt == "svg" else None)
        paths.append(write_atomic(out / name, buf.getvalue()))
    plt.close(fig)
    return paths
