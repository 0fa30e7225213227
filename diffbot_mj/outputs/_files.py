"""The files of one experiment: which samples its CSV keeps, ``metrics.json``, ``trajectory.csv`` and the
analytic references' CSVs.

``diffbot compare``, ``diffbot simulate``, the closed loop and the main job write through these; the module
draws nothing, so a command that writes no figure does not import matplotlib.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import analytic
from analytic import Params
from analytic.trajectory import csv_stride, stride_rows

from ..outdir import write_json

__all__ = ["SAMPLES_PER_TAU", "MODE_ALIVE", "REFERENCE_CSV", "REFERENCE_CSVS", "plot_rate_hz", "default_stride",
           "steady_rows", "csv_rows", "write_compare_outputs", "write_scenario_outputs"]


#: steady-state CSV grid: samples per time constant of every mode still alive, and
#: per radian of heading. Linear interpolation between samples h apart misses an
#: exponential of time constant tau by at most (h/tau)^2/8 of its amplitude and a
#: circle turned at omega by R (h omega)^2/8: 20 per tau gives 3.1e-4.
SAMPLES_PER_TAU = 20
#: a mode is alive while exp(-t/tau) > this (after that it is below the bound above)
MODE_ALIVE = 1e-4


def plot_rate_hz() -> float:
    """The MCAP log's plot rate [Hz]: the default rate of ``trajectory.csv``.

    Returns:
        The rate [Hz]; inf when the log plots every sample.
    """
    from ..mcaplog import Rates

    return Rates().plot_hz or math.inf


def default_stride(dt: float) -> int:
    """Every how many samples the default CSV writes a row: the plot rate, or every sample when dt is coarser.

    Args:
        dt: the run's sample step [s].

    Returns:
        The stride, >= 1.
    """
    return max(1, int(math.floor(1.0 / (dt * plot_rate_hz()) + 1e-9)))


def steady_rows(tr, p: Params, dt: float) -> np.ndarray:
    """Rows of a steady-state case's CSV: dense while its transient lives, sparse on the settled tail.

    At time t the spacing is 1/SAMPLES_PER_TAU of the shortest time constant of
    the reduced model (``analytic.reduced_state_space``) whose mode is still
    alive (exp(-t/tau) > MODE_ALIVE), and at most 1/SAMPLES_PER_TAU rad of
    heading at the run's largest |omega_B|. PAPER cases: every sample (1 ms)
    for the first 0.23 s (electrical modes, 21 and 25 ms), then every 40 ms
    (omega_B 1.24 rad/s in cases B-D; mechanical modes 3.1 and 4.0 s).

    Args:
        tr: the case's run (its ``t`` and ``omega_B``).
        p: the case's parameters (the reduced model's time constants come from them).
        dt: the run's sample step [s].

    Returns:
        The row indices, ascending, always with the last one.
    """
    taus = np.sort(1.0 / np.abs(np.linalg.eigvals(analytic.reduced_state_space(p).A).real))
    w = float(np.max(np.abs(tr["omega_B"]))) if len(tr.t) else 0.0
    turn = 1.0 / (SAMPLES_PER_TAU * w) if w > 0 else math.inf
    life = taus * math.log(1.0 / MODE_ALIVE)
    n = len(tr.t)
    rows, k = [], 0
    while k < n:
        rows.append(k)
        t = k * dt
        alive = taus[life > t]
        h = min(float(alive[0]) / SAMPLES_PER_TAU if len(alive) else math.inf, turn)
        k += max(1, int(math.floor(h / dt + 1e-9))) if math.isfinite(h) else n
    if rows[-1] != n - 1:
        rows.append(n - 1)
    return np.asarray(rows, dtype=int)


def csv_rows(tr, dt: float, csv_hz: float | None, p: Params | None = None) -> np.ndarray:
    """The CSV rows of a run.

    Every ``1/(dt csv_hz)``-th sample when ``csv_hz`` is given; otherwise the plot rate for a scenario,
    :func:`steady_rows` for a steady-state case (``p`` given).

    Args:
        tr: the run.
        dt: its sample step [s].
        csv_hz: rows per second [Hz] (1/dt divided by a whole number); None: the defaults above.
        p: a steady-state case's parameters; None: a scenario.

    Returns:
        The row indices, ascending, always with the last one.

    Raises:
        CsvRateError: ``csv_hz`` is not 1/dt divided by a whole number.
    """
    n = len(tr.t)
    if csv_hz is not None:
        return stride_rows(n, csv_stride(dt, csv_hz))
    if p is not None:
        return steady_rows(tr, p, dt)
    return stride_rows(n, default_stride(dt))


def write_compare_outputs(res, out: Path, dt: float, csv_hz: float | None = None, p: Params | None = None) -> list:
    """``metrics.json`` and ``trajectory.csv`` of a :func:`diffbot_mj.compare` result.

    ``trajectory.csv`` holds every column of the run, mode 0666 less the umask (0644 under the usual 022); for
    a steady-state case pass its ``p``.

    Args:
        res: the comparison's result (its ``metrics`` and ``trajectory``).
        out: the folder written into (made if missing).
        dt: the run's sample step [s].
        csv_hz: the CSV's rows per second [Hz]; None: the default rows (:func:`csv_rows`).
        p: a steady-state case's parameters; None: a scenario.

    Returns:
        The CSV rows written.
    """
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "metrics.json", res.metrics)          # mode 0666 less the umask, like every output
    rows = csv_rows(res.trajectory, dt, csv_hz, p)
    res.trajectory.write_csv(out / "trajectory.csv", columns=res.trajectory.columns, rows=rows)
    return rows


#: The analytic references' CSVs of a scenario (``--reference-csv``), by model.
REFERENCE_CSV = {"rigid": "trajectory_rigid.csv", "paper": "trajectory_paper.csv"}
REFERENCE_CSVS = tuple(REFERENCE_CSV.values())


def write_scenario_outputs(res, out: Path, dt: float, csv_hz: float | None = None,
                           reference_csv: bool = False) -> dict:
    """:func:`write_compare_outputs` of a scenario, plus, if ``reference_csv``, the analytic references' CSVs.

    ``trajectory_rigid.csv`` and ``trajectory_paper.csv`` hold the analytic references on the same rows.

    The references are not written by default: ``run.mcap`` carries them (``/rigid/state``,
    ``/paper/state``) at the same rate (float32: 7 digits), and ``diffbot simulate --model rigid``
    writes the same CSV; at 200 Hz they were 13 of the main job's 71 MB.

    Args:
        res: the comparison's result (its ``metrics``, ``trajectory`` and ``references``).
        out: the folder written into.
        dt: the run's sample step [s].
        csv_hz: the CSVs' rows per second [Hz]; None: the default rows.
        reference_csv: also write the references' CSVs.

    Returns:
        The references cut to MuJoCo's length, ``{"rigid": ..., "paper": ...}``.
    """
    rows = write_compare_outputs(res, out, dt, csv_hz)
    n = len(res.trajectory.t)
    refs = {}
    for model in ("rigid", "paper"):
        a = res.references[model]          # compare() computed them already
        refs[model] = analytic.Trajectory(a.data[:n], a.columns, a.meta)
        if reference_csv:
            refs[model].write_csv(out / REFERENCE_CSV[model], rows=rows)
    return refs


