"""Build the MuJoCo robot from a :class:`analytic.Params` object.

The MJCF files in ``mjcf/diffbot/`` give the structure (bodies, joints, geoms,
classes, names, contact and solver options); this module loads them through
``mujoco.MjSpec`` and overwrites every number that depends on the parameters.
No XML string is templated.

Mass bookkeeping (the paper's m, l_T and J_T are the WHOLE robot's, so the
wheel and caster bodies are counted inside them):

* wheels: mass ``WHEEL_MASS`` each, thin disc (spin 0.5 m_w r^2, diametral
  0.25 m_w r^2); caster ball: mass ``CASTER_MASS``, solid sphere;
* chassis: the rest of the mass, its CoG placed so that the whole robot's CoG
  is exactly T = B + l_T h, its yaw inertia so that the robot's yaw inertia
  about T is exactly J_T (parallel-axis theorem over all bodies);
* wheel hinge: armature p_G^2 J minus the wheel's own spin inertia (so the
  hinge's total inertia is p_G^2 J, the rotor+gearbox inertia reflected to
  the wheel), damping p_G^2 k_r.

Two physics variants (docs/limits.md):

* ``"paper"`` -- the world that makes the paper's assumptions true (mu from
  Params, stiff contacts, an outrigger caster where the robot would tip, the
  rotor inertia as a hinge armature that pushes nothing back on the chassis).
* ``"real"`` -- a robot of real parts: each rotor is a body on its own hinge in
  the chassis, geared to its wheel by a joint equality (ratio gear_sense p_G),
  so its reaction (J dw/dt, pitch) and gyroscopic (J w w_B, roll) moments act on
  the chassis; every robot-floor contact obeys the stated contact law of Params
  (``contact="law"``, the default here; ``contact="solver"`` keeps MuJoCo's default
  contact softness and impratio), no outrigger, the CoG at height h_T, and a
  chassis collision box so a tipped robot lands.
  The total inertia about each wheel axle is the paper's p_G^2 J either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_PHYSICS
from analytic.conventions import INTEGRATORS as _INTEGRATOR_NAMES, MOTORS, PHYSICS
from analytic import PAPER, Params

from .resources import mjcf_dir


__all__ = ["MJCF_DIR", "SCENE_XML", "WHEEL_MASS", "CASTER_MASS", "CASTER_RADIUS", "ROLL_PITCH_FACTOR",
           "WHEEL_HALF_WIDTH", "INTEGRATORS", "MOTORS", "PHYSICS", "ModelBuildError", "MassLayout", "rotor_positions",
           "mass_layout", "MIN_SUPPORT_MARGIN", "outrigger_position", "cog_inside_support", "BuiltModel",
           "STAND_HEIGHT", "CONTACTS", "LAW_SETTLE_RATE", "default_contact", "LAW_IMPEDANCE", "LAW_IMPRATIO", "contact_law_of", "build_spec", "build_model",
           "inertia_report"]


# package data (the repository's top-level mjcf/), wherever diffbot-mj is installed
MJCF_DIR = mjcf_dir()
SCENE_XML = MJCF_DIR / "scene.xml"

WHEEL_MASS = 0.05          # kg, a modelling choice (counted inside Params.m)
CASTER_MASS = 0.01         # kg, a modelling choice (counted inside Params.m)
CASTER_RADIUS = 0.015      # m, a modelling choice (the caster has no influence on the motion)
ROLL_PITCH_FACTOR = 0.6    # chassis roll/pitch inertia = factor * its yaw inertia (not in the paper)
WHEEL_HALF_WIDTH = 0.006   # m, a modelling choice: the visual disc, and the real variant's collision ellipsoid

#: analytic.conventions.INTEGRATORS -> MuJoCo's enum
INTEGRATORS = {name: getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}") for name in _INTEGRATOR_NAMES}


class ModelBuildError(ValueError):
    """The parameters cannot be realised by the MuJoCo robot (named reason)."""


@dataclass(frozen=True)
class MassLayout:
    """Where the mass sits (body frame of B: x forward, y left, z up, origin at axle height)."""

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
    """Rotor centres (body frame xy, at axle height): half way from B to each wheel."""
    return ((0.0, 0.5 * p.l_L), (0.0, -0.5 * p.l_P))


def mass_layout(p: Params, outrigger: bool = False, physics: str = DEFAULT_PHYSICS) -> MassLayout:
    """Distribute m, T and J_T over chassis, wheels, caster(s) (and rotors); raises :class:`ModelBuildError`.

    A layout whose arithmetic overflows a double (e.g. ``r = 1e300``: the wheel's inertia m_w r^2) is a
    :class:`ModelBuildError` naming the parameter that causes it: the one whose paper value, put back,
    makes the layout computable.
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
    """Second frictionless caster (body frame xy): the candidate with the larger support margin."""
    best, best_m = None, -np.inf
    for c in _outrigger_candidates(p):
        mg = _support_margin(p, [c])
        if mg > best_m + 1e-12:
            best, best_m = c, mg
    return best


def cog_inside_support(p: Params, outrigger: bool = False) -> tuple[bool, float]:
    """Is T strictly inside the support polygon L-P-K(-K')? Returns (inside, signed margin [m])."""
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


@dataclass
class BuiltModel:
    """The compiled model plus what the runner needs to know about it."""

    model: mujoco.MjModel
    params: Params
    motor: str
    integrator: str
    outrigger: bool
    layout: MassLayout
    ids: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    contact_timeconst: float = 0.0
    physics: str = DEFAULT_PHYSICS
    contact: str = "solver"           # CONTACTS: what build_model resolved


STAND_HEIGHT = 0.1   # m: on the test stand the wheels hang this far above the floor

#: ``build_model(contact=...)``: ``"solver"`` the world's solver setting (paper: stiff, 2 dt;
#: real: MuJoCo's defaults), ``"law"`` the physical contact law of Params (physics="real" only);
#: the default (None) is :func:`default_contact`'s
CONTACTS = ("solver", "law")
#: Constant impedance d of the law's contacts. MuJoCo's soft constraint obeys
#: f = (a_ref - a_1) / R with R = (1 - d)/d * A_hat: besides the stiffness and damping it adds a
#: virtual mass 1/R = d / ((1 - d) A_hat) to the contact (A_hat ~ 1/m of the robot body): at
#: d = 1e-3 that is 0.1 % of the robot's mass per contact (0.15 % on the heave frequency).
LAW_IMPEDANCE = 1e-3
#: impratio of the law's world: the friction rows get R_t = R_n / impratio = 1e-3 A_hat, as stiff as
#: a normal row at d = 0.999, so the wheels roll (the law says nothing about a tangential compliance)
LAW_IMPRATIO = 1e6


#: Velocity bleed [1/s] of the settle before t = 0 under the contact law. The law's damping leaves the
#: resting robot's pitch mode (the rotors' reflected inertia about the axle on the contacts' springs,
#: ~4 Hz) with a damping ratio of ~2e-4: a plain 0.5 s settle stops mid-swing (fig9: caster 10.24 N at
#: t = 0 against its static 6.13 N in MuJoCo, 9.67 N in Drake). 40/s damps that mode near critically;
#: the settle is not part of the run, so how it gets to rest does not matter, only that it does.
LAW_SETTLE_RATE = 40.0


def default_contact(physics: str, contact_timeconst: float | None = None) -> str:
    """The contact a world gets unless told: the robot of real parts obeys the stated law of Params
    (``"law"``, the same in both simulators), unless a solver time constant is asked for (a study of
    MuJoCo's own soft contact); the paper's world keeps its stiff solver contact (``"solver"``)."""
    return "law" if physics == "real" and contact_timeconst is None else "solver"


def contact_law_of(p: Params, kind: str) -> tuple[float, float, float]:
    """The stated law of a contact kind: (stiffness [N/m], damping [N s/m], friction coefficient [1]).

    ``kind``: ``"wheel"`` | ``"caster"`` | ``"chassis"`` (the chassis box lands with the caster's law).
    """
    if kind == "wheel":
        return p.k_wheel, p.c_wheel, p.mu
    if kind in ("caster", "chassis"):
        return p.k_caster, p.c_caster, (p.mu_caster if kind == "caster" else p.mu)
    raise ValueError(f"unknown contact kind {kind!r}; known: wheel, caster, chassis")


def _kind_of(geom_name: str) -> str:
    return geom_name.split("_")[-2] if geom_name.endswith("_wheel_collision") else geom_name.split("_")[0]


def build_spec(p: Params = PAPER, motor: str = "callback", outrigger: bool = False,
               stand: bool = False, physics: str = DEFAULT_PHYSICS, gear_timeconst: float = 0.002,
               plugin_drag: bool = True) -> mujoco.MjSpec:
    """The MjSpec of scene.xml with every Params-dependent number set.

    ``stand=True``: the chassis is fixed to the world (free joint deleted) with
    the wheels in the air: each motor then drives only its own wheel, eq. (11)
    and (12) with M = 0, a linear ODE with an exact solution (motor tests).
    ``physics``: ``"paper"`` | ``"real"`` (module docstring); ``gear_timeconst``:
    solref time constant of the rotor-wheel gear equality [s] (``"real"`` only);
    ``plugin_drag``: under ``motor="plugin"``, whether the plugin instance also applies the
    chassis drag (``False``: no drag at all, for tests that isolate it).
    """
    if motor not in MOTORS:
        raise ValueError(f"unknown motor {motor!r}; known: {', '.join(MOTORS)}")
    if physics not in PHYSICS:
        raise ValueError(f"unknown physics {physics!r}; known: {', '.join(PHYSICS)}")
    if physics == "real" and outrigger:
        raise ValueError("physics='real' has no outrigger caster (where the robot tips, it tips)")
    lay = mass_layout(p, outrigger, physics)
    s = mujoco.MjSpec.from_file(str(SCENE_XML))
    s.option.gravity = [0.0, 0.0, -p.g]
    a = 0.5 * (p.l_P - p.l_L)

    ch = s.body("chassis")
    ch.pos = [0.0, 0.0, p.r + (STAND_HEIGHT if stand else 0.0)]
    if stand:
        s.delete(s.joint("root"))
    ch.mass = lay.m_chassis
    ch.ipos = lay.chassis_com
    ch.iquat = [1.0, 0.0, 0.0, 0.0]
    ch.inertia = lay.chassis_inertia
    ch.explicitinertial = True
    s.site("T").pos = [p.l_T, 0.0, 0.0]
    vis = s.geom("chassis_visual")
    x0, x1 = min(0.0, p.l_K) - 0.02, max(p.l_K, p.l_T, 0.0) + 0.02
    y0, y1 = -p.l_P + 0.01, p.l_L - 0.01
    vis.pos = [0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.3 * p.r]
    vis.size = [0.5 * (x1 - x0), max(0.5 * (y1 - y0), 0.005), 0.2 * p.r]

    for side, y in (("left", p.l_L), ("right", -p.l_P)):
        w = s.body(f"{side}_wheel")
        w.pos = [0.0, y, 0.0]
        w.mass = WHEEL_MASS
        w.ipos = [0.0, 0.0, 0.0]
        w.inertia = lay.wheel_inertia
        w.explicitinertial = True
        j = s.joint(f"{side}_wheel_joint")
        j.armature = lay.armature
        j.damping = [lay.damping, 0.0, 0.0]
        g = s.geom(f"{side}_wheel_collision")
        g.size = [p.r, 0.0, 0.0]
        g.friction = [p.mu, 0.0, 0.0]
        s.geom(f"{side}_wheel_visual").size = [p.r, WHEEL_HALF_WIDTH, 0.0]

    def place_caster(body, xy):
        body.pos = [xy[0], xy[1], CASTER_RADIUS - p.r]
        body.mass = CASTER_MASS
        body.ipos = [0.0, 0.0, 0.0]
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.inertia = [lay.caster_inertia] * 3
        body.explicitinertial = True

    place_caster(s.body("caster"), [p.l_K, -a])
    s.geom("caster_collision").size = [CASTER_RADIUS, 0.0, 0.0]
    if outrigger:
        ob = ch.add_body(name="outrigger")
        place_caster(ob, outrigger_position(p))
        ob.add_geom(default=s.find_default("caster"), name="outrigger_collision")
        ob.add_geom(default=s.find_default("visual"), name="outrigger_visual", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[CASTER_RADIUS, 0, 0], rgba=[0.9, 0.5, 0.1, 1])

    for side in ("left", "right"):
        act = s.actuator(f"{side}_motor")
        act.gear = [p.p_G, 0, 0, 0, 0, 0]
        if motor in ("callback", "plugin"):
            act.dyntype = mujoco.mjtDyn.mjDYN_USER
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_NONE
            gp = np.zeros(10)
            gp[0] = p.K
            act.gainprm = gp
        else:
            # MuJoCo's own DC motor: ctrl = terminal voltage u*U_0, act = current.
            # It has no shared supply resistance R_z (see README.md).
            act.set_to_dcmotor(motorconst=[p.K, p.K], resistance=p.R, inductance=[p.L, 0.0])
    if motor == "plugin":
        # the native diffbot.dcmotor: ONE instance for both actuators, drag included
        from . import native

        native.apply_to_spec(s, p, drag=plugin_drag)
    if physics == "real":
        _make_real(s, p, lay, gear_timeconst)
    return s


def _make_real(s: mujoco.MjSpec, p: Params, lay: MassLayout, gear_timeconst: float) -> None:
    """Rotor bodies geared to the wheels, MuJoCo's default contact (build_model replaces it by the law unless
    ``contact="solver"``), a chassis that can land."""
    ch = s.body("chassis")
    fresh = mujoco.MjSpec()           # MuJoCo's own defaults, not numbers written here
    for side, xy in zip(("left", "right"), lay.rotor_positions):
        rb = ch.add_body(name=f"{side}_rotor", pos=[xy[0], xy[1], 0.0])
        rb.mass = p.rotor_mass
        rb.ipos = [0.0, 0.0, 0.0]
        rb.iquat = [1.0, 0.0, 0.0, 0.0]
        rb.inertia = lay.rotor_inertia
        rb.explicitinertial = True
        rb.add_joint(name=f"{side}_rotor_joint", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        rb.add_geom(default=s.find_default("visual"), name=f"{side}_rotor_visual",
                    type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[p.rotor_radius, 0.005, 0],
                    quat=[math.sqrt(0.5), math.sqrt(0.5), 0, 0], rgba=[0.8, 0.5, 0.2, 1])
        # rotor angle = gear_sense * p_G * wheel angle: the gearbox as a joint equality
        data = np.zeros(len(fresh.add_equality().data))
        data[1] = p.gear_sense * p.p_G
        s.add_equality(name=f"{side}_gear", type=mujoco.mjtEq.mjEQ_JOINT, objtype=mujoco.mjtObj.mjOBJ_JOINT,
                       name1=f"{side}_rotor_joint", name2=f"{side}_wheel_joint", data=data,
                       solref=[gear_timeconst, 1.0], solimp=[0.9999, 0.9999, 0.001, 0.5, 2.0])
    for side in ("left", "right"):
        # A sphere of radius r is a knife-edge wheel only while upright: rolled by phi it
        # still touches below its centre, so a CoG at axle height balances on one wheel
        # (measured: case C resting on the left wheel alone). A thin ellipsoid (r, w, r)
        # rolls on the same circle but, tilted, touches near its rim like a disc.
        g = s.geom(f"{side}_wheel_collision")
        g.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
        g.size = [p.r, WHEEL_HALF_WIDTH, p.r]
    vis = s.geom("chassis_visual")
    ch.add_geom(default=s.find_default("collision"), name="chassis_collision", type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=list(vis.pos), size=list(vis.size), condim=3, friction=[p.mu, 0.0, 0.0])
    for g in s.geoms:
        if g.name.endswith("_collision"):
            g.solref = fresh.default.geom.solref.copy()
            g.solimp = fresh.default.geom.solimp.copy()
    s.option.impratio = fresh.option.impratio


def build_model(p: Params = PAPER, dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR, motor: str = "callback",
                outrigger: bool | str = "auto", contact_timeconst: float | None = None,
                stand: bool = False, physics: str = DEFAULT_PHYSICS, refsafe: bool | str = "auto",
                cone: str | None = None, spec_hook=None, plugin_drag: bool = True, contact: str | None = None) -> BuiltModel:
    """Compile the robot for ``p``.

    Args:
        outrigger: ``"auto"`` adds a second frictionless caster only when the CoG T
            is outside the paper's L-P-K support triangle (cases C, D), ``True``
            / ``False`` force it. The addition is recorded in ``notes``.
        contact_timeconst: solref time constant of the wheel and caster contacts
            [s]; default 2 dt under ``"paper"`` (below it MuJoCo's ``refsafe`` clamp
            silently raises it to 2 dt); under ``"real"`` giving one selects the solver
            contact, ``contact="solver"`` without one MuJoCo's default solref (0.02 s).
            See README.md "Contacts".
        physics: ``"paper"`` (default) | ``"real"``; see the module docstring and
            docs/limits.md. Under ``"real"`` ``outrigger`` must be ``"auto"`` or
            ``False`` (there is none).
        refsafe: ``"auto"`` disables MuJoCo's refsafe clamp exactly when the contact
            time constant is below 2 dt (otherwise a rerun with a smaller one would be
            silently identical); ``True`` / ``False`` force it.
        cone: ``None`` (the scene's elliptic cone) | ``"elliptic"`` | ``"pyramidal"``.
        spec_hook: optional ``f(spec)`` applied to the finished MjSpec before it is
            compiled (the runner adds its recording sensors there: they read the
            physics, they do not change it).
        contact: ``None`` (default: :func:`default_contact`, the law under ``"real"``) |
            ``"solver"`` (the world's solver setting, as ``contact_timeconst`` says) |
            ``"law"``: every robot-floor pair obeys the contact law of ``p``
            (:func:`contact_law_of`), F_n = k delta + c d(delta)/dt, Coulomb friction mu;
            ``physics="real"`` only, and not together with ``contact_timeconst``.
            docs/limits.md "Contact law" derives the mapping.
    """
    if physics not in PHYSICS:
        raise ValueError(f"unknown physics {physics!r}; known: {', '.join(PHYSICS)}")
    if cone not in (None, "elliptic", "pyramidal"):
        raise ValueError(f"unknown cone {cone!r}; known: elliptic, pyramidal")
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}; known: {', '.join(INTEGRATORS)}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} s must be > 0 s")
    if contact is None:
        contact = default_contact(physics, contact_timeconst)
    if contact not in CONTACTS:
        raise ValueError(f"unknown contact {contact!r}; known: {', '.join(CONTACTS)}")
    if contact == "law" and physics != "real":
        raise ValueError("contact='law' is the robot of real parts' contact (physics='real'); the paper's world "
                         "keeps its stiff solver contact")
    if contact == "law" and cone == "pyramidal":
        raise ValueError("contact='law' states Coulomb friction, the elliptic cone; with cone='pyramidal' MuJoCo's "
                         "pyramid rows do not carry the law's normal stiffness (measured: the settled fig9 robot "
                         "carries 0 N): use cone='elliptic', or contact='solver'")
    if contact == "law" and contact_timeconst is not None:
        raise ValueError(f"contact='law' sets the contacts from Params; contact_timeconst = {contact_timeconst!r} s "
                         "would override them: give one of the two")
    notes = []
    inside, margin = cog_inside_support(p)
    if physics == "real":
        if outrigger is True:
            raise ValueError("physics='real' has no outrigger caster (where the robot tips, it tips)")
        outrigger = False
        if margin < MIN_SUPPORT_MARGIN:
            notes.append(f"support: CoG T is {'outside' if not inside else 'inside'} the L-P-K support triangle "
                         f"(margin {margin * 1e3:.1f} mm); physics='real' adds no outrigger: the robot may tip")
    if outrigger == "auto":
        outrigger = margin < MIN_SUPPORT_MARGIN
    outrigger = bool(outrigger)
    if outrigger:
        notes.append(
            f"support: CoG T is {'outside' if not inside else 'inside'} the L-P-K support triangle "
            f"(margin {margin * 1e3:.1f} mm); a second frictionless caster (outrigger) at "
            f"{outrigger_position(p).tolist()} m (body frame) was added so the robot can stand")
    s = build_spec(p, motor, outrigger, stand, physics, gear_timeconst=2.0 * dt, plugin_drag=plugin_drag)
    s.option.timestep = dt
    s.option.integrator = INTEGRATORS[integrator]
    if contact == "law":
        tc = float("nan")       # no time constant: a stiffness and a damping per pair
        _law_pairs(s, p)
    elif physics == "real" and contact_timeconst is None:
        tc = float(mujoco.MjSpec().default.geom.solref[0])
    else:
        tc = 2.0 * dt if contact_timeconst is None else float(contact_timeconst)
        if not (math.isfinite(tc) and tc > 0):
            raise ValueError(f"contact_timeconst = {contact_timeconst!r} s must be > 0 s")
        for g in s.geoms:
            if g.name.endswith("_collision") and g.name != "chassis_collision":
                g.solref = [tc, 1.0]
    if refsafe == "auto":
        refsafe = contact == "law" or not tc < 2.0 * dt
    if not refsafe:
        s.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    if cone is not None:
        s.option.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    if spec_hook is not None:
        spec_hook(s)
    m = s.compile()
    if contact == "law":
        _law_solref(m, p, dt)
    ids = {
        "chassis": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis"),
        "left_wheel": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left_wheel"),
        "right_wheel": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "right_wheel"),
        "caster": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "caster"),
        "site_B": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "B"),
        "floor": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
        "geom_L": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_wheel_collision"),
        "geom_P": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "right_wheel_collision"),
        "geom_K": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "caster_collision"),
        "geom_K2": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "outrigger_collision") if outrigger else -1,
        "act_L": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_motor"),
        "act_P": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "right_motor"),
        "jnt_L": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left_wheel_joint"),
        "jnt_P": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "right_wheel_joint"),
    }
    if physics == "real":
        ids.update({
            "jnt_rotor_L": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left_rotor_joint"),
            "jnt_rotor_P": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "right_rotor_joint"),
            "geom_chassis": mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis_collision"),
        })
    bm = BuiltModel(m, p, motor, integrator, outrigger, mass_layout(p, outrigger, physics), ids, notes,
                    physics=physics)
    bm.contact_timeconst = tc
    bm.contact = contact
    return bm


