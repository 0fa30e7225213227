"""Where the robot's mass sits, and where it stands: the mass layout and the support polygon.

The paper's m, l_T and J_T are the WHOLE robot's, so the wheel and caster bodies are counted inside them:

* wheels: mass ``WHEEL_MASS`` each, thin disc (spin 0.5 m_w r^2, diametral
  0.25 m_w r^2); caster ball: mass ``CASTER_MASS``, solid sphere;
* chassis: the rest of the mass, its CoG placed so that the whole robot's CoG
  is exactly T = B + l_T h, its yaw inertia so that the robot's yaw inertia
  about T is exactly J_T (parallel-axis theorem over all bodies);
* wheel hinge: armature p_G^2 J minus the wheel's own spin inertia (so the
  hinge's total inertia is p_G^2 J, the rotor+gearbox inertia reflected to
  the wheel), damping p_G^2 k_r.

The support polygon is the convex hull of the wheels' and casters' floor points L-P-K (and the outrigger
K' where the paper's world adds one); its signed margin about T decides whether it does. Both simulators
(:mod:`diffbot_mj.robot`, :mod:`diffbot_mj.drake._robot`) build their robot from this one layout. numpy only:
no simulator is imported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analytic.conventions import DEFAULT_PHYSICS
from analytic import PAPER, Params


__all__ = ["WHEEL_MASS", "CASTER_MASS", "CASTER_RADIUS", "ROLL_PITCH_FACTOR", "ModelBuildError", "MassLayout",
           "rotor_positions", "mass_layout", "LAYOUT_PARAMS", "MIN_SUPPORT_MARGIN", "outrigger_position",
           "cog_inside_support"]


WHEEL_MASS = 0.05          # kg, a modelling choice (counted inside Params.m)
CASTER_MASS = 0.01         # kg, a modelling choice (counted inside Params.m)
CASTER_RADIUS = 0.015      # m, a modelling choice (the caster has no influence on the motion)
ROLL_PITCH_FACTOR = 0.6    # chassis roll/pitch inertia = factor * its yaw inertia (not in the paper)


class ModelBuildError(ValueError):
    """The parameters cannot be realised by the MuJoCo robot (named reason)."""


@dataclass(frozen=True)
class MassLayout:
    """Where the mass sits (body frame of B: x forward, y left, z up, origin at axle height).

    Attributes:
        m_chassis: the chassis body's mass [kg] (the robot's less wheels, casters and rotors).
        chassis_com: (3,) the chassis body's centre of mass [m].
        chassis_inertia: (3,) diagonal, principal axes = body axes [kg m^2].
        wheel_inertia: (3,) (diametral, spin, diametral) in the wheel frame [kg m^2].
        caster_inertia: each caster ball's inertia [kg m^2].
        armature: the wheel hinges' armature [kg m^2]: the rotors' reflected inertia less the wheel's own
            spin inertia (0 under physics="real", where the rotors are bodies).
        damping: the wheel hinges' viscous damping, p_G^2 k_r [N m s/rad].
        physics: ``paper`` or ``real``.
        rotor_positions: ((x, y), ...) body frame, at axle height [m]; physics="real" only.
        rotor_inertia: (3,) (transverse, axial, transverse) [kg m^2]; physics="real" only.
    """

    m_chassis: float
    chassis_com: np.ndarray          # (3,)
    chassis_inertia: np.ndarray      # (3,) diagonal, principal axes = body axes
    wheel_inertia: np.ndarray        # (3,) (diametral, spin, diametral) in the wheel frame
    caster_inertia: float
    armature: float
    damping: float
    physics: str = DEFAULT_PHYSICS
    rotor_positions: tuple = ()      # ((x, y), ...) body frame, at axle height; physics="real" only
    rotor_inertia: np.ndarray | None = None   # (3,) (transverse, axial, transverse); physics="real" only


def rotor_positions(p: Params) -> tuple:
    """Rotor centres (body frame xy, at axle height): half way from B to each wheel.

    Args:
        p: the parameters (l_L, l_P).

    Returns:
        ((x, y) left, (x, y) right) [m].
    """
    return ((0.0, 0.5 * p.l_L), (0.0, -0.5 * p.l_P))


def mass_layout(p: Params, outrigger: bool = False, physics: str = DEFAULT_PHYSICS) -> MassLayout:
    """Distribute m, T and J_T over chassis, wheels, caster(s) (and rotors); raises :class:`ModelBuildError`.

    A layout whose arithmetic overflows a double (e.g. ``r = 1e300``: the wheel's inertia m_w r^2) is a
    :class:`ModelBuildError` naming the parameter that causes it: the one whose paper value, put back,
    makes the layout computable.

    Args:
        p: the whole robot's parameters (m, l_T, J_T, J, p_G, the geometry).
        outrigger: count the second caster (:func:`outrigger_position`) in the layout.
        physics: ``"paper"`` | ``"real"`` (``"real"`` adds the rotor bodies and puts the CoG at h_T).

    Returns:
        The :class:`MassLayout` of chassis, wheels, caster(s) and, under ``"real"``, rotors.

    Raises:
        ModelBuildError: the chassis would keep < 10 % of m, J_T or p_G^2 J (under ``"real"``: J) is smaller
            than what the other bodies already contribute, a rotor is not smaller than the wheel (``"real"``),
            or the arithmetic overflows.
    """
    try:
        with np.errstate(over="raise", invalid="raise"):
            lay = _mass_layout(p, outrigger, physics)
            if not all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in (
                    lay.m_chassis, lay.chassis_com, lay.chassis_inertia, lay.wheel_inertia, lay.armature,
                    lay.damping, 0.0 if lay.rotor_inertia is None else lay.rotor_inertia)):
                raise FloatingPointError("a mass or inertia is not finite")
        return lay
    except ArithmeticError as e:
        cause = e
    culprits = []
    for name in LAYOUT_PARAMS:
        if getattr(p, name) == getattr(PAPER, name):
            continue
        try:
            with np.errstate(over="raise", invalid="raise"):
                _mass_layout(p.replace(**{name: getattr(PAPER, name)}), outrigger, physics)
        except ModelBuildError:
            culprits.append(name)            # computable without it: refused for another, named reason
        except ArithmeticError:
            continue
        else:
            culprits.append(name)
    named = ", ".join(f"{n} = {getattr(p, n):g}" for n in culprits) or ", ".join(
        f"{n} = {getattr(p, n):g}" for n in LAYOUT_PARAMS if getattr(p, n) != getattr(PAPER, n))
    raise ModelBuildError(f"{named}: the robot's masses and inertias (products like m r^2) overflow a double "
                          f"({cause}); the MuJoCo robot is built for lengths and masses whose squares and products "
                          f"stay below {np.finfo(float).max:.3g} (see 'diffbot params' for the paper's values)") \
        from None


#: the parameters :func:`mass_layout` computes with (for naming the one that overflows)
LAYOUT_PARAMS = ("r", "l_L", "l_P", "l_T", "l_K", "m", "J_T", "J", "p_G", "k_r", "rotor_mass", "h_T")


def _mass_layout(p: Params, outrigger: bool, physics: str) -> MassLayout:
    """:func:`mass_layout` without the overflow guard.

    ``physics="real"``: two rotor bodies of ``p.rotor_mass`` with axial inertia
    J - I_spin(wheel) / p_G^2 (so the reflected inertia about each axle,
    wheel spin + p_G^2 x rotor axial, is the paper's p_G^2 J) and transverse
    inertia half of that, the least the triangle inequality allows (a thin disc:
    J = 0.025 kg m^2 cannot be a small solid cylinder). The chassis CoG is
    lowered or raised so the whole robot's CoG is h_T above the ground.
    """
    n_cast = 2 if outrigger else 1
    real = physics == "real"
    n_rot_mass = 2 * p.rotor_mass if real else 0.0
    m_c = p.m - 2 * WHEEL_MASS - n_cast * CASTER_MASS - n_rot_mass
    if m_c <= 0.1 * p.m:
        raise ModelBuildError(
            f"m = {p.m} kg is too small for wheels of {WHEEL_MASS} kg and casters of {CASTER_MASS} kg"
            + (f" and rotors of rotor_mass = {p.rotor_mass} kg" if real else "")
            + " (chassis would keep < 10 % of the mass)")
    a = 0.5 * (p.l_P - p.l_L)
    casters = [np.array([p.l_K, -a])] + ([outrigger_position(p)] if outrigger else [])
    wheels = [np.array([0.0, p.l_L]), np.array([0.0, -p.l_P])]
    rotors = [np.array(xy) for xy in rotor_positions(p)] if real else []
    # whole-robot CoG at T = (l_T, 0)
    first = WHEEL_MASS * sum(wheels) + CASTER_MASS * sum(casters) + p.rotor_mass * sum(rotors, np.zeros(2))
    com_xy = (p.m * np.array([p.l_T, 0.0]) - first) / m_c
    T = np.array([p.l_T, 0.0])
    I_d = 0.25 * WHEEL_MASS * p.r**2
    I_s = 0.5 * WHEEL_MASS * p.r**2
    I_k = 0.4 * CASTER_MASS * CASTER_RADIUS**2
    others = sum(I_d + WHEEL_MASS * float(np.sum((w - T) ** 2)) for w in wheels)
    others += sum(I_k + CASTER_MASS * float(np.sum((c - T) ** 2)) for c in casters)
    rotor_inertia = None
    if real:
        j_ax = p.J - I_s / p.p_G**2
        if j_ax <= 0:
            raise ModelBuildError(
                f"J = {p.J} kg m^2 is smaller than the wheel's own spin inertia reflected to the motor "
                f"({I_s / p.p_G**2:.3g} kg m^2); the rotor would need a negative inertia")
        rotor_inertia = np.array([0.5 * j_ax, j_ax, 0.5 * j_ax])
        if not p.rotor_radius < p.r:
            # the rotors sit on the wheel axle, at its height r above the floor: its geometry only, but a
            # rotor wider than the wheel would be drawn through the floor (and say nothing about J)
            raise ModelBuildError(f"rotor_radius = {p.rotor_radius:g} m: a rotor sits on the wheel axle, r = {p.r:g} m "
                                  f"above the floor; allowed 0 < rotor_radius < r = {p.r:g} m (its inertia is "
                                  "the paper's J whatever its radius)")
        others += sum(rotor_inertia[2] + p.rotor_mass * float(np.sum((c - T) ** 2)) for c in rotors)
    izz = p.J_T - others - m_c * float(np.sum((com_xy - T) ** 2))
    if izz <= 0:
        raise ModelBuildError(
            f"J_T = {p.J_T} kg m^2 is smaller than the yaw inertia the wheels, casters"
            + (", rotors" if real else "") + " and the chassis' "
            f"offset CoG already contribute about T ({p.J_T - izz:.3g} kg m^2)")
    armature = 0.0 if real else p.p_G**2 * p.J - I_s
    if armature < 0:
        raise ModelBuildError(
            f"p_G^2 J = {p.p_G**2 * p.J} kg m^2 is smaller than the wheel's own spin inertia {I_s} kg m^2")
    com_z = 0.0
    if real:
        # the wheels and rotors sit at axle height (z = 0), the casters' centres at r_c - r
        com_z = (p.m * (p.h_T - p.r) - n_cast * CASTER_MASS * (CASTER_RADIUS - p.r)) / m_c
    f = ROLL_PITCH_FACTOR
    return MassLayout(m_c, np.array([com_xy[0], com_xy[1], com_z]), np.array([f * izz, f * izz, izz]),
                      np.array([I_d, I_s, I_d]), I_k, armature, p.p_G**2 * p.k_r,
                      physics, tuple(tuple(map(float, c)) for c in rotors), rotor_inertia)


MIN_SUPPORT_MARGIN = 0.005   # m: below this static margin "auto" adds the outrigger caster


def _outrigger_candidates(p: Params) -> list[np.ndarray]:
    a = 0.5 * (p.l_P - p.l_L)
    return [np.array([p.l_K, a]),        # mirrored about the heading line (cases C, D)
            np.array([-p.l_K, -a])]      # mirrored about the axle (CoG on the axle, l_T = 0)


def outrigger_position(p: Params) -> np.ndarray:
    """Second frictionless caster (body frame xy): the candidate with the larger support margin.

    Args:
        p: the parameters (the geometry and the CoG).

    Returns:
        (2,) its position (x, y) [m]: the caster mirrored about the heading line or about the axle.
    """
    best, best_m = None, -np.inf
    for c in _outrigger_candidates(p):
        mg = _support_margin(p, [c])
        if mg > best_m + 1e-12:
            best, best_m = c, mg
    return best


def cog_inside_support(p: Params, outrigger: bool = False) -> tuple[bool, float]:
    """Is T strictly inside the support polygon L-P-K(-K')? Returns (inside, signed margin [m]).

    Args:
        p: the parameters (contact points L, P, K and the CoG T from the geometry).
        outrigger: add the outrigger caster K' (:func:`outrigger_position`) to the support points.

    Returns:
        ``(inside, margin)``: whether T is strictly inside, and its signed distance from the polygon's
        boundary [m] (> 0: inside).
    """
    margin = _support_margin(p, [outrigger_position(p)] if outrigger else [])
    return margin > 0, margin


def _support_margin(p: Params, extra: list) -> float:
    """Signed distance of T from the boundary of the convex hull of the support points (> 0: inside)."""
    a = 0.5 * (p.l_P - p.l_L)
    pts = [np.array([0.0, p.l_L]), np.array([0.0, -p.l_P]), np.array([p.l_K, -a])] + list(extra)
    poly = _hull(np.array(pts))                      # counter-clockwise
    T = np.array([p.l_T, 0.0])
    margins = []
    for k in range(len(poly)):
        e0, e1 = poly[k], poly[(k + 1) % len(poly)]
        e = e1 - e0
        nrm = np.array([e[1], -e[0]]) / np.linalg.norm(e)   # outward normal for ccw
        margins.append(-float(nrm @ (T - e0)))
    return min(margins)


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull (Andrew's monotone chain), counter-clockwise, collinear points dropped."""
    P = sorted(set(map(tuple, np.round(pts, 15))))
    if len(P) < 3:
        return np.array(P)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])

