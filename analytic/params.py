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
scenarios (:mod:`analytic.control`); open-loop experiments ignore it. The user's
values (``--set``, a TOML file) are read and applied by :mod:`analytic.overrides`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any


__all__ = ["ParameterError", "Params", "describe_range", "some_of", "names", "describe", "PAPER"]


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
            raise ParameterError(f"unknown parameter name(s) {some_of(unknown)}; known: {', '.join(names())}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Field name -> value [SI]."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def some_of(items: list, shown: int = 10) -> str:
    """The first ``shown`` items and how many more (a file of a million unknown keys is one line of message).

    Args:
        items: what a message lists.
        shown: how many of them it shows.

    Returns:
        The list's text, cut after ``shown`` items with the count of the rest.
    """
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


