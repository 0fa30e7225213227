"""A MuJoCo run's MCAP, with both analytic models beside it: streamed while it simulates
(:func:`streaming_log`) or written after it (:func:`write_log`), through one opening.

The analytic trajectories are computed first (exact or DOP853, ~1 s); every
MuJoCo sample is then logged as soon as the runner records it, so a run killed
half-way leaves the chunks written so far (``diffbot recover``), and SIGINT or
SIGTERM finish the file (the CLI turns them into ``Interrupted``).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable
from pathlib import Path

import numpy as np

import analytic
from analytic import Params
from analytic.scenarios import Scenario

from analytic.conventions import DEFAULT_PHYSICS

from . import mcaplog
from .runner import ALL_COLUMNS


__all__ = ["Unwrap", "write_log", "model_xml", "StreamingLog", "streaming_log"]


def model_xml(p: Params, dt: float, integrator: str, motor: str, physics: str = DEFAULT_PHYSICS) -> str:
    from .robot import INTEGRATORS, build_spec

    s = build_spec(p, motor=motor, physics=physics)
    s.option.timestep = dt
    s.option.integrator = INTEGRATORS[integrator]
    return s.to_xml()


@dataclass
class StreamingLog:
    """A run's MCAP while MuJoCo runs.

    Attributes:
        on_chunk: ``f(k0, rows)`` for :func:`diffbot_mj.simulate_scenario`: each chunk of recorded
            samples as the runner records it, logged in one vectorised call.
        references: the analytic trajectories logged beside MuJoCo,
            ``{"paper": ..., "rigid": ...}`` (pass them on to :func:`diffbot_mj.compare`).
        logger: the :class:`mcaplog.RunLogger` (``end``, ``log``).
    """

    on_chunk: Callable[[int, np.ndarray], None]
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


def write_log(path: str | Path, res, sinks: tuple = ()) -> Path:
    """The MCAP of a finished experiment (a :class:`diffbot_mj.comparison.CompareResult` of a
    scenario), through the same opening as :func:`streaming_log`: the same channels, metadata
    and messages as if it had been streamed while it ran. Timestep, integrator, motor and
    physics are the run's own (its trajectory's ``meta``)."""
    meta = res.trajectory.meta
    dt, integrator, motor = meta["dt"], meta["integrator"], meta["motor"]
    physics = meta.get("physics", DEFAULT_PHYSICS)
    refs = res.references
    n = len(res.trajectory.t)
    cut = {m: analytic.Trajectory(refs[m].data[:n], refs[m].columns, refs[m].meta) for m in ("paper", "rigid")}
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    mj_cols = tuple(c for c in res.trajectory.columns if c != "t")
    with _open_log(path, res.scenario, res.params, dt, integrator, motor, physics, sinks, mj_cols, an_cols,
                   chunk_size=mcaplog.FINISHED_CHUNK_SIZE, chunk_span_s=mcaplog.FINISHED_CHUNK_SPAN_S) as log:
        log.log_trajectories({"mujoco": res.trajectory, **cut})
    return Path(path)


@contextmanager
def streaming_log(path: str | Path, sc: Scenario, params: Params, dt: float, integrator: str, motor: str,
                  physics: str = DEFAULT_PHYSICS, sinks: tuple = ()):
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
    mj_cols = tuple(c for c in ALL_COLUMNS if c != "t")
    ia = ALL_COLUMNS.index("alpha")
    n_ref = refs["paper"].data.shape[0]
    unwrap = Unwrap()
    with _open_log(path, sc, p, dt, integrator, motor, physics, sinks, mj_cols, an_cols) as log:
        slog = StreamingLog(None, refs, log)

        def on_chunk(k0: int, rows: np.ndarray) -> None:
            m = len(rows)
            if m == 0:
                return
            k = np.arange(k0, k0 + m)
            alpha = unwrap(rows[:, ia])
            kk = np.minimum(k, n_ref - 1)
            data = {"mujoco": {c: (alpha if c == "alpha" else rows[:, j + 1]) for j, c in enumerate(mj_cols)}}
            for name in ("paper", "rigid"):
                d = refs[name].data
                data[name] = {c: d[kk, j + 1] for j, c in enumerate(an_cols)}
            slog.last_t = (k0 + m - 1) * dt
            log.log_arrays(k * dt, data)

        slog.on_chunk = on_chunk
        yield slog


class Unwrap:
    """``np.unwrap`` of a signal given in consecutive pieces, bit for bit the unwrap of the whole
    (the runner unwraps the finished heading with ``np.unwrap`` over its finite samples; the
    streamed log must carry the same numbers as one written after the run)."""

    def __init__(self) -> None:
        self.last: float | None = None     # the last finite raw value
        self.correction = 0.0               # the running sum of np.unwrap's corrections

    def __call__(self, a: np.ndarray) -> np.ndarray:
        out = np.array(a, dtype=float)
        ok = np.isfinite(out)
        p = out[ok]
        if not len(p):
            return out
        seq = p if self.last is None else np.concatenate([[self.last], p])
        dd = np.diff(seq)
        # np.unwrap's own steps (period 2 pi, discontinuity pi)
        ddmod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
        ddmod[(ddmod == -np.pi) & (dd > 0)] = np.pi
        corr = ddmod - dd
        corr[np.abs(dd) < np.pi] = 0.0
        run = np.cumsum(np.concatenate([[self.correction], corr]))
        fixed = seq + (run if self.last is not None else np.concatenate([[0.0], run[1:]]))
        out[ok] = fixed[1:] if self.last is not None else fixed
        self.last = float(p[-1])
        self.correction = float(run[-1])
        return out
