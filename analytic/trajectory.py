"""A simulated run as a time-first table, and its CSV form."""

from __future__ import annotations

import csv
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: The columns of ``trajectory.csv`` (SI units; speeds omega_L, omega_P motor side).
COLUMNS: tuple[str, ...] = (
    "t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "alpha",
    "x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K",
)

UNITS: dict[str, str] = {
    "t": "s", "u_L": "1", "u_P": "1", "i_L": "A", "i_P": "A", "omega_L": "rad/s", "omega_P": "rad/s",
    "v_B": "m/s", "omega_B": "rad/s", "alpha": "rad", "x_B": "m", "y_B": "m", "x_L": "m", "y_L": "m",
    "x_P": "m", "y_P": "m", "x_K": "m", "y_K": "m", "M_L": "N*m", "M_P": "N*m", "x_T": "m", "y_T": "m",
}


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

    def write_csv(self, path: str | Path, columns=COLUMNS) -> Path:
        """Write the given columns; written to a temporary file and renamed, so never half-written."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        block = self.select(columns)
        fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
        # mkstemp creates 0600; a results file gets the usual mode (0666 less the umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        try:
            with os.fdopen(fd, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(columns)
                for row in block:
                    w.writerow([repr(float(v)) for v in row])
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
