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

from .. import mcaplog
from ..simulation import ALL_COLUMNS
from ..robot import INTEGRATORS, build_spec


__all__ = ["Unwrap", "write_log", "model_xml", "StreamingLog", "streaming_log", "LogEntry", "start_entry",
           "check_entries", "compare_entries", "log_entries"]


def model_xml(p: Params, dt: float, integrator: str, motor: str, physics: str = DEFAULT_PHYSICS) -> str:
    """The MJCF text of the robot MuJoCo runs: its spec at ``dt`` with ``integrator``.

    Args:
        p: the run's parameters.
        dt: the timestep [s].
        integrator: a name of :data:`diffbot_mj.robot.INTEGRATORS` (``rk4``, ``implicitfast``, ...).
        motor: the motor model (``plugin``, ``callback``, ``builtin``).
        physics: ``paper`` or ``real``.

    Returns:
        The XML text.
    """
    s = build_spec(p, motor=motor, physics=physics)
    s.option.timestep = dt
    s.option.integrator = INTEGRATORS[integrator]
    return s.to_xml()


@dataclass(frozen=True)
class LogEntry:
    """One line of the run's ``/log`` (Foxglove's Log panel).

    Attributes:
        t_s: when it first happened [s of simulated time]; None: a statement about the whole run
            (a check that held, the verdict), logged at the run's end.
        level: ``INFO`` (the start, a check that held, an event, a passing verdict), ``WARNING`` (a
            finding: a broken assumption that does not fail the run), ``ERROR`` (a failed check).
        name: the source shown beside it: ``run``, ``checks``, ``findings``, ``events``, ``verdict``.
        message: the text.
    """

    t_s: float | None
    level: str
    name: str
    message: str

    def __post_init__(self) -> None:
        if self.level not in ("DEBUG", "INFO", "WARNING", "ERROR", "FATAL"):
            raise ValueError(f"LogEntry.level = {self.level!r}: must be DEBUG, INFO, WARNING, ERROR or FATAL")
        if self.t_s is not None and not (np.isfinite(self.t_s) and self.t_s >= 0):
            raise ValueError(f"LogEntry.t_s = {self.t_s!r} s: must be None or finite and >= 0")


#: the order of the log's sources within one instant
_ORDER = {"run": 0, "checks": 1, "findings": 2, "events": 3, "verdict": 4}


def _num(x) -> str:
    if x is None:
        return "none"
    if isinstance(x, str):
        return x
    return f"{float(x):.4g}"


def _at(t) -> str:
    return "none" if t is None else f"t = {float(t):.4g} s"


def start_entry(sc: Scenario, dt: float, integrator: str, motor: str, physics: str,
                others: tuple[str, ...] = ("paper", "rigid")) -> LogEntry:
    """The run's first line: what runs, on what settings, against what.

    Args:
        sc: the scenario (its name, figure and length).
        dt: the timestep [s].
        integrator: MuJoCo's integrator.
        motor: the motor model.
        physics: ``paper`` or ``real``.
        others: the models the run is compared against; empty: none named.

    Returns:
        An ``INFO`` entry at t = 0 from ``run``.
    """
    what = f"{sc.name} ({sc.figure})" if getattr(sc, "figure", "") else sc.name
    return LogEntry(0.0, "INFO", "run", f"start: {what}, {sc.t_end:g} s; MuJoCo (motor {motor}, integrator "
                                        f"{integrator}, dt {dt:g} s, physics {physics})"
                                        + (f" against {' and '.join(others)}" if others else ""))


