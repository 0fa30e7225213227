"""A simulated run as a time-first table, and its CSV form."""

from __future__ import annotations

import csv
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .conventions import COLUMNS, SIGNALS, UNITS


__all__ = ["COLUMNS", "SIGNALS", "UNITS", "CSV_FORMAT", "EXTRA_FORMAT", "CsvRateError", "csv_stride", "stride_rows",
           "two_rate_rows", "Trajectory"]


#: printf format of a CSV value. The agreement metrics are differences of two
#: signals as small as 3e-8 of the signals themselves (fig8: v_B against the paper
#: model, 1.33e-9 m/s), so their rounding error is ~10^(1-N) / 3e-8 relative.
#: Measured on run-all's fig8, fig9, fig10 (metrics recomputed from the CSVs
#: against those from memory, worst relative change): %.12g 4.0e-4, %.13g 4.9e-5,
#: %.14g 4.2e-6, %.17g 0. %.14g keeps every metric to 4 significant digits (the
#: report's) with a margin of 10 (tests/test_run_all.py checks it).
CSV_FORMAT = "%.14g"
#: the other columns (contact loads, friction demand, slip, tilt, M_L, M_P, x_T, y_T):
#: diagnostics checked against limits they miss by orders of magnitude, and plotted;
#: 8 significant digits (relative, so a 1e-9 m sag keeps its 8 digits too)
EXTRA_FORMAT = "%.8g"


class CsvRateError(ValueError):
    """A CSV rate that is not the sample rate divided by a whole number (named, with the nearest valid ones)."""


def csv_stride(dt: float, hz: float | None, name: str = "--csv-hz") -> int:
    """Every how many samples a CSV row is written, for a rate of ``hz`` rows per simulated second.

    Args:
        dt: the sample step [s] (sample rate 1/dt).
        hz: rows per second [Hz]; must be 1/dt divided by a whole number. None: every sample.
        name: how the caller's user names this parameter (for the message).

    Returns:
        The stride, (1/dt) / hz, an integer >= 1 (1 when ``hz`` is None).

    Raises:
        CsvRateError: ``hz`` is not such a divisor; the message names the two nearest valid rates.
    """
    if hz is None:
        return 1
    fs = 1.0 / dt
    if not (hz > 0 and math.isfinite(hz)) or hz > fs * (1 + 1e-9):
        raise CsvRateError(f"{name} = {hz:g} Hz: must be in (0, {fs:g}] Hz, the sample rate 1/dt "
                           f"(dt = {dt:g} s) divided by a whole number")
    k = fs / hz
    if abs(k - round(k)) <= 1e-9 * k:
        return int(round(k))
    lo, hi = math.floor(k), math.ceil(k)
    raise CsvRateError(f"{name} = {hz:g} Hz is not the sample rate {fs:g} Hz (dt = {dt:g} s) divided by a whole "
                       f"number; nearest valid: {fs / lo:.6g} Hz (every {lo} samples) or {fs / hi:.6g} Hz "
                       f"(every {hi} samples)")


def stride_rows(n: int, stride: int) -> np.ndarray:
    """Indices 0, stride, 2 stride, ... of ``n`` samples, always with the last one (a run's final state).

    Args:
        n: the number of samples.
        stride: every how many samples (below 1 counts as 1).

    Returns:
        The row indices, ascending; empty for n = 0.
    """
    rows = np.arange(0, n, max(int(stride), 1))
    if n and rows[-1] != n - 1:
        rows = np.append(rows, n - 1)
    return rows


def two_rate_rows(n: int, switch: int, stride_before: int, stride_after: int) -> np.ndarray:
    """Indices every ``stride_before`` samples below ``switch``, every ``stride_after`` from it on.

    Always with the last one (a transient densely, then its slow tail sparsely).

    Args:
        n: the number of samples.
        switch: the index where the second stride starts (clipped to 0 .. n).
        stride_before: the stride below ``switch`` (below 1 counts as 1).
        stride_after: the stride from ``switch`` on (below 1 counts as 1).

    Returns:
        The row indices, ascending; empty for n = 0.
    """
    switch = min(max(int(switch), 0), n)
    rows = np.concatenate([np.arange(0, switch, max(int(stride_before), 1)),
                           np.arange(switch, n, max(int(stride_after), 1))]).astype(int)
    if n and rows[-1] != n - 1:
        rows = np.append(rows, n - 1)
    return rows


@dataclass(frozen=True)
class Trajectory:
    """A run sampled on a grid.

    Attributes:
        data: (n_steps, n_signals) values, columns named by ``columns``; first row t = 0.
        columns: signal names; always starts with :data:`COLUMNS`, may carry extras
            (for example M_L, M_P, x_T, y_T, or MuJoCo's contact loads).
        meta: free-form description (model, scenario, dt, ...).
    """

    data: np.ndarray
    columns: tuple[str, ...] = COLUMNS
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        d = np.asarray(self.data, dtype=float)
        if d.ndim != 2 or d.shape[1] != len(self.columns):
            raise ValueError(f"Trajectory.data has shape {d.shape}; expected (n_steps, {len(self.columns)})")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError("Trajectory.columns has duplicates")
        object.__setattr__(self, "data", d)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no signal {name!r}; have {', '.join(self.columns)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    @property
    def t(self) -> np.ndarray:
        return self["t"]

    def select(self, names) -> np.ndarray:
        """(n_steps, len(names)) columns in the given order."""
        return np.stack([self[n] for n in names], axis=1)

    def write_csv(self, path: str | Path, columns=COLUMNS, rows=None, fmt: str = CSV_FORMAT,
                  extra_fmt: str = EXTRA_FORMAT) -> Path:
        """Write the given columns as plain-text CSV, never half-written (temporary file, then rename).

        Args:
            path: the file; its folder is created. Mode 0666 less the umask (0644 under the usual 022).
            columns: the signals to write, in this order (a header row names them).
            rows: indices of the samples to write (see :func:`stride_rows`,
                :func:`two_rate_rows`); None: every sample.
            fmt: printf format of a value of :data:`COLUMNS`; :data:`CSV_FORMAT` keeps
                the digits the agreement figures need (see its comment).
            extra_fmt: printf format of the other columns (:data:`EXTRA_FORMAT`).

        Returns:
            ``path``.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        block = self.select(columns)
        if rows is not None:
            block = block[np.asarray(rows, dtype=int)]
        fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
        try:
            # mkstemp creates 0600; a results file gets the usual mode (0666 less the umask)
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(fd, 0o666 & ~umask)
            with os.fdopen(fd, "w", newline="") as fh:
                fh.write(",".join(columns) + "\n")
                # one printf per value: plain text that any CSV reader parses
                np.savetxt(fh, block, fmt=[fmt if c in COLUMNS else extra_fmt for c in columns], delimiter=",")
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def read_csv(cls, path: str | Path) -> "Trajectory":
        with open(path, newline="") as fh:
            r = csv.reader(fh)
            header = tuple(next(r))
            rows = [[float(v) for v in row] for row in r]
        return cls(np.asarray(rows, dtype=float).reshape(-1, len(header)), header)
