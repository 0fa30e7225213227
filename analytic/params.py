"""The one parameter object shared by the analytic models and the MuJoCo robot.

Every physical number of diffbot-mj lives here, in SI units. The preset
:data:`PAPER` is Tables I and II of Dušek, Honc, Sharma (2011) *as printed*
(the paper's symbols are kept as field names; ``k_omega`` is the paper's k_ω).

Two numbers are not in the paper because the paper's model is planar and has no
contacts; the MuJoCo robot needs them: ``g`` and ``mu``. Four more describe the
robot of real parts (``physics="real"``, docs/limits.md): ``rotor_mass``,
``rotor_radius``, ``gear_sense`` and ``h_T``; five its contact law (``k_wheel``,
``c_wheel``, ``k_caster``, ``c_caster``, ``mu_caster``); the paper's world ignores them.
``T_s`` is the sample period of the discrete controller of the closed-loop
scenarios (:mod:`analytic.control`); open-loop experiments ignore it.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping


__all__ = ["ParameterError", "Params", "describe_range", "names", "describe", "PAPER", "NUMBER_RE", "parse_value",
           "parse_assignments", "read_toml", "load_toml", "explicit_overrides", "resolve", "REAL_ONLY",
           "check_used", "LAW_ONLY", "check_ignored"]


class ParameterError(ValueError):
    """A parameter value is outside its physical range, or its name is unknown.

    Args:
        message: what is wrong, naming the parameter, its value and the allowed range.
        names: the parameters the refusal is about (two or more for a check of a combination, e.g. the track
            width l_L + l_P); empty when it names none (an unknown name, a file that cannot be read).

    Attributes:
        names: as given.
    """

    def __init__(self, message: str, names: tuple[str, ...] = ()):
        super().__init__(message)
        self.names = tuple(names)


def _meta(unit: str, symbol: str, source: str, rng: str, doc: str) -> dict[str, str]:
    return {"unit": unit, "symbol": symbol, "source": source, "range": rng, "doc": doc}


# Allowed ranges, checked in __post_init__. "finite" means any finite real.
_RANGES = {
    ">0": lambda v: v > 0,
    ">=0": lambda v: v >= 0,
    "finite": lambda v: True,
    "sign": lambda v: v in (-1.0, 1.0),
}


@dataclass(frozen=True)
class Params:
    """Physical parameters of the differentially steered robot (SI units).

    The motors are identical (paper, Sec. III). Motor-side quantities (``J``,
    ``k_r``, the speeds ω_L, ω_P of the model) are on the rotor side of the
    gearbox of ratio ``p_G``; the wheel turns at ω / p_G.

    Each field's ``metadata`` holds its unit, symbol, source (with the reasoning behind a value not in the
    paper) and allowed range.

    Attributes:
        R: motor winding resistance [ohm]; Table II.
        L: motor inductance [H]; Table II.
        K: back-EMF and torque constant [N*m/A = V*s/rad]; Table II.
        R_z: internal resistance of the common supply, shared by both motors (eq. 11a,b) [ohm]; Table II.
        U_0: source voltage; motor x gets u_x * U_0 [V]; Table II.
        J: moment of inertia of rotor and gearbox, motor side [kg*m^2]; Table II.
        k_r: viscous loss of rotor and gearbox, motor side [N*m*s/rad]; Table II.
        p_G: gearbox ratio: wheel speed = motor speed / p_G (dimensionless); Table II.
        l_L: distance of the left wheel contact from point B (B: CoG projected on the axle) [m]; Table I.
        l_P: distance of the right wheel contact from point B [m]; Table I.
        l_T: distance of the centre of gravity T ahead of B (along the heading) [m]; Table I.
        l_K: distance of the caster contact K ahead of the wheel axle [m]; Table I.
        r: driving wheel radius [m]; Table I (printed as 'R', semi-diameter).
        m: total mass of the robot [kg]; Table I (printed as 'M').
        k_v: linear drag coefficient, force -k_v v_B at B [kg/s]; Table I.
        J_T: yaw moment of inertia of the robot about its centre of gravity [kg*m^2]; Table I.
        k_omega: yaw drag coefficient, torque -k_ω ω_B [N*m*s/rad]; Table I.
        g: gravity [m/s^2]; not in the paper.
        mu: wheel-ground friction coefficient of the MuJoCo robot; the paper's drag forces demand up to 11.5 (cases
            C, D) on a 1.25 kg robot, far beyond real tyres (~1): see mjcf/diffbot/README.md (dimensionless); not in
            the paper.
        rotor_mass: mass of each rotor body, counted inside m (taken out of the chassis); physics='real' only [kg];
            not in the paper.
        rotor_radius: outer radius of each rotor (its geometry); its axial inertia is the paper's J, not 0.5 m_r
            r_r^2 (which is 1.1e-5 kg*m^2 at the defaults, 2200x less): physics='real' only [m]; not in the paper.
        gear_sense: rotation sense of the gearbox: +1 the rotor turns with its wheel, -1 against it; sets the sign
            of the rotors' reaction and gyroscopic moments on the chassis; physics='real' only (dimensionless); not
            in the paper.
        h_T: height of the centre of gravity T above the ground; physics='real' places it there exactly (the paper's
            world has its own, 0.0497 m: the caster sits below the axle) [m]; not in the paper.
        T_s: sample period of the discrete controller (zero-order hold); a whole multiple of the run's dt, checked
            where a closed-loop run starts; open-loop experiments ignore it [s]; not in the paper.
        k_wheel: normal contact stiffness of each driving wheel against the floor; physics='real' with contact='law'
            only [N/m]; not in the paper.
        c_wheel: normal contact damping of each driving wheel; physics='real' with contact='law' only [N*s/m]; not
            in the paper.
        k_caster: normal contact stiffness of the caster (and of the chassis box, should it land); physics='real'
            with contact='law' only [N/m]; not in the paper.
        c_caster: normal contact damping of the caster (and of the chassis box); physics='real' with contact='law'
            only [N*s/m]; not in the paper.
        mu_caster: caster-floor friction coefficient (0: a frictionless ball, as in the paper's world);
            physics='real' with contact='law' only (dimensionless); not in the paper.

    Raises:
        ParameterError: a field that is not a finite number in its allowed range, a track width
            l_L + l_P <= 0, or both J and J_B = J_T + m l_T^2 zero.
    """

    # --- Table II: DC motors and the common supply -------------------------
    R: float = field(default=2.0, metadata=_meta("ohm", "R", "Table II", ">0", "motor winding resistance"))
    L: float = field(default=0.050, metadata=_meta("H", "L", "Table II", ">0", "motor inductance"))
    K: float = field(default=0.100, metadata=_meta(
        "N*m/A = V*s/rad", "K", "Table II", ">0", "back-EMF and torque constant"))
    R_z: float = field(default=0.200, metadata=_meta(
        "ohm", "R_z", "Table II", ">=0", "internal resistance of the common supply, shared by both motors (eq. 11a,b)"))
    U_0: float = field(default=10.0, metadata=_meta("V", "U_0", "Table II", ">0", "source voltage; motor x gets u_x * U_0"))
    J: float = field(default=0.025, metadata=_meta(
        "kg*m^2", "J", "Table II", ">=0", "moment of inertia of rotor and gearbox, motor side"))
    k_r: float = field(default=0.002, metadata=_meta(
        "N*m*s/rad", "k_r", "Table II", ">=0", "viscous loss of rotor and gearbox, motor side"))
    p_G: float = field(default=25.0, metadata=_meta(
        "1", "p_G", "Table II", ">0", "gearbox ratio: wheel speed = motor speed / p_G"))

    # --- Table I: chassis --------------------------------------------------
    l_L: float = field(default=0.040, metadata=_meta(
        "m", "l_L", "Table I", "finite", "distance of the left wheel contact from point B (B: CoG projected on the axle)"))
    l_P: float = field(default=0.060, metadata=_meta(
        "m", "l_P", "Table I", "finite", "distance of the right wheel contact from point B"))
    l_T: float = field(default=0.020, metadata=_meta(
        "m", "l_T", "Table I", "finite", "distance of the centre of gravity T ahead of B (along the heading)"))
    l_K: float = field(default=0.040, metadata=_meta(
        "m", "l_K", "Table I", "finite", "distance of the caster contact K ahead of the wheel axle"))
    r: float = field(default=0.050, metadata=_meta(
        "m", "r", "Table I (printed as 'R', semi-diameter)", ">0", "driving wheel radius"))
    m: float = field(default=1.250, metadata=_meta("kg", "m", "Table I (printed as 'M')", ">0", "total mass of the robot"))
    k_v: float = field(default=0.100, metadata=_meta(
        "kg/s", "k_v", "Table I", ">=0", "linear drag coefficient, force -k_v v_B at B"))
    J_T: float = field(default=0.550, metadata=_meta(
        "kg*m^2", "J_T", "Table I", ">=0", "yaw moment of inertia of the robot about its centre of gravity"))
    k_omega: float = field(default=1.350, metadata=_meta(
        "N*m*s/rad", "k_ω", "Table I", ">=0", "yaw drag coefficient, torque -k_ω ω_B"))

    # --- not in the paper: needed by the MuJoCo robot only ------------------
    g: float = field(default=9.81, metadata=_meta("m/s^2", "g", "not in the paper", ">0", "gravity"))
    mu: float = field(default=20.0, metadata=_meta(
        "1", "μ", "not in the paper", ">0",
        "wheel-ground friction coefficient of the MuJoCo robot; the paper's drag forces demand up to 11.5 "
        "(cases C, D) on a 1.25 kg robot, far beyond real tyres (~1): see mjcf/diffbot/README.md"))

    # --- the robot of real parts (physics="real"; docs/limits.md) ----------
    rotor_mass: float = field(default=0.1, metadata=_meta(
        "kg", "m_r", "not in the paper (a choice: a small geared DC motor's rotor)", ">0",
        "mass of each rotor body, counted inside m (taken out of the chassis); physics='real' only"))
    rotor_radius: float = field(default=0.015, metadata=_meta(
        "m", "r_r", "not in the paper (a choice)", ">0",
        "outer radius of each rotor (its geometry); its axial inertia is the paper's J, not 0.5 m_r r_r^2 "
        "(which is 1.1e-5 kg*m^2 at the defaults, 2200x less): physics='real' only"))
    gear_sense: float = field(default=1.0, metadata=_meta(
        "1", "s_G", "not in the paper (a choice)", "sign",
        "rotation sense of the gearbox: +1 the rotor turns with its wheel, -1 against it; sets the sign of "
        "the rotors' reaction and gyroscopic moments on the chassis; physics='real' only"))
    h_T: float = field(default=0.05, metadata=_meta(
        "m", "h_T", "not in the paper (planar); default = the wheel radius r of Table I", ">0",
        "height of the centre of gravity T above the ground; physics='real' places it there exactly "
        "(the paper's world has its own, 0.0497 m: the caster sits below the axle)"))

    # --- the controller (closed-loop scenarios; analytic.control) ---------
    T_s: float = field(default=0.010, metadata=_meta(
        "s", "T_s", "not in the paper (a design choice)", ">0",
        "sample period of the discrete controller (zero-order hold); a whole multiple of the run's dt, "
        "checked where a closed-loop run starts; open-loop experiments ignore it"))

    # --- the contact law of the robot of real parts (physics="real", contact="law"; docs/limits.md) ----
    # F_n = k delta + c d(delta)/dt per contact, delta the penetration; defaults: docs/limits.md "Contact law"
    k_wheel: float = field(default=6.0e4, metadata=_meta(
        "N/m", "k_w", "not in the paper: a Winkler tread of Shore-60A rubber (E 4.4 MPa, Gent 1958), 5 mm "
        "thick, 12 mm wide, on the wheel radius r, linearised at the resting load (docs/limits.md)", ">0",
        "normal contact stiffness of each driving wheel against the floor; physics='real' with contact='law' only"))
    c_wheel: float = field(default=26.0, metadata=_meta(
        "N*s/m", "c_w", "not in the paper: damping ratio 0.1 of rubber (loss factor ~0.2) at the resting "
        "load share (docs/limits.md)", ">=0",
        "normal contact damping of each driving wheel; physics='real' with contact='law' only"))
    k_caster: float = field(default=2.0e6, metadata=_meta(
        "N/m", "k_c", "not in the paper: Hertz contact of a 15 mm nylon ball (E 3 GPa, nu 0.4) on a rigid "
        "floor, linearised at the resting load (docs/limits.md)", ">0",
        "normal contact stiffness of the caster (and of the chassis box, should it land); "
        "physics='real' with contact='law' only"))
    c_caster: float = field(default=46.0, metadata=_meta(
        "N*s/m", "c_c", "not in the paper: damping ratio 0.02 of a hard polymer at the resting load share "
        "(docs/limits.md)", ">=0",
        "normal contact damping of the caster (and of the chassis box); physics='real' with contact='law' only"))
    mu_caster: float = field(default=0.0, metadata=_meta(
        "1", "mu_c", "not in the paper: the paper's caster has no influence on the motion (Sec. II)", ">=0",
        "caster-floor friction coefficient (0: a frictionless ball, as in the paper's world); "
        "physics='real' with contact='law' only"))

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(
                    f"parameter {f.name} = {value!r} is not a number (allowed: {describe_range(f)})", (f.name,))
            if not math.isfinite(value):
                raise ParameterError(f"parameter {f.name} = {value!r} is not finite (allowed: {describe_range(f)})",
                                     (f.name,))
            if not _RANGES[f.metadata["range"]](value):
                raise ParameterError(f"parameter {f.name} = {value!r} is outside its range "
                                     f"(allowed: {describe_range(f)})", (f.name,))
            object.__setattr__(self, f.name, float(value))
        if not self.l_L + self.l_P > 0:
            raise ParameterError(
                f"parameters l_L + l_P = {self.l_L!r} + {self.l_P!r} = {self.l_L + self.l_P!r}: "
                "the track width must be > 0 m", ("l_L", "l_P"))
        if not (self.J > 0 or self.J_B > 0):
            raise ParameterError(
                f"parameters J = {self.J!r} and J_B = J_T + m*l_T^2 = {self.J_B!r}: at least one inertia must be "
                "> 0 kg*m^2, otherwise the yaw dynamics have no inertia", ("J", "J_T", "m", "l_T"))

    # --- derived quantities (never stored: one source) ----------------------
    @property
    def r_G(self) -> float:
        """Reduced wheel radius r / p_G [m], eq. (13a)."""
        return self.r / self.p_G

    @property
    def J_B(self) -> float:
        """Yaw inertia about B, J_T + m l_T^2 [kg m^2], eqs. (6), (13a)."""
        return self.J_T + self.m * self.l_T**2

    @property
    def track(self) -> float:
        """Distance between the wheel contacts, l_L + l_P [m]."""
        return self.l_L + self.l_P

    def replace(self, **changes: Any) -> "Params":
        """A copy with some fields changed (validated like a new object)."""
        unknown = sorted(set(changes) - set(names()))
        if unknown:
            raise ParameterError(f"unknown parameter name(s) {_some(unknown)}; known: {', '.join(names())}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Field name -> value [SI]."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _some(items: list, shown: int = 10) -> str:
    """The first ``shown`` items and how many more (a file of a million unknown keys is one line of message)."""
    return str(items[:shown])[:-1] + f", ... and {len(items) - shown:,} more]" if len(items) > shown else str(items)


def describe_range(f: dataclasses.Field) -> str:
    """A parameter's allowed range as text, with its unit (e.g. ``> 0 ohm``; no unit for a pure number).

    Args:
        f: a field of :class:`Params` (its metadata hold ``range`` and ``unit``).

    Returns:
        The range, e.g. ``> 0``, ``>= 0``, ``any finite value`` or ``+1 or -1``, then the unit.
    """
    rng = f.metadata["range"]
    text = {">0": "> 0", ">=0": ">= 0", "finite": "any finite value", "sign": "+1 or -1"}[rng]
    unit = f.metadata["unit"]
    return f"{text}" + ("" if unit == "1" else f" {unit}")


def names() -> list[str]:
    """The parameter names, in declaration order.

    Returns:
        The names of the fields of :class:`Params`.
    """
    return [f.name for f in fields(Params)]


def describe() -> list[dict[str, str]]:
    """One row per parameter: name, unit, symbol, source, allowed range, meaning.

    Returns:
        One dict per parameter, in declaration order: its metadata, ``name``, ``range`` (as text)
        and ``default`` (its repr).
    """
    return [{"name": f.name, **f.metadata, "range": describe_range(f), "default": repr(f.default)} for f in fields(Params)]


PAPER = Params()
"""Tables I and II of the paper, as printed."""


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
        raise ParameterError(f"--params {path}: unknown parameter name(s) {_some(unknown)}; known: "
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
