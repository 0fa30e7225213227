"""The figures of the main job's section "Where the paper's model holds" (PNG and SVG each).

* :func:`plot_loads`: a real-physics run's normal loads of both wheels and the caster, MuJoCo's beside the
  rigid-body prediction's, and its tilt, the predicted events marked;
* :func:`plot_stiffness`: each simulator's converged first event against the contact stiffness scale, the
  rigid prediction as a line.

matplotlib is imported when a figure is drawn: the section's runs draw nothing.
"""

from __future__ import annotations

from pathlib import Path

from analytic import Params

__all__ = ["plot_loads", "plot_stiffness"]


def plot_loads(tr, pred, p: Params, path: Path, title: str) -> list[Path]:
    """``path.png`` and ``path.svg``: a real-physics run's normal loads and tilt, the prediction beside them.

    Args:
        tr: MuJoCo's run (its ``N_L``, ``N_P``, ``N_K`` [N] and ``tilt`` [rad] columns).
        pred: the rigid-body prediction of the same run (its ``normal`` (n, 3) [N] and ``events``), or None.
        p: the run's parameters.
        path: the figure's path without its suffix.
        title: the figure's title.

    Returns:
        The two files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, (col, name) in enumerate((("N_L", "left wheel"), ("N_P", "right wheel"), ("N_K", "caster"))):
        (line,) = ax[0].plot(tr.t, tr[col], lw=1.2, label=f"MuJoCo {name}")
        if pred is not None:
            ax[0].plot(pred.t, pred.normal[:, k], "--", color=line.get_color(), lw=1, label=f"predicted {name}")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set_ylabel("normal load [N]")
    ax[0].legend(fontsize=7, ncol=2)
    ax[1].plot(tr.t, tr["tilt"], color="tab:red", lw=1.2, label="MuJoCo tilt")
    ax[1].set_ylabel("tilt [rad]")
    ax[1].set_xlabel("t [s]")
    if pred is not None and pred.events:
        # events closer than 2 % of the time axis share one line and one label (they would print on top of
        # each other: fig9's lift-off and tip both at t = 0.018 s)
        span = max(float(tr.t[-1] - tr.t[0]), 1e-9)
        groups: list[list] = []
        for e in sorted(pred.events, key=lambda e: e.t):
            if groups and e.t - groups[-1][0].t <= 0.02 * span:
                groups[-1].append(e)
            else:
                groups.append([e])
        for g in groups:
            for a in ax:
                a.axvline(g[0].t, color="0.5", lw=0.6, ls=":")
            # one event a line (the lines of a rotated label stack sideways), kept out of the layout's bounds
            ax[1].annotate("\n".join([f"{e.kind} {e.contact}" for e in g] + [f"(pred., t = {g[0].t:.3g} s)"]),
                           (g[0].t, 0), fontsize=7, rotation=90, va="bottom", ha="left", in_layout=False)
    ax[1].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save_png_svg(fig, path)


def plot_stiffness(v: dict, path: Path) -> list[Path]:
    """``path.png`` and ``path.svg``: each simulator's converged first event against the stiffness scale.

    Args:
        v: the first event's verdict (:func:`diffbot_mj.experiment.event_verdict`: its ``stiffness_curve``,
            ``prediction``, ``scenario`` and ``label``).
        path: the figure's path without its suffix.

    Returns:
        The two files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for (sim, curve), mk in zip(v["stiffness_curve"].items(), ("o-", "s--")):
        xs = [c["scale"] for c in curve if c["event"]]
        ys = [c["event"]["t"] * 1e3 for c in curve if c["event"]]
        ax.plot(xs, ys, mk, label=sim)
        for c in curve:
            if c["event"] and not c["converged"]:
                ax.plot(c["scale"], c["event"]["t"] * 1e3, "x", color="k", ms=9)
    if v["prediction"]:
        ax.axhline(v["prediction"]["t"] * 1e3, color="tab:red", lw=1, label="rigid prediction")
    ax.set_xscale("log")
    ax.set_xlabel("contact stiffness / the law's (damping ratio kept)")
    ax.set_ylabel("first event onset [ms]")
    ax.set_title(f"{v['scenario']} (--physics real): first event against contact stiffness ({v['label']})",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save_png_svg(fig, path)


def _save_png_svg(fig, path: Path) -> list[Path]:
    """``path.png`` and ``path.svg`` of ``fig`` (110 dpi), the figure closed."""
    import matplotlib.pyplot as plt

    out = []
    for ext in ("png", "svg"):
        f = path.with_suffix(f".{ext}")
        fig.savefig(f, dpi=110)
        out.append(f)
    plt.close(fig)
    return out
