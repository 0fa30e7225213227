"""Stream a MuJoCo run into DIR/run.mcap while it simulates (with both analytic models beside it).

The analytic trajectories are computed first (exact or DOP853, ~1 s); every
MuJoCo sample is then logged as soon as the runner records it, so a run killed
half-way leaves the chunks written so far (``diffbot recover``), and SIGINT or
SIGTERM finish the file (the logger's signal handlers).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path

import numpy as np

import analytic
from analytic import Params
from analytic.scenarios import Scenario

from . import mcaplog
from ._runner import ALL_COLUMNS


def _mjcf_xml(p: Params, dt: float, integrator: str, motor: str) -> str:
    from ._model import build_spec

    s = build_spec(p, motor=motor)
    s.option.timestep = dt
    return s.to_xml()


@contextmanager
def streaming_log(path: str | Path, sc: Scenario, params: Params, dt: float, integrator: str, motor: str):
    """Yield ``on_sample(k, row)`` for :func:`diffbot_mj.simulate_scenario`.

    ``on_sample.references`` holds the analytic trajectories it logs beside
    MuJoCo (pass them on to :func:`diffbot_mj.compare` as ``references``).

    Args:
        path: the .mcap file.
        sc: the scenario (a paper scenario, or a steady-state case's run).
        params: base parameters (the scenario's geometry is applied).
    """
    p = sc.params(params)
    refs = {m: analytic.simulate_scenario(sc, params, model=m, dt=dt) for m in ("paper", "rigid")}
    mj_cols = tuple(c for c in ALL_COLUMNS if c != "t")
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    ia = ALL_COLUMNS.index("alpha") - 1
    state = {"alpha": None}
    with mcaplog.RunLogger(path, params=p, scenario=sc.name, integrator=integrator, dt=dt,
                           mjcf_xml=_mjcf_xml(p, dt, integrator, motor), meta={"motor": motor}) as log:
        log.add_robot("mujoco", solid=True, columns=mj_cols, meta={"model": "mujoco", "motor": motor})
        for m in ("paper", "rigid"):
            log.add_robot(m, columns=an_cols, meta={"model": m})

        def on_sample(k: int, row: np.ndarray) -> None:
            vals = np.array(row[1:], dtype=float)
            a = vals[ia]
            if state["alpha"] is not None and math.isfinite(a):      # unwrap as it streams
                a = state["alpha"] + math.remainder(a - state["alpha"], 2 * math.pi)
                vals[ia] = a
            if math.isfinite(a):
                state["alpha"] = a
            kk = min(k, refs["paper"].data.shape[0] - 1)
            log.step(k * dt, {"mujoco": vals, "paper": refs["paper"].data[kk, 1:],
                              "rigid": refs["rigid"].data[kk, 1:]})

        on_sample.references = refs
        yield on_sample