def check_entries(feasibility: list[dict], failures: list[str], findings: list[str] = (),
                  checks: list[tuple[str, float | None, float, bool, str]] = (), events: list[dict] = ()
                  ) -> list[LogEntry]:
    """Every check with its value and tolerance, each finding at its own first time, the events, the verdict.

    Args:
        feasibility: the paper's assumptions checked on the run (``Finding.as_dict()`` rows: assumption,
            ok, value, limit, t_first, message).
        failures: what failed the run (texts as in ``metrics["failures"]``).
        findings: broken assumptions that do not fail it (``metrics["findings"]``).
        checks: further checks ``(name, value, tolerance, ok, failure prefix)``: a failed one is an
            ERROR if a failure starts with its prefix, else a finding.
        events: ``metrics["events"]`` rows (kind, contact, predicted_t, mujoco_t, note).

    Returns:
        The entries: checks (INFO when they held), failures (ERROR) and findings (WARNING) not said by a
        check, then the events and the verdict.
    """
    out: list[LogEntry] = []
    said: set[str] = set()
    for f in feasibility:
        text = f"{f['assumption']}: {f['message']}"
        val = f"value {_num(f['value'])}, limit {_num(f['limit'])}"
        if f["ok"]:
            out.append(LogEntry(None, "INFO", "checks", f"check ok: {f['assumption']} ({val}): {f['message']}"))
            continue
        failed = text in failures
        said.add(text)
        out.append(LogEntry(f.get("t_first"), "ERROR" if failed else "WARNING", "checks" if failed else "findings",
                            f"{'check FAILED' if failed else 'finding'}: {f['assumption']} ({val}): {f['message']}"))
    for name, value, tol, ok, prefix in checks:
        val = f"value {_num(value)}, tolerance {_num(tol)}"
        if ok:
            out.append(LogEntry(None, "INFO", "checks", f"check ok: {name} ({val})"))
            continue
        hit = [m for m in failures if m.startswith(prefix)]
        said.update(hit)
        said.update(m for m in findings if m.startswith(prefix))
        out.append(LogEntry(None, "ERROR" if hit else "WARNING", "checks" if hit else "findings",
                            f"{'check FAILED' if hit else 'finding'}: {name} ({val})"))
    out += [LogEntry(None, "ERROR", "checks", f"check FAILED: {m}") for m in failures if m not in said]
    out += [LogEntry(None, "WARNING", "findings", f"finding: {m}") for m in findings if m not in said]
    return _events_and_verdict(out, events, failures, findings, len(feasibility) + len(checks))


def _events_and_verdict(out: list[LogEntry], events: list[dict], failures: list[str], findings: list[str],
                        n_checks: int) -> list[LogEntry]:
    for e in events:
        t = e.get("mujoco_t") if e.get("mujoco_t") is not None else e.get("predicted_t")
        out.append(LogEntry(t, "INFO", "events",
                            f"event: {e['kind']} {e['contact']}: MuJoCo {_at(e.get('mujoco_t'))}, "
                            f"predicted {_at(e.get('predicted_t'))}; {e.get('note', '')}".rstrip("; ")))
    out.append(LogEntry(None, "ERROR", "verdict", f"verdict: FAILED, {len(failures)} check(s) failed: {failures[0]}")
               if failures else
               LogEntry(None, "INFO", "verdict", f"verdict: PASS ({n_checks} checks"
                                                 + (f"; {len(findings)} finding(s))" if findings else ")")))
    return out


def compare_entries(res) -> list[LogEntry]:
    """The ``/log`` lines of a judged experiment (:func:`diffbot_mj.experiment.run_experiment`).

    Each of its checks (:class:`diffbot_mj.checks.Check`) with its value and tolerance, a failure or finding
    at its own first time, the events (``metrics["events"]``), the verdict.

    Args:
        res: the judged experiment (its ``checks``, ``failures`` and ``metrics``).

    Returns:
        The entries, checks in their order, then the events and the verdict.
    """
    out: list[LogEntry] = []
    for c in res.checks:
        # "name (value v, tolerance t)" and, for a paper assumption, what it says ("name: text" messages)
        detail = c.message[len(c.name) + 2:] if c.message.startswith(c.name + ": ") else ""
        text = f"{c.name} (value {_num(c.value)}, {'tolerance' if c.unit else 'limit'} {_num(c.tolerance)})"
        if detail or c.severity == "info":
            text += f": {detail or c.message}"
        if c.passed:
            out.append(LogEntry(None, "INFO", "checks", f"check ok: {text}"))
        elif c.severity == "error":
            out.append(LogEntry(c.first_time, "ERROR", "checks", f"check FAILED: {text}"))
        elif c.severity == "finding":
            out.append(LogEntry(c.first_time, "WARNING", "findings", f"finding: {text}"))
        else:
            out.append(LogEntry(None, "INFO", "checks", f"check shown, not judged: {text}"))
    return _events_and_verdict(out, list(res.metrics.get("events", [])), list(res.failures),
                               list(res.metrics.get("findings", [])), len(res.checks))


def log_entries(logger, entries: list[LogEntry], t_end: float) -> None:
    """Log ``entries`` at the end of a run (``t_end`` [s]), in the order of their own times.

    Each is stamped at its own time (a statement about the whole run at ``t_end``).

    Args:
        logger: the run's logger (:class:`mcaplog.RunLogger`, or anything with its ``log``).
        entries: the lines to log.
        t_end: the run's last time [s]; entries later than it are ordered at it.
    """
    # ties in time in a fixed order (the events of one instant come from a set: their order is not)
    for e in sorted(entries, key=lambda e: (t_end if e.t_s is None else min(e.t_s, t_end), e.t_s is None,
                                            _ORDER.get(e.name, 9), e.message)):
        stamp = t_end if e.t_s is None else e.t_s
        logger.log(t_end, e.level, e.message, name=e.name, stamp_s=stamp)


