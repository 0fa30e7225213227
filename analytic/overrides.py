"""The user's parameter values: ``--set NAME=VALUE`` and a TOML file, read, checked and applied to a base.

:func:`parse_value` and :func:`parse_assignments` read ``--set`` (plain ASCII decimal numbers only,
:data:`NUMBER_RE`: the native plugin parses its attributes the same way); :func:`read_toml` and
:func:`load_toml` a parameter file (top-level ``name = value`` or one ``[params]`` table); :func:`resolve` applies
the file, then the assignments, to :data:`~analytic.params.PAPER` or another base, and
:func:`explicit_overrides` says which names the user set. :func:`check_used` and :func:`check_ignored` refuse a
value the chosen world would ignore (the real robot's :data:`REAL_ONLY` fields in the paper's world, the contact
law's :data:`LAW_ONLY` under another contact). Every refusal is a :class:`~analytic.params.ParameterError`
naming the parameter, its value and the allowed range, and the file it came from.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Mapping

from .params import PAPER, ParameterError, Params, names, some_of

__all__ = ["NUMBER_RE", "parse_value", "parse_assignments", "read_toml", "load_toml", "explicit_overrides", "resolve",
           "REAL_ONLY", "check_used", "LAW_ONLY", "check_ignored"]


#: The numbers a parameter accepts as text (``--set``, the plugin's MJCF attributes):
#: plain ASCII decimal floats, blanks around them ignored (str.strip()). Python's
#: float() would also take "1_0", "inf", "nan" and Unicode digits; refusing them
#: keeps the CLI and the native plugin's parser in agreement (fuzzed against each
#: other in tests/test_plugin_parse.py).
NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def parse_value(name: str, text: str) -> float:
    """Parse one ``--set name=value`` value (a plain ASCII decimal number); errors name the parameter.

    Args:
        name: the parameter's name (for the error message).
        text: the value as given; blanks around it are allowed.

    Returns:
        The value.

    Raises:
        ParameterError: not ASCII, not a plain decimal number, or not finite as a double.
    """
    if not text.isascii():
        # str.strip() would drop Unicode spaces and float() take Unicode digits: the
        # native plugin's parser refuses both, so the command line does too
        raise ParameterError(f"parameter {name} = {text!r} is not a number (a plain decimal, e.g. 0.2 or 2e-3; "
                             "ASCII only)")
    t = text.strip()
    if not NUMBER_RE.fullmatch(t):
        raise ParameterError(f"parameter {name} = {text!r} is not a number (a plain decimal, e.g. 0.2 or 2e-3)")
    v = float(t)
    if not math.isfinite(v):
        raise ParameterError(f"parameter {name} = {text!r} overflows a double (not finite)")
    return v


def parse_assignments(items: list[str] | tuple[str, ...]) -> dict[str, float]:
    """``["R=2.5", "l_T=0"]`` -> ``{"R": 2.5, "l_T": 0.0}``; unknown names and repeats fail.

    Args:
        items: ``name=value`` strings, as given to ``--set``.

    Returns:
        {name: value}, in the order given.

    Raises:
        ParameterError: an item without ``=`` or a name, an unknown name, a name given twice, a bad value.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"--set {item!r}: expected name=value, e.g. --set R_z=0")
        if name not in names():
            raise ParameterError(f"unknown parameter name {name!r} in --set {item!r}; known: {', '.join(names())}")
        if name in out:
            raise ParameterError(f"--set {name} is given twice ({out[name]!r} and {value.strip()!r}); give it once")
        out[name] = parse_value(name, value)
    return out


def read_toml(path: str | Path) -> dict[str, float]:
    """The parameter overrides of a TOML file: top-level ``name = value`` or one ``[params]`` table.

    Refused (never ignored): a missing or unreadable file, invalid TOML, a table
    other than ``[params]``, top-level keys beside a ``[params]`` table, unknown
    names, and values that are not numbers.

    Args:
        path: the TOML file (a regular file; an empty path, a FIFO or a device is refused).

    Returns:
        {name: value} as floats, in the file's order.

    Raises:
        ParameterError: any of the refusals above, or a value that is not finite as a double.
    """
    import os
    import stat

    if str(path) == "":
        raise ParameterError("--params is empty: name a TOML file, or drop the option")
    try:
        mode = os.stat(path).st_mode
    except OSError:
        mode = None                          # open() below names the reason
    if mode is not None and not stat.S_ISDIR(mode) and not stat.S_ISREG(mode):
        # a FIFO or a device would block, or never end: only a file on disk is read
        raise ParameterError(f"--params {path}: is {'a FIFO' if stat.S_ISFIFO(mode) else 'a device or socket'}, "
                             "not a regular file; give a TOML file on disk")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"--params {path}: no such file") from None
    except IsADirectoryError:
        raise ParameterError(f"--params {path}: is a directory, expected a TOML file") from None
    except OSError as e:
        raise ParameterError(f"--params {path}: cannot read it: {e.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ParameterError(f"--params {path}: not valid TOML: {e}") from None
    except ValueError as e:                  # e.g. an integer longer than Python converts (4300 digits)
        raise ParameterError(f"--params {path}: a value cannot be read: {e}") from None
    tables = [k for k, v in data.items() if isinstance(v, Mapping)]
    if "params" in data:
        if not isinstance(data["params"], Mapping):
            raise ParameterError(f"--params {path}: 'params' must be a table [params], got {data['params']!r}")
        beside = sorted(set(data) - {"params"})
        if beside:
            raise ParameterError(f"--params {path}: key(s) {beside} beside the [params] table; put every "
                                 "parameter inside [params] (or all at top level, without [params])")
        data = dict(data["params"])
        tables = [k for k, v in data.items() if isinstance(v, Mapping)]
    if tables:
        raise ParameterError(f"--params {path}: table(s) {['[' + t + ']' for t in tables]} are not parameters; "
                             "use top-level name = value or one [params] table")
    unknown = sorted(set(data) - set(names()))
    if unknown:
        raise ParameterError(f"--params {path}: unknown parameter name(s) {some_of(unknown)}; known: "
                             f"{', '.join(names())}")
    out = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"--params {path}: parameter {key} = {value!r} is not a number")
        try:
            v = float(value)
        except OverflowError:
            v = math.inf
        if not math.isfinite(v):
            shown = (f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits" if isinstance(value, int)
                     else repr(value))
            raise ParameterError(f"--params {path}: parameter {key} = {shown} is not finite (a double cannot "
                                 "hold it); give a value in the range 'diffbot params' lists")
        out[key] = v
    return out