def _law_pairs(s: mujoco.MjSpec, p: Params) -> None:
    """One explicit floor pair per robot collision geom, carrying its kind's law (numbers: :func:`_law_solref`).

    Explicit pairs take their solref, solimp, friction and condim from the pair alone, so no
    mixing rule of MuJoCo's (solmix average, larger friction, priority) stands between the law and
    the contact; the geoms' dynamic floor contacts are switched off (conaffinity 0).
    """
    d = LAW_IMPEDANCE
    for g in list(s.geoms):
        if not g.name.endswith("_collision"):
            continue
        _, _, mu = contact_law_of(p, _kind_of(g.name))
        g.conaffinity = 0
        g.contype = 0
        condim = 3 if mu > 0 else 1
        s.add_pair(name=f"floor_{g.name}", geomname1="floor", geomname2=g.name, condim=condim,
                   friction=[mu, mu, 0.0, 0.0, 0.0], solimp=[d, d, 0.001, 0.5, 2.0],
                   solref=[-1.0, -1.0], solreffriction=[-1.0, -1.0], margin=0.0, gap=0.0)
    s.option.impratio = LAW_IMPRATIO


def _law_solref(m: mujoco.MjModel, p: Params, dt: float) -> None:
    """Direct (negative) solref of each law pair, from its kind's stiffness and damping.

    MuJoCo's direct reference is a_ref = -(B v + K d r) with K = -solref[0]/d^2, B = -solref[1]/d,
    and a row's force f = (a_ref - a_1)/R, R = (1 - d)/d A_hat, A_hat = body_invweight0 (the floor's
    is 0). At rest (a_1 = 0) f = -(solref[0] r + solref[1] v)/((1 - d) A_hat): solref = -(k, c)(1 - d) A_hat
    gives F = k delta + c d(delta)/dt (delta = -r), the virtual mass of LAW_IMPEDANCE aside.
    Friction rows: a_ref = -v_t/dt (B = 1/dt, the paper world's stiff rolling contact).
    """
    d = LAW_IMPEDANCE
    for i in range(m.npair):
        g = int(m.pair_geom2[i])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        k, c, _ = contact_law_of(p, _kind_of(name))
        a_hat = float(m.body_invweight0[m.geom_bodyid[g], 0] + m.body_invweight0[m.geom_bodyid[m.pair_geom1[i]], 0])
        m.pair_solref[i] = [-k * (1.0 - d) * a_hat, -c * (1.0 - d) * a_hat]
        m.pair_solreffriction[i] = [-1.0, -d / dt]


