"""A sweep's files on disk: ``sweep.csv`` (written in appends, read back one row at a time, a torn last line cut
off), ``sweep.manifest.json`` (the spec's identity, the engine, the rows it records and their checksum), and
what ``--resume`` checks before it continues (the manifest's shape, the same sweep, the rows against it), and
the temporary folders of sweeps killed before they finished.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from ..errors import UsageError
from ._grid import SweepSpec
from ._point import CLOSED_LOOP_COLUMNS, RESULT_COLUMNS, columns
from ..outdir import json_safe, write_atomic, sibling_names
from ..provenance import git_commit, versions

__all__ = ["CSV_NAME", "MANIFEST_NAME", "csv_text", "iter_rows", "manifest", "write_manifest", "differences",
           "load_manifest", "hash_file", "verify_rows", "clean_killed_sweeps"]

CSV_NAME, MANIFEST_NAME = "sweep.csv", "sweep.manifest.json"
#: the validity columns that hold numbers (read back as floats)
_FLOAT_VALIDITY = ("first_event_t_predicted", "first_event_t_mujoco", "max_rel_error_vs_rigid")


def csv_text(cols: list[str], rows: list[dict]) -> str:
    """``rows`` as CSV lines of ``cols`` (no header unless a row is one); None is an empty field.

    Args:
        cols: the columns, in order.
        rows: the rows, column -> value (a column a row lacks is empty).

    Returns:
        The CSV lines, each ending in a newline.
    """
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, lineterminator="\n")
    # repr of a float round-trips exactly: equal rows are equal bits
    w.writerows([{k: ("" if r.get(k) is None else r.get(k)) for k in cols} for r in rows])
    return buf.getvalue()


def iter_rows(path: Path, spec: SweepSpec, repair: bool = False) -> Iterator[dict]:
    """The complete rows of ``sweep.csv``, one at a time (a torn last line is dropped, and cut off if ``repair``).

    Args:
        path: the ``sweep.csv``.
        spec: the sweep whose columns the file must hold.
        repair: cut a torn last line off the file.

    Yields:
        Each row, column -> value: the grid values, result, numeric validity and closed-loop columns as floats
        (None where empty), ``index`` as an int.

    Raises:
        UsageError: the header is not this sweep's, or the rows are not points 0, 1, 2, ... in order.
    """
    cols = columns(spec)
    with open(path, "r+b" if repair else "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        # find the end of the last complete line (an append is cut only at its end)
        cut, pos = size, size
        while pos > 0:
            step = min(65536, pos)
            fh.seek(pos - step)
            block = fh.read(step)
            k = block.rfind(b"\n")
            if k >= 0:
                cut = pos - step + k + 1
                break
            pos -= step
        else:
            cut = 0
        if cut != size and repair:
            fh.truncate(cut)
            fh.flush()
            os.fsync(fh.fileno())
    reader = csv.reader(_lines(path, cut))
    header = next(reader, [])
    if header != cols:
        raise UsageError(f"{path}: its header {header} is not this sweep's {cols}; start afresh with --overwrite")
    drake = ("first_event_t_drake",) if "drake" in spec.simulators else ()
    numeric = (*spec.names, *RESULT_COLUMNS, *_FLOAT_VALIDITY, *drake,
               *(CLOSED_LOOP_COLUMNS if spec.closed_loop else ()))
    labels = ("predicted", "emergent", "converged") + (("emergent_drake", "verdict") if drake else ())
    n = 0
    for rec in reader:
        if len(rec) != len(cols):
            raise UsageError(f"{path}: row {n} has {len(rec)} fields, expected {len(cols)}; "
                             "the file was changed by hand; start afresh with --overwrite")
        r = dict(zip(cols, rec))
        if r["index"] != str(n):
            raise UsageError(f"{path}: row {n} is point {r['index']}, expected point {n}")
        for k in numeric:
            try:
                r[k] = float(r[k]) if r[k] != "" else None
            except ValueError:
                raise UsageError(f"{path}: row {n}, column {k}: {r[k]!r} is not a number; the file was changed "
                                 "by hand: start afresh with --overwrite") from None
        for k in labels:
            r[k] = r[k] or None
        r["index"] = n
        n += 1
        yield r


def _lines(path: Path, limit: int) -> Iterator[str]:
    """The lines of ``path`` up to byte ``limit`` (the rows before a torn last line)."""
    with open(path, "rb") as fh:
        done = 0
        for line in fh:
            done += len(line)
            if done > limit:
                return
            try:
                yield line.decode()
            except UnicodeDecodeError:
                raise UsageError(f"{path}: byte {done - len(line)} onwards is not UTF-8 text, so not a sweep's "
                                 "rows; the file was changed or damaged: start afresh with --overwrite") from None


def manifest(spec: SweepSpec, engine: dict, status: str, command: list[str] | None, extra: dict | None = None) -> dict:
    """A sweep's ``sweep.manifest.json`` content.

    Args:
        spec: the sweep (its identity and point count).
        engine: the engine's description.
        status: the sweep's status.
        command: the command line; None: this process's ``sys.argv``.
        extra: more keys, added last (None: none).

    Returns:
        The manifest, with the versions and git commit of this checkout.
    """
    man = {"kind": "diffbot sweep", "status": status, **spec.identity(), "n_points": spec.n_points,
           "engine": engine, "command": list(sys.argv if command is None else command),
           "versions": versions(), "git_commit": git_commit()}
    man.update(extra or {})
    return man


def write_manifest(out: Path, man: dict) -> None:
    """Write ``man`` as ``out``'s ``sweep.manifest.json`` (through a temporary file and a rename).

    Args:
        out: the sweep's folder.
        man: the manifest, from :func:`manifest`.
    """
    write_atomic(out / MANIFEST_NAME, json.dumps(json_safe(man), indent=2, allow_nan=False) + "\n")


def differences(old: dict, new: dict) -> list[str]:
    """What differs between two manifests in the keys that make a sweep the same sweep.

    Args:
        old: the manifest on disk.
        new: the manifest of the sweep asked for.

    Returns:
        One line per difference (a dict's differing entries each); empty: the same sweep.
    """
    keys = ("format", "scenario", "grid", "params", "dt", "n_steps", "integrator", "physics", "converge", "mujoco")
    diffs = []
    for k in keys:
        if old.get(k) != new.get(k):
            if isinstance(new.get(k), dict) and isinstance(old.get(k), dict):
                sub = sorted(set(old[k]) | set(new[k]))
                diffs += [f"{k}.{s}: was {old[k].get(s)!r}, now {new[k].get(s)!r}" for s in sub
                          if old[k].get(s) != new[k].get(s)]
            else:
                diffs.append(f"{k}: was {old.get(k)!r}, now {new.get(k)!r}")
    return diffs


def load_manifest(path: Path) -> dict:
    """``sweep.manifest.json`` read and its shape checked (exit 2 naming the file for anything else).

    Args:
        path: the manifest.

    Returns:
        The manifest.

    Raises:
        UsageError: the file cannot be read, is not UTF-8 JSON, or its shape is not a manifest's.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UsageError(f"{path}: is not UTF-8 text, so not a sweep manifest; the folder was changed by hand: "
                         "start afresh with --overwrite") from None
    except OSError as e:
        raise UsageError(f"{path}: cannot read it: {e.strerror}") from None
    try:
        man = json.loads(text)
    except ValueError as e:
        raise UsageError(f"{path}: is not valid JSON ({e}): the manifest is damaged; start afresh with "
                         "--overwrite") from None
    shapes = {"history": list, "engine": dict, "grid": dict, "params": dict, "status": str}
    if not isinstance(man, dict):
        raise UsageError(f"{path}: holds {type(man).__name__}, not a sweep manifest (a JSON object): the manifest "
                         "is damaged; start afresh with --overwrite")
    for k, t in shapes.items():
        if k in man and not isinstance(man[k], t):
            raise UsageError(f"{path}: its {k!r} is {man[k]!r}, not a JSON {'array' if t is list else 'object' if t is dict else 'string'}: "
                             "the manifest is damaged; start afresh with --overwrite")
    for k in ("rows", "csv_bytes"):
        if k in man and (isinstance(man[k], bool) or not isinstance(man[k], int) or man[k] < 0):
            raise UsageError(f"{path}: its {k!r} is {man[k]!r}, not a count: the manifest is damaged; start afresh "
                             "with --overwrite")
    return man


