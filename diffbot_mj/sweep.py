"""Parameter sweeps on the native plugin with ``mujoco.rollout`` (several threads, no Python per step).

``diffbot sweep --scenario fig9 --grid R_z=0,0.1,0.2 --grid l_T=0,0.01,0.02 --out DIR``
runs one rollout per grid point (each point its own compiled model, since the
parameters are physical: masses, geometry, plugin configuration), from the
runner's settled rest state, with the scenario's piecewise-constant inputs, and
compares the final pose with both analytic models at the same point. Writes
``DIR/sweep.csv``, ``DIR/sweep.md`` (a table) and ``DIR/sweep.png`` (the final
distance of B from each analytic model over the grid).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

import analytic
from analytic import Params
from analytic.params import parse_assignments

from ._model import build_model
from ._runner import _controls, settle

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class SweepResult:
    names: tuple[str, ...]
    rows: list[dict]        # one per grid point: the parameters and the results
    seconds: float
    threads: int


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``["R_z=0,0.1", "l_T=0,0.02"]`` -> ``{"R_z": [0, 0.1], "l_T": [0, 0.02]}`` (names checked)."""
    grid: dict[str, list[float]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        if not sep or not values:
            raise ValueError(f"--grid {item!r}: expected name=v1,v2,... e.g. --grid R_z=0,0.1,0.2")
        vals = [parse_assignments([f"{name.strip()}={v}"])[name.strip()] for v in values.split(",")]
        grid[name.strip()] = vals
    if not grid:
        raise ValueError("a sweep needs at least one --grid name=v1,v2,...")
    return grid


def _yaw(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def sweep(scenario: str, grid: dict[str, list[float]], params: Params = analytic.PAPER, dt: float = 1e-3,
          integrator: str = "rk4", t_end: float | None = None, threads: int = 2, progress=sys.stderr) -> SweepResult:
    """Run the grid; see the module doc."""
    sc = analytic.get_scenario(scenario)
    T = sc.t_end if t_end is None else float(t_end)
    n = int(round(T / dt))
    names = tuple(grid)
    points = list(itertools.product(*(grid[k] for k in names)))
    models, inits, notes = [], [], []
    U, _ = _controls(analytic.scenarios.Scenario(sc.name, sc.u_L, sc.u_P, T, sc.l_L, sc.l_P, sc.alpha0), n, dt)
    for pt in points:
        p = sc.params(params).replace(**dict(zip(names, pt)))
        bm = build_model(p, dt=dt, integrator=integrator, motor="plugin")
        d = mujoco.MjData(bm.model)
        settle(bm, d, sc.alpha0, 0.5)
        s0 = np.empty(mujoco.mj_stateSize(bm.model, _STATE))
        mujoco.mj_getState(bm.model, d, s0, _STATE)
        models.append(bm.model)
        inits.append(s0)
        notes.append("; ".join(bm.notes))
    sizes = {len(s) for s in inits}
    if len(sizes) != 1:
        raise ValueError("grid points compile to models of different state sizes; sweep them separately")
    init = np.array(inits)
    ctrl = np.broadcast_to(U[:n], (len(points), n, 2)).copy()
    state = np.empty((len(points), n, init.shape[1]))
    t0 = time.perf_counter()
    # in batches, for a progress display; each batch is one multi-threaded rollout call
    batch = max(threads, min(len(points), 4 * threads))
    with rollout.Rollout(nthread=threads) as pool:
        datas = [mujoco.MjData(models[0]) for _ in range(threads)]
        for k in range(0, len(points), batch):
            sl = slice(k, min(k + batch, len(points)))
            pool.rollout(models[sl], datas, init[sl], ctrl[sl], state=state[sl])
            if progress is not None:
                done = sl.stop
                el = time.perf_counter() - t0
                progress.write(f"\r[{done}/{len(points)}] rollouts, {el:.1f} s" + ("\n" if done == len(points) else ""))
                progress.flush()
    seconds = time.perf_counter() - t0
    rows = []
    for i, pt in enumerate(points):
        m = models[i]
        p = sc.params(params).replace(**dict(zip(names, pt)))
        qpos = state[i, -1, 1:1 + m.nq]
        xB, yB, a = float(qpos[0]), float(qpos[1]), _yaw(qpos[3:7])
        row = dict(zip(names, pt))
        row.update({"x_B": xB, "y_B": yB, "alpha": a})
        for model in ("rigid", "paper"):
            ref = analytic.simulate(p, sc.u_L, sc.u_P, n * dt, dt=dt, model=model, alpha0=sc.alpha0)
            row[f"B_vs_{model}_m"] = float(math.hypot(xB - ref["x_B"][-1], yB - ref["y_B"][-1]))
            row[f"alpha_vs_{model}_rad"] = float(abs(math.remainder(a - ref["alpha"][-1], 2 * math.pi)))
        row["notes"] = notes[i]
        rows.append(row)
    return SweepResult(names, rows, seconds, threads)


def write(res: SweepResult, out: Path, title: str) -> list[Path]:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    cols = list(res.rows[0])
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        w.writerows(res.rows)
    num = [c for c in cols if c != "notes"]
    lines = [f"# {title}\n", f"{len(res.rows)} rollouts, {res.threads} thread(s), {res.seconds:.2f} s.\n",
             "| " + " | ".join(num) + " |", "|" + "---|" * len(num)]
    lines += ["| " + " | ".join(f"{r[c]:.6g}" for c in num) + " |" for r in res.rows]
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for a, model in zip(ax, ("rigid", "paper")):
        key = f"B_vs_{model}_m"
        if len(res.names) == 2:
            xs = sorted({r[res.names[0]] for r in res.rows})
            ys = sorted({r[res.names[1]] for r in res.rows})
            Z = np.full((len(ys), len(xs)), np.nan)
            for r in res.rows:
                Z[ys.index(r[res.names[1]]), xs.index(r[res.names[0]])] = r[key] * 1e3
            im = a.imshow(Z, origin="lower", aspect="auto", cmap="viridis",
                          extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
            a.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            a.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
            a.set_xlabel(res.names[0])
            a.set_ylabel(res.names[1])
            for (yy, xx), v in np.ndenumerate(Z):
                a.text(xx, yy, f"{v:.3g}", ha="center", va="center", color="w", fontsize=8)
            fig.colorbar(im, ax=a, label="mm")
        else:
            x = [r[res.names[0]] for r in res.rows]
            a.plot(x, [r[key] * 1e3 for r in res.rows], "o-")
            a.set_xlabel(res.names[0])
            a.set_ylabel("mm")
        a.set_title(f"final |B_MuJoCo - B_{model}|")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=110)
    plt.close(fig)
    return [out / "sweep.csv", out / "sweep.md", out / "sweep.png"]