@dataclass
class StreamingLog:
    """A run's MCAP while MuJoCo runs.

    Attributes:
        on_chunk: ``f(k0, rows)`` for :func:`diffbot_mj.simulate_scenario`: each chunk of recorded
            samples as the runner records it, logged in one vectorised call.
        references: the analytic trajectories logged beside MuJoCo,
            ``{"paper": ..., "rigid": ...}`` (pass them on to :func:`diffbot_mj.compare`).
        logger: the :class:`mcaplog.RunLogger` (``end``, ``log``).
        last_t: the time of the last sample logged [s]; the end-of-run entries are logged at it.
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
        entries = [LogEntry(t_first, level, "checks" if level == "ERROR" else "findings",
                            msg + ("" if t_first is None else f" (first at t = {t_first:.6g} s)"))
                   for level, items in (("WARNING", findings), ("ERROR", failures)) for t_first, msg in items]
        self.outcome(entries, failed=bool(failures), status_reason=status_reason or (failures[0][1] if failures
                                                                                        else None))

    def outcome(self, entries: list[LogEntry], failed: bool = False, status_reason: str | None = None) -> None:
        """Put the run's checks, findings, events and verdict on /log (:func:`log_entries`: at the end of the run,
        each stamped at its own first time) and, if ``failed``, mark the file's end ``failed``."""
        log_entries(self.logger, entries, self.last_t)
        if failed:
            self.logger.end("failed", status_reason or "a check failed")


@contextmanager
def _open_log(path: str | Path, sc: Scenario, p: Params, dt: float, integrator: str, motor: str, physics: str,
              sinks: tuple = (), columns: tuple[str, ...] | None = None, analytic_columns: tuple[str, ...] = (),
              simulations: dict | None = None, **chunking):
    """The one place a MuJoCo run's MCAP is opened: metadata, model.xml, the three robots, and another simulator's
    run of the same experiment as a further ghost (``simulations``: ``{"drake": its columns}``, channels ``/drake/...``).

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
        for m, cols in (simulations or {}).items():
            log.add_robot(m, columns=cols, meta={"model": m})
        for m in ("paper", "rigid"):
            log.add_robot(m, columns=analytic_columns, meta={"model": m})
        start = start_entry(sc, dt, integrator, motor, physics)
        log.log(0.0, start.level, start.message, name=start.name)
        yield log


def write_log(path: str | Path, res, sinks: tuple = (), entries: list[LogEntry] = ()) -> Path:
    """The MCAP of a finished experiment, through the same opening as :func:`streaming_log`.

    The experiment is a :class:`diffbot_mj.comparison.CompareResult` of a scenario; the file has the same
    channels, metadata and messages as if it had been streamed while it ran. Timestep, integrator, motor and
    physics are the run's own (its trajectory's ``meta``).

    ``entries`` (e.g. :func:`compare_entries`) go on /log: one with a time at that log time, among
    the samples (played back, a finding appears when it happens), the others at the end.

    Args:
        path: the .mcap file.
        res: the finished experiment.
        sinks: receivers of the same channels and messages besides the file.
        entries: the ``/log`` lines; empty: the samples only.

    Returns:
        ``path``.
    """
    meta = res.trajectory.meta
    dt, integrator, motor = meta["dt"], meta["integrator"], meta["motor"]
    physics = meta.get("physics", DEFAULT_PHYSICS)
    refs = res.references
    n = len(res.trajectory.t)
    cut = {m: analytic.Trajectory(refs[m].data[:n], refs[m].columns, refs[m].meta) for m in ("paper", "rigid")}
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    mj_cols = tuple(c for c in res.trajectory.columns if c != "t")
    sims = {m: _on_grid(tr, n) for m, tr in res.simulations.items()}
    with _open_log(path, res.scenario, res.params, dt, integrator, motor, physics, sinks, mj_cols, an_cols,
                   simulations={m: tuple(c for c in tr.columns if c != "t") for m, tr in sims.items()},
                   **mcaplog.FINISHED_CHUNKS) as log:
        if not entries:
            log.log_trajectories({"mujoco": res.trajectory, **sims, **cut})
            return Path(path)
        t = res.trajectory.t
        t_end = float(t[-1])
        timed = sorted((e for e in entries if e.t_s is not None and e.t_s <= t_end),
                       key=lambda e: (e.t_s, _ORDER.get(e.name, 9), e.message))
        runs = {"mujoco": res.trajectory, **sims, **cut}
        k0 = 0
        for e in timed + [None]:
            k1 = n if e is None else int(np.searchsorted(t, e.t_s, side="left"))
            if k1 > k0:
                log.log_arrays(t[k0:k1], {name: {c: tr.data[k0:k1, j] for j, c in enumerate(tr.columns) if c != "t"}
                                          for name, tr in runs.items()})
                k0 = k1
            if e is not None:
                log.log(e.t_s, e.level, e.message, name=e.name)
        log_entries(log, [e for e in entries if e not in timed], t_end)
    return Path(path)


def _on_grid(tr: analytic.Trajectory, n: int) -> analytic.Trajectory:
    """``tr`` on MuJoCo's first ``n`` samples: cut, or (a run that ended early, e.g. diverged) padded with NaN rows."""
    d = tr.data[:n]
    if len(d) < n:
        pad = np.full((n - len(d), d.shape[1]), np.nan)
        d = np.vstack([d, pad])
    return analytic.Trajectory(d, tr.columns, tr.meta)