def load_toml(path: str | Path, base: Params = PAPER) -> Params:
    """``base`` with the overrides of a TOML file (see :func:`read_toml`).

    Args:
        path: the TOML file.
        base: the parameters the file's values replace.

    Returns:
        The parameters.

    Raises:
        ParameterError: the file is refused, or a value is out of its parameter's range.
    """
    return base.replace(**read_toml(path))


#: the parameters only the robot of real parts uses (``physics="real"``); every other world ignores them
REAL_ONLY = ("rotor_mass", "rotor_radius", "gear_sense", "h_T", "k_wheel", "c_wheel", "k_caster", "c_caster",
             "mu_caster")


def check_used(explicit, world: str) -> None:
    """Refuse a parameter the user set that ``world`` ignores (a value that changes nothing is a mistake).

    Args:
        explicit: the names the user set (``--params``, ``--set``, ``--grid``).
        world: what runs them, e.g. ``"--physics paper"`` or ``"--model rigid"`` (anything but the real world).

    Raises:
        ParameterError: naming the parameters and the world that ignores them.
    """
    unused = [n for n in REAL_ONLY if n in explicit]
    if unused:
        raise ParameterError(f"{', '.join(unused)} {'is' if len(unused) == 1 else 'are'} used by the robot of real "
                             f"parts only (--physics real); {world} ignores {'it' if len(unused) == 1 else 'them'}, "
                             "so the value would change nothing: drop it, or add --physics real")


#: the parameters only the stated contact law uses (``physics="real"``, ``contact="law"``): the runs that
#: put both simulators on it (compare or sweep with Drake beside MuJoCo on the robot of real parts)
LAW_ONLY = ("k_wheel", "c_wheel", "k_caster", "c_caster", "mu_caster")


def check_ignored(explicit, ignored, world: str, why: str) -> None:
    """Refuse a parameter the user set that this run ignores (a value that changes nothing is a mistake).

    Args:
        explicit: the names the user set (``--params``, ``--set``, ``--grid``).
        ignored: the names this run does not use.
        world: what runs, e.g. ``"simulate --model mujoco --physics real"``.
        why: where the names are used, e.g. ``"used by the closed-loop controller only"``.

    Raises:
        ParameterError: naming the parameters, where they are used and the run that ignores them.
    """
    unused = [n for n in ignored if n in explicit]
    if unused:
        one = len(unused) == 1
        raise ParameterError(f"{', '.join(unused)} {'is' if one else 'are'} {why}; {world} ignores "
                             f"{'it' if one else 'them'}, so the value would change nothing: drop "
                             f"{'it' if one else 'them'}")


def explicit_overrides(toml: str | Path | None = None,
                       assignments: list[str] | tuple[str, ...] = ()) -> dict[str, float]:
    """What the user set, by name: the TOML file's values, then ``--set`` (which wins).

    Args:
        toml: the TOML file; None: none.
        assignments: ``name=value`` strings of ``--set``.

    Returns:
        {name: value} of everything set; values are not range-checked here.

    Raises:
        ParameterError: the file or an assignment is refused.
    """
    changes = dict(read_toml(toml)) if toml is not None else {}
    changes.update(parse_assignments(list(assignments)))
    return changes


def resolve(toml: str | Path | None = None, assignments: list[str] | tuple[str, ...] = (),
            base: Params = PAPER, **overrides: float) -> Params:
    """Base preset, then the TOML file, then ``--set`` items, then keyword overrides.

    Args:
        toml: the TOML file; None: none.
        assignments: ``name=value`` strings of ``--set``.
        base: the preset everything applies on top of.
        **overrides: parameter values by name, applied last.

    Returns:
        The parameters (``base`` itself when nothing is changed).

    Raises:
        ParameterError: the file or an assignment is refused, or a value is out of range (naming the file
            when the value came from it).
    """
    from_file = dict(read_toml(toml)) if toml is not None else {}
    changes = dict(from_file)
    changes.update(parse_assignments(list(assignments)))
    changes.update(overrides)
    try:
        return base.replace(**changes) if changes else base
    except ParameterError as e:
        # a refused value (or combination) that the file set: name the file it came from
        if any(n in from_file and changes.get(n) == from_file[n] for n in e.names):
            raise ParameterError(f"--params {toml}: {e}", e.names) from None
        raise
