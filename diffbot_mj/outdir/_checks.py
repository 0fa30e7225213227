"""The checks of an ``--out`` before anything is written, and the command line of the run.

* :func:`validate_out`: the path itself (empty, ``.``, a symbolic link, a name too long for the
  temporary folder beside it, not a directory);
* :func:`sibling_names`: the names that may appear beside ``OUT`` (its lock, ``OUT.interrupted``, the
  temporary folder's prefix);
* :func:`check_not_nested`: not inside, nor around, another run's output, lock or temporary folder;
* :func:`check_inputs_outside`: no input file inside ``OUT`` or ``OUT.interrupted``;
* :func:`command_line` and :func:`current_command`: the run's command line (for the manifest), and
  :func:`command_inputs`: the existing files it names (the inputs of that check).

A refusal is a :class:`~diffbot_mj.errors.UsageError` (exit 2) that names the path and why.
"""

from __future__ import annotations

import os
import re
import sys
from contextlib import contextmanager
from pathlib import Path

from ..errors import UsageError


__all__ = ["validate_out", "check_not_nested", "check_inputs_outside", "sibling_names", "command_line",
           "current_command", "command_inputs"]


def validate_out(out: str | Path | None, option: str = "--out") -> Path:
    """An output directory argument, checked before anything is written.

    Args:
        out: the directory named on the command line.
        option: the option's name in error messages.

    Returns:
        ``out`` as a path.

    Raises:
        UsageError: (exit 2) an empty path, ``.``, ``..`` or ``/``, a symbolic link, a last name too long for the
            temporary folder beside it (at most 231 bytes), an existing non-directory, or a parent that is not a
            directory.
    """
    if out is None or str(out).strip() == "":
        raise UsageError(f"{option} is empty: give a directory to write into, e.g. {option} runs/mine")
    p = Path(out)
    if p.name in ("", ".", ".."):
        raise UsageError(f"{option} {str(out)!r}: name a directory of its own (not '.', '..' or '/'); "
                         f"results go into it as a whole, e.g. {option} runs/mine")
    if p.is_symlink():
        # the transaction renames OUT as a whole: through a link it would replace the link by a folder and
        # leave the target untouched (or move the target's files), so the real folder must be named
        target = os.path.realpath(p)
        raise UsageError(f"{option} {out}: is a symbolic link (to {target}); results replace {option} as a "
                         f"whole, which a link cannot take: pass the target itself, {option} {target}")
    if len(os.fsencode(p.name)) + 24 > 255:
        raise UsageError(f"{option} {out}: its last name is {len(os.fsencode(p.name))} bytes; the run's "
                         f"temporary folder beside it (.NAME.tmp-PID) must fit the file system's 255-byte limit, "
                         f"so use a name of at most 231 bytes")
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {out}: exists and is not a directory")
    parent = p.absolute().parent
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{option} {out}: its parent {parent} is not a directory")
    return p


_TMP_NAME = re.compile(r"^\.(.+)\.tmp-\d+(-old)?$")


def _run_folder_mark(d: Path) -> str | None:
    """Why ``d`` is (part of) another run's output: its manifest, its live lock, or a run's temporary name."""
    for m in ("manifest.json", "sweep.manifest.json"):
        if (d / m).is_file():
            return f"holds {m}"
    lock = d.with_name(d.name + ".lock")
    if lock.exists() or lock.is_symlink():
        return f"is locked by {lock}"
    # this process's own temporary folder holds its own parts (run-all's validity-map sweep)
    if _TMP_NAME.match(d.name) and d.name.rpartition("-")[2] != str(os.getpid()):
        return "is a run's temporary folder"
    if d.name.endswith(".interrupted") and (d / "manifest.json").is_file():
        return "holds an interrupted run"
    return None