@contextmanager
def streaming_log(path: str | Path, sc: Scenario, params: Params, dt: float, integrator: str, motor: str,
                  physics: str = DEFAULT_PHYSICS, sinks: tuple = (), simulations: dict | None = None):
    """Yield a :class:`StreamingLog` for one MuJoCo run of ``sc`` (see the module doc).

    The file says how the run ended (``diffbot.run_end``): ``complete``;
    ``failed`` when :meth:`StreamingLog.findings` names failures or an error
    escapes; ``interrupted`` on SIGINT/SIGTERM (the CLI raises
    :class:`diffbot_mj.errors.Interrupted`; the logger installs no handlers).

    Args:
        path: the .mcap file.
        sc: the scenario (a paper scenario, or a steady-state case's run).
        params: base parameters (the scenario's geometry is applied).
        dt: the run's timestep [s] (the analytic references are computed at it too).
        integrator: MuJoCo's integrator (for the metadata).
        motor: the motor model (for the metadata).
        physics: ``paper`` or ``real`` (for the metadata).
        sinks: receivers of the same channels and messages besides the file
            (:class:`diffbot_mj.live.LiveSink`).
        simulations: another simulator's finished run of the same experiment, ``{"drake": Trajectory}``
            (:func:`diffbot_mj.experiment.drake_run`): logged beside each MuJoCo chunk, sample for sample.

    Yields:
        The streaming log; the file is closed when the block ends.
    """
    p = sc.params(params)
    refs = {m: analytic.simulate_scenario(sc, params, model=m, dt=dt) for m in ("paper", "rigid")}
    an_cols = tuple(c for c in refs["paper"].columns if c != "t")
    mj_cols = tuple(c for c in ALL_COLUMNS if c != "t")
    ia = ALL_COLUMNS.index("alpha")
    n_ref = refs["paper"].data.shape[0]
    unwrap = Unwrap()
    n_run = int(round(sc.t_end / dt)) + 1
    sims = {m: _on_grid(tr, n_run) for m, tr in (simulations or {}).items()}
    sim_cols = {m: tuple(c for c in tr.columns if c != "t") for m, tr in sims.items()}
    with _open_log(path, sc, p, dt, integrator, motor, physics, sinks, mj_cols, an_cols, simulations=sim_cols) as log:
        slog = StreamingLog(None, refs, log)

        def on_chunk(k0: int, rows: np.ndarray) -> None:
            m = len(rows)
            if m == 0:
                return
            k = np.arange(k0, k0 + m)
            alpha = unwrap(rows[:, ia])
            kk = np.minimum(k, n_ref - 1)
            data = {"mujoco": {c: (alpha if c == "alpha" else rows[:, j + 1]) for j, c in enumerate(mj_cols)}}
            for name, tr in sims.items():
                ks = np.minimum(k, len(tr.data) - 1)
                data[name] = {c: tr.data[ks, j + 1] for j, c in enumerate(sim_cols[name])}
            for name in ("paper", "rigid"):
                d = refs[name].data
                data[name] = {c: d[kk, j + 1] for j, c in enumerate(an_cols)}
            slog.last_t = (k0 + m - 1) * dt
            log.log_arrays(k * dt, data)

        slog.on_chunk = on_chunk
        yield slog


class Unwrap:
    """``np.unwrap`` of a signal given in consecutive pieces, bit for bit the unwrap of the whole.

    The runner unwraps the finished heading with ``np.unwrap`` over its finite samples; the
    streamed log must carry the same numbers as one written after the run.
    """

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