def inertia_report(m: mujoco.MjModel, chassis: int = 1) -> dict[str, float]:
    """Whole-robot mass, CoG (in B's frame) and yaw inertia about the CoG, from the COMPILED model.

    Computed at qpos0 from body_mass/body_ipos/body_inertia and the compiled frames.
    """
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    bodies = [b for b in range(m.nbody) if b == chassis or _is_descendant(m, b, chassis)]
    M = sum(m.body_mass[b] for b in bodies)
    com = sum(m.body_mass[b] * d.xipos[b] for b in bodies) / M
    I = np.zeros((3, 3))
    for b in bodies:
        R = d.ximat[b].reshape(3, 3)
        Ib = R @ np.diag(m.body_inertia[b]) @ R.T
        rr = d.xipos[b] - com
        I += Ib + m.body_mass[b] * (np.dot(rr, rr) * np.eye(3) - np.outer(rr, rr))
    Rc = d.xmat[chassis].reshape(3, 3)
    local = Rc.T @ (com - d.xpos[chassis])
    return {"m": float(M), "x_T": float(local[0]), "y_T": float(local[1]), "z_T": float(local[2]),
            "J_T": float(I[2, 2]), "I_xz": float(I[0, 2]), "I_yz": float(I[1, 2])}


def _is_descendant(m: mujoco.MjModel, b: int, root: int) -> bool:
    while b > 0:
        b = m.body_parentid[b]
        if b == root:
            return True
    return False