def check_not_nested(out: str | Path, option: str = "--out", own: Path | None = None) -> None:
    """Refuse an output folder inside, or around, another run's output, lock or temporary folder.

    A run replaces its ``--out`` as a whole: a run writing inside another's folder is deleted when that one
    is replaced, and a run replacing a folder around another's deletes it. Checked after this run took its
    own lock, so of two runs started together at least one sees the other.

    Args:
        out: the output folder to check.
        option: the option's name in error messages.
        own: this run's own temporary folder (not counted as another's).

    Raises:
        UsageError: (exit 2) naming the other folder and why it is another run's.
    """
    p = Path(os.path.abspath(out))
    for anc in p.parents:
        if anc == anc.parent:
            break
        why = _run_folder_mark(anc)
        if why:
            raise UsageError(f"{option} {out}: is inside {anc}, which {why} (another run's output); a run "
                             f"replaces its folder as a whole, so nested outputs would delete each other: choose "
                             f"a folder outside {anc}")
    if not p.is_dir():
        return
    seen = 0
    for root, dirs, files in os.walk(p):
        r = Path(root)
        for f in files:
            if f.endswith(".lock"):
                raise UsageError(f"{option} {out}: holds {r / f}, the lock of another run writing inside it; "
                                 "replacing the folder would delete that run's output: wait for it, or choose "
                                 "another folder")
        for d in list(dirs):
            sub = r / d
            if own is not None and sub == own:
                dirs.remove(d)
                continue
            if _TMP_NAME.match(d) or (sub / "manifest.json").is_file() or (sub / "sweep.manifest.json").is_file():
                if sub.is_symlink():
                    continue
                raise UsageError(f"{option} {out}: holds {sub}, another run's output or temporary folder; "
                                 "replacing the folder would delete it: move it out first, or choose another folder")
            if os.path.islink(sub):
                dirs.remove(d)           # a link's target is not part of this folder
        seen += 1
        if seen > 100_000:               # a huge tree is no run's output folder: stop looking
            break


def _inside(path: Path, folder: Path) -> bool:
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
    except ValueError:
        return False
    return True


def check_inputs_outside(out: str | Path, inputs, option: str = "--out") -> None:
    """Refuse an input file inside ``OUT`` or ``OUT.interrupted`` (both are replaced as a whole).

    Args:
        out: the output folder.
        inputs: the input files as ``(option name, path)`` pairs; a ``None`` or empty path is skipped.
        option: the output option's name in error messages.

    Raises:
        UsageError: (exit 2) naming the input and the folder that would delete it.
    """
    out = Path(out)
    _, intr, _ = sibling_names(out)
    for name, path in inputs:
        if path is None or str(path) == "":
            continue
        for folder in (out, out.with_name(intr)):
            if folder.exists() and Path(path).exists() and _inside(Path(path), folder):
                raise UsageError(f"{name} {path}: is inside {folder}, which this run replaces as a whole "
                                 f"({option} {out}): the input would be deleted; copy it out of {folder} first, "
                                 "or choose another " + option)



def sibling_names(out: str | Path) -> tuple[str, str, str]:
    """The names that may appear beside ``out``: its lock, its interrupted run, its temporary folders.

    Args:
        out: the output folder.

    Returns:
        ``(lock, interrupted, temporary-directory prefix)``: ``NAME.lock``, ``NAME.interrupted``,
        ``.NAME.tmp-`` (the process ID follows).
    """
    name = Path(out).name
    return f"{name}.lock", f"{name}.interrupted", f".{name}.tmp-"


_COMMAND: list[list[str]] = []


@contextmanager
def command_line(argv: list[str]):
    """While inside: ``argv`` is the command line of the run (manifests, the inputs-inside-OUT check).

    Args:
        argv: the command line, program name first.
    """
    _COMMAND.append(list(argv))
    try:
        yield
    finally:
        _COMMAND.pop()


def current_command() -> list[str]:
    """The command line set by :func:`command_line`, else ``sys.argv``.

    Returns:
        A copy of the command line, program name first.
    """
    return list(_COMMAND[-1]) if _COMMAND else list(sys.argv)


def command_inputs(argv: list[str]) -> list[tuple[str, str]]:
    """(option, value) of every argument after the program name that names an existing file (the run's inputs).

    Args:
        argv: the command line, program name first.

    Returns:
        (option, value) pairs: ``--name=value`` split at the ``=``; a value after an option is named by it, any
        other by "argument".
    """
    out, prev = [], "argument"
    for a in argv[1:]:
        if a.startswith("--") and "=" in a:
            name, val = a.split("=", 1)
        else:
            name, val = prev, a
        prev = a if a.startswith("-") else "argument"
        try:
            if val and os.path.isfile(val):
                out.append((name, val))
        except (OSError, ValueError):
            pass
    return out
