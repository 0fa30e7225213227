"""The paper's Figs. 8-11 redrawn: MuJoCo and the analytic models overlaid, with an error panel."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from analytic import Params, Trajectory  # noqa: E402
from analytic.conventions import SIGNALS  # noqa: E402


__all__ = ["STYLE", "BUCKETS", "lod", "plot_dynamics", "plot_trajectory"]


STYLE = {
    "mujoco": dict(color="black", lw=1.6, ls="-", label="MuJoCo"),
    "rigid": dict(color="tab:blue", lw=1.2, ls="--", label="rigid body (analytic)"),
    "paper": dict(color="tab:orange", lw=1.2, ls=":", label="paper (analytic)"),
}


#: a plotted time series keeps at most this many buckets, each drawn by its minimum and maximum: an
#: 80,000-sample run (fig10 at 1 ms) is drawn with 8,000 points, every peak and trough kept, the
#: picture unchanged at the figures' size (1320 px wide) and the time spent in matplotlib cut ~10x
BUCKETS = 2000


def lod(t: np.ndarray, y: np.ndarray, buckets: int = BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to the minimum and the maximum of each of ``buckets`` equal index ranges, in time order.

    Args:
        t, y: (n,) samples.
        buckets: the number of index ranges.

    Returns:
        (m,) times and values, m <= 2 * buckets + 1; the input itself when it is short.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(t)
    if n <= 2 * buckets + 1:
        return t, y
    k = n // buckets
    m = k * buckets
    yb = y[:m].reshape(buckets, k)
    if not np.all(np.isfinite(yb)):
        return t, y                      # gaps (NaN): draw them as they are
    base = np.arange(buckets) * k
    i_min = base + np.argmin(yb, axis=1)
    i_max = base + np.argmax(yb, axis=1)
    idx = np.sort(np.concatenate([i_min, i_max, np.arange(m, n)]))
    idx = np.unique(np.concatenate([[0], idx]))
    return t[idx], y[idx]


def _stride_xy(x: np.ndarray, y: np.ndarray, points: int = 4 * BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """A planar trace thinned to about ``points`` points (first and last kept)."""
    n = len(x)
    if n <= points:
        return x, y
    idx = np.unique(np.concatenate([np.arange(0, n, n // points), [n - 1]]))
    return x[idx], y[idx]


def _style(name: str) -> dict:
    return STYLE.get(name, dict(lw=1.0, label=name))


def _save(fig, stem: Path) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=110)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths


def plot_dynamics(runs: dict[str, Trajectory], p: Params, stem: Path, title: str) -> list[Path]:
    """Inputs (V), currents, motor speeds, v_B, omega_B; and MuJoCo minus each analytic model.

    Args:
        runs: model name -> trajectory on the same time grid (any subset of mujoco, rigid, paper).
        p: the parameters (U_0 for the voltages).
        stem: output path without suffix; writes .png and .svg.
        title: the figure's title.

    Returns:
        The two files written, ``[stem.png, stem.svg]``.
    """
    ref = "mujoco" if "mujoco" in runs else next(iter(runs))
    others = [k for k in runs if k != ref]
    fig, ax = plt.subplots(3, 2, figsize=(12, 9.5), sharex=True)
    tr0 = runs[ref]
    ax[0, 0].plot(*lod(tr0.t, p.U_0 * tr0["u_L"]), color="tab:green", label="U_L = u_L U_0")
    ax[0, 0].plot(*lod(tr0.t, p.U_0 * tr0["u_P"]), color="tab:red", ls="--", label="U_P = u_P U_0")
    ax[0, 0].set_ylabel("supply voltage [V]")
    ax[0, 0].legend(loc="best", fontsize=8)
    for name, tr in runs.items():
        st = _style(name)
        for sig, a, side in (("i_L", ax[0, 1], "L"), ("i_P", ax[0, 1], "P"), ("omega_L", ax[1, 0], "L"),
                             ("omega_P", ax[1, 0], "P")):
            a.plot(*lod(tr.t, tr[sig]), color=st.get("color"), lw=st["lw"],
                   ls=st.get("ls", "-") if side == "L" else "-.", label=f"{st['label']} {sig}")
        ax[1, 1].plot(*lod(tr.t, tr["v_B"]), color=st.get("color"), lw=st["lw"], ls=st.get("ls", "-"),
                      label=st["label"])
        ax[2, 0].plot(*lod(tr.t, tr["omega_B"]), color=st.get("color"), lw=st["lw"], ls=st.get("ls", "-"),
                      label=st["label"])
    ax[0, 1].set_ylabel("current [A]")
    ax[1, 0].set_ylabel("motor speed [rad/s]")
    ax[1, 1].set_ylabel("v_B [m/s]")
    ax[2, 0].set_ylabel("omega_B [rad/s]")
    for a in (ax[0, 1], ax[1, 0]):
        a.legend(loc="best", fontsize=7, ncol=2)
    ax[1, 1].legend(loc="best", fontsize=8)
    ea = ax[2, 1]
    if others:
        # one colour per signal, one line style per model: every line its own (colour, style), and each
        # labelled at its right end instead of a legend of twelve near-identical entries
        colours = dict(zip(SIGNALS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
                                           "tab:brown")))
        styles = ("-", "--", ":", "-.")
        ends = []
        for j, o in enumerate(others):
            for sig in SIGNALS:
                d = np.abs(runs[ref][sig] - runs[o][sig])
                peak = max(np.max(np.abs(runs[o][sig])), 1e-12)
                y = np.maximum(d / peak, 1e-12)
                ea.semilogy(*lod(tr0.t, y), ls=styles[j % len(styles)], lw=1.0, color=colours[sig])
                ends.append((float(np.log10(y[-1])), f"{sig} vs {o}", colours[sig]))
        # a log scale: the gap to the paper model (~1e-3) and the agreement with the
        # rigid model (~1e-6) are both visible
        ea.set_ylim(1e-10, None)
        lo, hi = np.log10(ea.get_ylim())
        gap = (hi - lo) / 24          # labels at least this far apart (decades), top to bottom in order
        placed: list[float] = []
        t0, span = float(tr0.t[0]), float(tr0.t[-1] - tr0.t[0]) or 1.0
        ea.set_xlim(t0, t0 + 1.32 * span)       # room on the right for the labels, inside the panel
        for y_end, text, colour in sorted(ends, reverse=True):
            y = min(max(y_end, lo + gap / 2), hi - gap / 2)
            if placed and placed[-1] - y < gap:
                y = placed[-1] - gap
            placed.append(y)
            ea.annotate(text, (tr0.t[-1], 10 ** y_end), xytext=(t0 + 1.04 * span, 10 ** y), textcoords="data",
                        fontsize=6, color=colour, va="center",
                        arrowprops=dict(arrowstyle="-", color=colour, lw=0.5, alpha=0.7))
        ea.set_ylabel(f"|{ref} - model| / peak   (" + ", ".join(
            f"{o}: {styles[j % len(styles)]}" for j, o in enumerate(others)) + ")")
    else:
        ea.set_visible(False)
    for a in ax[-1]:
        a.set_xlabel("t [s]")
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, stem)


def plot_trajectory(runs: dict[str, Trajectory], stem: Path, title: str) -> list[Path]:
    """Wheel (L, P) and caster (K) traces and the CoG trace (red), start and final triangles L-P-K.

    Args:
        runs: model name -> trajectory (any subset of mujoco, rigid, paper), with the contact points' columns
            ``x_L`` ... ``y_K`` [m] (and ``x_T``, ``y_T`` where it has them).
        stem: output path without suffix; writes .png and .svg.
        title: the figure's title.

    Returns:
        The two files written, ``[stem.png, stem.svg]``.
    """
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    for name, tr in runs.items():
        st = _style(name)
        c, lw, ls = st.get("color", "gray"), st["lw"], st.get("ls", "-")
        for pt, a in (("L", 1.0), ("P", 1.0), ("K", 0.5)):
            ax.plot(*_stride_xy(tr[f"x_{pt}"], tr[f"y_{pt}"]), color=c, lw=lw, ls=ls, alpha=a,
                    label=f"{st['label']}: wheels, caster" if pt == "L" else None)
        if "x_T" in tr:
            ax.plot(*_stride_xy(tr["x_T"], tr["y_T"]), color="red", lw=lw, ls=ls, alpha=0.8 if name == "mujoco" else 0.5,
                    label=f"{st['label']}: CoG" if name in ("mujoco", "rigid") else None)
        for k in (0, -1):
            tri = np.array([[tr[f"x_{q}"][k], tr[f"y_{q}"][k]] for q in "LPKL"])
            ax.plot(tri[:, 0], tri[:, 1], color=c, lw=0.8, ls=ls)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, stem)