def hash_file(path: Path, limit: int | None = None) -> tuple["hashlib._Hash", int]:
    """(sha256 of the first ``limit`` bytes of ``path`` (all if None), bytes hashed).

    Args:
        path: the file.
        limit: the bytes to hash; None: all of them.

    Returns:
        (the sha256 object, bytes hashed).
    """
    h, done = hashlib.sha256(), 0
    with open(path, "rb") as fh:
        while limit is None or done < limit:
            block = fh.read(1 << 20 if limit is None else min(1 << 20, limit - done))
            if not block:
                break
            h.update(block)
            done += len(block)
    return h, done


def verify_rows(out: Path, spec: SweepSpec, man: dict, complete: bool) -> int:
    """Check ``sweep.csv`` against its manifest (row count, the grid's values, a checksum); the rows kept.

    Args:
        out: the sweep's folder.
        spec: the sweep.
        man: its manifest, from :func:`load_manifest`.
        complete: the manifest says the sweep is complete (a torn last line is then not cut off, and the file
            must hold every point).

    Returns:
        The number of rows kept.

    Raises:
        UsageError: naming the file and what differs.
    """
    csv_path, man_path = out / CSV_NAME, out / MANIFEST_NAME
    if not csv_path.is_file():
        if complete or man.get("rows"):
            raise UsageError(f"{csv_path}: missing, but {man_path} records {man.get('rows', spec.n_points)} row(s); "
                             "start afresh with --overwrite")
        return 0
    rows = 0
    for r in iter_rows(csv_path, spec, repair=not complete):
        if r["index"] >= spec.n_points:
            raise UsageError(f"{csv_path}: row {r['index']} is beyond the grid's {spec.n_points} point(s); "
                             "the file was changed by hand: start afresh with --overwrite")
        want = spec.point(r["index"])
        got = tuple(r[k] for k in spec.names)
        if got != want:
            raise UsageError(f"{csv_path}: row {r['index']} holds " + ", ".join(
                f"{k}={g!r}" for k, g in zip(spec.names, got)) + " but the grid's point there is " + ", ".join(
                f"{k}={w!r}" for k, w in zip(spec.names, want)) + "; start afresh with --overwrite")
        rows += 1
    recorded, nbytes, digest = man.get("rows"), man.get("csv_bytes"), man.get("csv_sha256")
    if complete and rows != spec.n_points:
        raise UsageError(f"{csv_path}: {rows} row(s), but {man_path} says the sweep of {spec.n_points} point(s) is "
                         "complete: the file was cut or changed; start afresh with --overwrite")
    if recorded is not None and rows < recorded:
        raise UsageError(f"{csv_path}: {rows} row(s), but {man_path} records {recorded}: the file was cut; start "
                         "afresh with --overwrite")
    if nbytes is not None and digest is not None:
        h, done = hash_file(csv_path, nbytes)
        if done != nbytes or h.hexdigest() != digest or (complete and csv_path.stat().st_size != nbytes):
            raise UsageError(f"{csv_path}: its checksum differs from the one {man_path} records (sha256 of the "
                             f"first {nbytes} bytes): the rows were changed; start afresh with --overwrite")
    return rows


