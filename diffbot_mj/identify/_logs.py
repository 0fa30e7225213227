"""The logs ``diffbot identify`` reads: a ``run.mcap`` of this project or a CSV with the columns of
``trajectory.csv``, its values checked (finite, within :data:`MAX_ABS`), its size against the memory limit
before it is read, the model its metadata implies, and its scenario's input edges on the sample grid.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import analytic
from analytic import identify as ident
from analytic.params import ParameterError, Params, names

from .. import budget
from ..errors import UsageError, regular_input

__all__ = ["REQUIRED_COLUMNS", "KNOWN_COLUMNS", "MAX_ABS", "read_log", "log_samples", "check_log_memory",
           "check_values", "default_model", "check_scenario_edges"]


#: The CSV columns a fit needs.
REQUIRED_COLUMNS: tuple[str, ...] = ("t", "u_L", "u_P") + ident.SIGNALS


#: Every column a log of this project may hold (trajectory.csv, with the analytic and MuJoCo extras).
KNOWN_COLUMNS: tuple[str, ...] = analytic.conventions.COLUMNS + analytic.conventions.EXTRA_COLUMNS + \
    analytic.conventions.MUJOCO_COLUMNS


#: |value| above this [SI] is refused: 1e100 squared still fits a float, and no robot logs it.
MAX_ABS = 1e100


#: MCAP group of each needed column (diffbot_mj.mcaplog._records.GROUPS): ``/<robot>/state.<group>``.
_TOPIC_OF = {"u_L": "input_duty", "u_P": "input_duty", "i_L": "current_A", "i_P": "current_A",
             "omega_L": "motor_speed_rad_s", "omega_P": "motor_speed_rad_s", "v_B": "v_B_m_s",
             "omega_B": "omega_B_rad_s"}


def read_log(path: str | Path, robot: str | None = None) -> tuple[ident.LogData, Params | None, dict]:
    """A log as :class:`analytic.identify.LogData`, the parameters it was made with (MCAP only) and its run metadata.

    Args:
        path: a run.mcap of this project or a trajectory.csv.
        robot: MCAP only: whose signals (None: mujoco if the log has it, else its only robot); a CSV holds
            one robot.

    Returns:
        ``(log, params, meta)``: the log; the parameters recorded in the MCAP (None for a CSV); the run's
        metadata (``{}`` for a CSV).

    Raises:
        UsageError: (exit 2) missing file, unknown format, missing column or topic, unknown robot, bad samples.
    """
    path = regular_input(path, "--log", "a run.mcap or a trajectory.csv")
    suffix = path.suffix.lower()
    try:
        if suffix == ".mcap":
            return _read_mcap(path, robot)
        if suffix == ".csv":
            if robot is not None:
                raise UsageError(f"--robot {robot!r}: a CSV holds one robot; --robot is for MCAP logs")
            return _read_csv(path), None, {}
    except ident.IdentifyError as e:
        raise UsageError(str(e)) from None
    raise UsageError(f"--log {str(path)!r}: unknown format {suffix!r}; allowed: .mcap (run.mcap), .csv")


#: measured peak memory of a fit (identify --free R,K of fig9's trajectory.csv with 4,001 and 200,001 rows,
#: /usr/bin/time: 168 and 410 MB): 1.23 kB a sample over 0.16 GB; and its CPU time, 23 us a sample (3.3 and
#: 7.8 s user time). A fit's evaluations are bounded (max_nfev), so both grow with the log's samples only
_FIT_BYTES_PER_SAMPLE = 1230


_FIT_BASE_BYTES = 0.16e9


_FIT_S_PER_SAMPLE = 23e-6


#: the smallest MCAP Message record [bytes]: opcode 1, length 8, channel 2, sequence 4, two times 8 each
_MIN_MESSAGE_BYTES = 31


def log_samples(path: Path) -> tuple[int, str]:
    """An upper bound of the samples a log holds, read without loading it.

    A CSV's lines; an MCAP's message count from its summary (every channel's, so at least the state's), else its
    size over the smallest message record.

    Args:
        path: the log, a ``.csv`` or an MCAP file.

    Returns:
        (samples, how they were counted).
    """
    if path.suffix.lower() == ".csv":
        lines = 0
        with open(path, "rb") as fh:
            while block := fh.read(1 << 20):
                lines += block.count(b"\n")
        return lines, "lines of the CSV"
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
        if summary is not None and summary.statistics is not None:
            return int(summary.statistics.message_count), "messages in the MCAP's summary"
    except Exception:  # noqa: BLE001 - a damaged file: read_log names what is wrong with it
        pass
    return budget.input_bytes(path) // _MIN_MESSAGE_BYTES, "bytes of the MCAP / 31 (it has no summary)"


def check_log_memory(path, max_gb: float) -> None:
    """identify's memory and time, estimated from the log's samples before it is read.

    Args:
        path: the log (``--log``): a regular file, a run.mcap or a trajectory.csv.
        max_gb: the memory limit [GB] (``--max-memory-gb``).

    Raises:
        UsageError: the estimate exceeds ``--max-memory-gb``, or the log is not a regular file (exit 2).
    """
    path = regular_input(path, "--log", "a run.mcap or a trajectory.csv")   # never count a FIFO's lines
    n, how = log_samples(path)
    budget.log.debug("identify of %s: about %s at %.0f us a sample", path,
                     budget.duration(n * _FIT_S_PER_SAMPLE), _FIT_S_PER_SAMPLE * 1e6)
    budget.check_memory(_FIT_BASE_BYTES + n * _FIT_BYTES_PER_SAMPLE, max_gb, f"identify of --log {str(path)!r}",
                        f"{n:,} samples ({how}) x {_FIT_BYTES_PER_SAMPLE / 1e3:.2f} kB, plus "
                        f"{_FIT_BASE_BYTES / 1e9:.2f} GB", "fit a shorter log (or every n-th row of it)")


def _read_csv(path: Path) -> ident.LogData:
    import csv

    try:
        return _read_csv_text(path)
    except UnicodeDecodeError:
        # trajectory.csv is ASCII; a spreadsheet's latin-1 or UTF-16 export, or a binary file, is not.
        # The decoder's offset is within its buffer: the file's own is found again to name the line
        data = path.read_bytes()
        try:
            data.decode("utf-8")
            where = "somewhere"
        except UnicodeDecodeError as e:
            line = data.count(b"\n", 0, e.start) + 1
            where = f"{data[e.start]:#04x} at offset {e.start}, line {line},"
        raise UsageError(f"--log {str(path)!r}: not UTF-8 text (byte {where} cannot be decoded; a binary file, "
                         "or a CSV saved as latin-1 or UTF-16?): save it as UTF-8 (trajectory.csv is plain "
                         "ASCII)") from None
    except csv.Error as e:               # e.g. a NUL byte: a binary file named .csv
        raise UsageError(f"--log {str(path)!r}: not a CSV file the reader accepts ({e}); a binary file named "
                         ".csv? give a trajectory.csv") from None


def _read_csv_text(path: Path) -> ident.LogData:
    import csv

    with open(path, newline="", encoding="utf-8") as fh:
        r = csv.reader(fh)
        try:
            header = [h.strip() for h in next(r)]
        except StopIteration:
            raise UsageError(f"--log {str(path)!r}: empty file; expected a header with {', '.join(REQUIRED_COLUMNS)}")
        dup = sorted({h for h in header if header.count(h) > 1})
        if dup:
            raise UsageError(f"--log {str(path)!r}: column(s) {', '.join(dup)} appear more than once in the header; "
                             "which one is the signal is ambiguous: keep one")
        unknown = [h for h in header if h not in KNOWN_COLUMNS]
        if unknown:
            raise UsageError(f"--log {str(path)!r}: unknown column(s) {', '.join(repr(u) for u in unknown)}; a log's "
                             f"columns are those of trajectory.csv: {', '.join(KNOWN_COLUMNS)}")
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            raise UsageError(f"--log {str(path)!r}: missing column(s) {', '.join(missing)}; a fit needs "
                             f"{', '.join(REQUIRED_COLUMNS)} (the columns of trajectory.csv, analytic.COLUMNS)")
        idx = [header.index(c) for c in REQUIRED_COLUMNS]
        rows = []
        for line, row in enumerate(r, start=2):
            if not row:
                continue
            try:
                rows.append([float(row[k]) for k in idx])
            except (ValueError, IndexError):
                raise UsageError(f"--log {str(path)!r} line {line}: expected numbers in columns "
                                 f"{', '.join(REQUIRED_COLUMNS)}, got {row!r}") from None
    if not rows:
        raise UsageError(f"--log {str(path)!r}: a header and no samples")
    a = np.asarray(rows)
    check_values(a, REQUIRED_COLUMNS, str(path))
    return ident.LogData(a[:, 0], a[:, 1:3], a[:, 3:], source=str(path))


def check_values(a: np.ndarray, columns, source: str) -> None:
    """Refuse values no run can log: |x| > :data:`MAX_ABS` (non-finite ones LogData names).

    Args:
        a: (n, len(columns)) the log's values.
        columns: their names.
        source: the file, for the message.

    Raises:
        UsageError: naming the column, the sample, the value and the allowed range.
    """
    for j, c in enumerate(columns):
        col = a[:, j]
        bad = np.isfinite(col) & (np.abs(col) > MAX_ABS)
        if bad.any():
            k = int(np.argmax(bad))
            raise UsageError(f"--log {source!r}: column {c} sample {k} (t = {float(a[k, 0])!r} s) is {float(col[k])!r}; allowed "
                             f"|{c}| <= {MAX_ABS:g} (SI: larger values overflow the residual's squares, and no robot "
                             "logs them)")


def _read_mcap(path: Path, robot: str | None) -> tuple[ident.LogData, Params | None, dict]:
    from .. import mcaplog

    try:
        run = mcaplog.read_run(path)
    except Exception as e:   # the mcap reader raises its own types for a corrupt file
        raise UsageError(f"--log {str(path)!r}: not a readable MCAP file ({type(e).__name__}: {e}); "
                         "a cut-short log can be repaired with 'diffbot recover'") from None

    # run.numeric is keyed by message path: /<robot>/state.<group>
    robots = sorted({key.split("/")[1] for key in run.numeric if key.count("/") == 2
                     and not key.startswith("/error/")})
    if robot is None:
        robot = "mujoco" if "mujoco" in robots else (robots[0] if len(robots) == 1 else None)
        if robot is None and not robots:
            raise UsageError(f"--log {str(path)!r} holds no robot's state (no /<robot>/state topic with messages): "
                             "not a diffbot run log, or one cut before its first sample; give a run.mcap of "
                             "simulate or compare")
        if robot is None:
            raise UsageError(f"--log {str(path)!r} holds robots {', '.join(robots)}; choose one with --robot")
    if robot not in robots:
        raise UsageError(f"--robot {robot!r}: not in {str(path)!r}; it holds {', '.join(robots) or 'no robot'}")
    cols: dict[str, np.ndarray] = {}
    t = None
    first = None
    for c in REQUIRED_COLUMNS[1:]:
        where = run.state_path(robot, _TOPIC_OF[c])
        data = run.numeric.get(where)
        if data is None or c not in data:
            raise UsageError(f"--log {str(path)!r}: no signal {c} ({where}) for robot {robot!r}")
        tt = np.asarray(data["t"], dtype=float)
        if t is None:
            t, first = tt, where
        elif tt.shape != t.shape or np.any(np.abs(tt - t) > 1e-9):
            raise UsageError(f"--log {str(path)!r}: {where} is sampled at other times than "
                             f"{first}; a fit needs every signal at the same samples")
        cols[c] = np.asarray(data[c], dtype=float)
    meta = run.run_record
    params = None
    if run.params_record is not None:
        known = set(names())
        vals = {k: float(v) for k, v in run.params_record.items() if k in known}
        try:
            params = Params(**vals)
        except ParameterError as e:
            raise UsageError(f"--log {str(path)!r}: its parameter metadata is invalid: {e}") from None
    check_values(np.stack([t] + [cols[c] for c in REQUIRED_COLUMNS[1:]], axis=1), REQUIRED_COLUMNS, str(path))
    meta["robot"] = robot
    log = ident.LogData(t, np.stack([cols["u_L"], cols["u_P"]], axis=1),
                        np.stack([cols[s] for s in ident.SIGNALS], axis=1), source=str(path))
    check_scenario_edges(log, meta.get("scenario"), path)
    return log, params, meta


def default_model(meta: dict) -> tuple[str, str]:
    """The forward model a log's metadata calls for, and why.

    MuJoCo's robot is a rigid body (the CoG terms the paper drops are in it), an analytic robot of an MCAP log is
    its own model, a CSV says nothing.

    Args:
        meta: the log's metadata from :func:`read_log` (its ``robot``).

    Returns:
        ``(model, reason)``: ``rigid``, ``paper`` or the analytic robot's own model, and the sentence saying why.
    """
    robot = meta.get("robot")
    if robot == "mujoco":
        return "rigid", "the log is MuJoCo's robot, a rigid body with the CoG terms the paper model drops"
    if robot in ident.FIT_MODELS:
        return robot, f"the log is the analytic {robot} model's robot"
    return "paper", "a CSV carries no simulator metadata; the paper's model (16-18)"


def check_scenario_edges(log: ident.LogData, scenario: str | None, path: Path) -> None:
    """Where the log names its scenario, its input edges must fall on samples (the model holds u between them).

    Args:
        log: the log read.
        scenario: the scenario the log names; None (or an unknown name): nothing to check.
        path: the log's file, named in a refusal.

    Raises:
        UsageError: an input edge falls between two samples (exit 2).
    """
    try:
        sc = analytic.get_scenario(scenario) if scenario else None
    except KeyError:
        sc = None
    if sc is None:
        return
    t_end = float(log.t[-1])
    for name, u in (("u_L", sc.u_L), ("u_P", sc.u_P)):
        for e in u.breakpoints(0.0, t_end):
            k = e / log.dt
            if abs(k - round(k)) > 1e-6:
                raise UsageError(
                    f"--log {str(path)!r}: the {scenario} input {name} switches at t = {e:g} s, between the samples "
                    f"{math.floor(k) * log.dt:g} s and {math.ceil(k) * log.dt:g} s (step {log.dt:g} s); the model "
                    "holds each logged input until the next sample, so a fit would be biased. Log at a rate whose "
                    "step divides the edge times")
