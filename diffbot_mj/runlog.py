"""A MuJoCo run's MCAP, with both analytic models beside it: streamed while it simulates
(:func:`streaming_log`) or written after it (:func:`write_log`), through one opening.

The analytic trajectories are computed first (exact or DOP853, ~1 s); every
MuJoCo sample is then logged as soon as the runner records it, so a run killed
half-way leaves the chunks written so far (``diffbot recover``), and SIGINT or
SIGTERM finish the file (the CLI turns them into ``Interrupted``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable
from pathlib import Path

import numpy as np

import analytic
from analytic import Params
from analytic.scenarios import Scenario

from . import mcaplog
from .runner import ALL_COLUMNS



__all__ = ["FINISHED_CHUNK_SIZE", "FINISHED_CHUNK_SPAN_S", "write_log", "model_xml", "StreamingLog", "streaming_log"]


def model_xml(p: Params, dt: float, integrator: str, motor: str, physics: str = "paper") -> str:
    from .robot import INTEGRATORS, build_spec

    s = build_spec(p, motor=motor, physics=physics)
    s.option.timestep = dt
    s.option.integrator = INTEGRATORS[integrator]
    return s.to_xml()


@dataclass
class StreamingLog:
    """A run's MCAP while MuJoCo runs.

    Attributes:
        on_sample: ``f(k, row)`` for :func:`diffbot_mj.simulate_scenario`.
        references: the analytic trajectories logged beside MuJoCo,
            ``{"paper": ..., "rigid": ...}`` (pass them on to :func:`diffbot_mj.compare`).
        logger: the :class:`mcaplog.RunLogger` (``end``, ``log``).
    """

    on_sample: Callable[[int, np.ndarray], None]
    references: dict
    logger: mcaplog.RunLogger
    last_t: float = 0.0

    def findings(self, failures: list[tuple[float | None, str]], status_reason: str | None = None,
                 findings: list[tuple[float | None, str]] = ()) -> None:
        """Put failed checks (ERROR) and findings (WARNING) on /log and mark the end.

        They are logged at the end of the run (the log's times only move forward),
        each naming the time it first happened.
        """
        for level, items in (("WARNING", findings), ("ERROR", failures)):
            for t_first, msg in items:
                at = "" if t_first is None else f" (first at t = {t_first:.6g} s)"
                self.logger.log(self.last_t, level, msg + at, name="checks" if level == "ERROR" else "findings")
        if failures:
            self.logger.end("failed", status_reason or failures[0][1])


#: chunking of a finished run's log: mcaplog.write_run's (measured on run-all's logs: 4 s chunks
#: instead of 1 s save 0.86 MB of 21 MB)
FINISHED_CHUNK_SIZE = 4 << 20
FINISHED_CHUNK_SPAN_S = 4.0


@contextmanager
def _open_log(path: str | Path, sc: Scenario, p: Params, dt: float, integrator: str, motor: str, physics: str,
              sinks: tuple = (), columns: tuple[str, ...] | None = None, analytic_columns: tuple[str, ...] = (),
              **chunking):
    """The one place a MuJoCo run's MCAP is opened: metadata, model.xml, the three robots.

    ``chunking``: ``chunk_size``, ``chunk_span_s`` of :class:`mcaplog.RunLogger` (a streamed run
    closes a chunk every simulated second, so a killed run loses at most that; a finished one
    is written in the larger chunks of :func:`mcaplog.write_run`, which compress better).
    """
    mj_cols = tuple(c for c in ALL_COLUMNS if c != "t") if columns is None else columns
    with mcaplog.RunLogger(path, params=p, scenario=sc.name, integrator=integrator, dt=dt,
                           mjcf_xml=model_xml(p, dt, integrator, motor, physics),
                           meta={"motor": motor, "physics": physics},
                           handle_signals=False, sinks=sinks, **chunking) as log:
        log.add_robot("mujoco", solid=True, columns=mj_cols, meta={"model": "mujoco", "motor": motor})
        for m in ("paper", "rigid"):
            log.add_robot(m, columns=analytic_columns, meta={"model": m})
        yield log


def write_log(path: str | Path, res, dt: float, integrator: str, motor: str, physics: str = "paper",
              sinks: tuple = ()) -> Path:
    """The MCAP of a finished experiment (a :class:`diffbot_mj.comparison.CompareResult` of a
    scenario), through the same opening as :func:`streaming_log`: the same channels, metadata
    and messages as if it had been streamed while it ran."""
    refs = res.references
    n = len(res.trajectory.t)
    cut = {m: analytic.Trajectory(refs[m].data[:n], refs[m].columns, refs[m].meta) for m in ("paper", "rigid")}
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    mj_cols = tuple(c for c in res.trajectory.columns if c != "t")
    with _open_log(path, res.scenario, res.params, dt, integrator, motor, physics, sinks, mj_cols, an_cols,
                   chunk_size=FINISHED_CHUNK_SIZE, chunk_span_s=FINISHED_CHUNK_SPAN_S) as log:
        log.log_trajectories({"mujoco": res.trajectory, **cut})
    return Path(path)


@contextmanager
def streaming_log(path: str | Path, sc: Scenario, params: Params, dt: float, integrator: str, motor: str,
                  physics: str = "paper", sinks: tuple = ()):
    """Yield a :class:`StreamingLog` for one MuJoCo run of ``sc`` (see the module doc).

    The file says how the run ended (``diffbot.run_end``): ``complete``;
    ``failed`` when :meth:`StreamingLog.findings` names failures or an error
    escapes; ``interrupted`` on SIGINT/SIGTERM (the CLI raises
    :class:`diffbot_mj.errors.Interrupted`; the logger installs no handlers).

    Args:
        path: the .mcap file.
        sc: the scenario (a paper scenario, or a steady-state case's run).
        params: base parameters (the scenario's geometry is applied).
        sinks: receivers of the same channels and messages besides the file
            (:class:`diffbot_mj.live.LiveSink`).
    """
    p = sc.params(params)
    refs = {m: analytic.simulate_scenario(sc, params, model=m, dt=dt) for m in ("paper", "rigid")}
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    ia = ALL_COLUMNS.index("alpha") - 1
    state = {"alpha": None}
    with _open_log(path, sc, p, dt, integrator, motor, physics, sinks, None, an_cols) as log:
        slog = StreamingLog(None, refs, log)

        def on_sample(k: int, row: np.ndarray) -> None:
            vals = np.array(row[1:], dtype=float)
            a = vals[ia]
            if state["alpha"] is not None and math.isfinite(a):      # unwrap as it streams
                a = state["alpha"] + math.remainder(a - state["alpha"], 2 * math.pi)
                vals[ia] = a
            if math.isfinite(a):
                state["alpha"] = a
            kk = min(k, refs["paper"].data.shape[0] - 1)
            slog.last_t = k * dt
            log.step(k * dt, {"mujoco": vals, "paper": refs["paper"].data[kk, 1:],
                              "rigid": refs["rigid"].data[kk, 1:]})

        slog.on_sample = on_sample
        yield slog