def clean_killed_sweeps(out: Path) -> list[str]:
    """Clean up the temporary folders of killed sweeps beside ``out``.

    Each is kept as ``OUT.interrupted`` when it holds its manifest and rows; the others are removed.

    Args:
        out: the sweep's output folder.

    Returns:
        A note for every folder kept.
    """
    import shutil

    _, intr, prefix = sibling_names(out)
    notes = []
    for tmp in sorted(out.absolute().parent.glob(prefix + "*")):
        try:
            pid = int(tmp.name[len(prefix):])
        except ValueError:
            continue
        try:
            os.kill(pid, 0)
            if pid != os.getpid():
                continue                     # a live process's
        except ProcessLookupError:
            pass
        except PermissionError:
            continue
        if tmp.is_symlink() or not tmp.is_dir():
            tmp.unlink()
            continue
        # the manifest is written right after the CSV's header and before any row: a folder without it was
        # killed in between and holds no row, nothing to keep (and OUT.interrupted is never without a manifest)
        if (tmp / CSV_NAME).is_file() and (tmp / MANIFEST_NAME).is_file():
            dst = out.with_name(intr)
            if dst.is_dir() and not dst.is_symlink():
                shutil.rmtree(dst)
            if not dst.exists():
                os.rename(tmp, dst)
                notes.append(f"a sweep (PID {pid}) was killed before it finished; its rows are kept in {dst} "
                             f"(continue it with --resume --out {dst})")
                continue
        shutil.rmtree(tmp, ignore_errors=True)
    return notes
