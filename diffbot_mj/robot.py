"""Build the MuJoCo robot from a :class:`analytic.Params` object, and the front door of the robot's names.

The MJCF files in ``mjcf/diffbot/`` give the structure (bodies, joints, geoms,
classes, names, contact and solver options); this module loads them through
``mujoco.MjSpec`` and overwrites every number that depends on the parameters.
No XML string is templated. It owns the spec (:func:`build_spec`), the real
parts' rotors and landing box, the compiled model (:func:`build_model`,
:class:`BuiltModel`) and its inertia read back (:func:`inertia_report`); it
re-exports what its callers import from it: the mass layout and support
polygon (:mod:`diffbot_mj.robot_mass`: where the mass sits, the mass
bookkeeping) and the contact laws (:mod:`diffbot_mj.robot_contact`).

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

from . import native
from .resources import mjcf_dir
from .robot_contact import (CONTACTS, LAW_IMPEDANCE, LAW_IMPRATIO, LAW_SETTLE_RATE, contact_law_of, default_contact,
                            law_pairs, law_solref)
from .robot_mass import (CASTER_MASS, CASTER_RADIUS, MIN_SUPPORT_MARGIN, ROLL_PITCH_FACTOR, WHEEL_MASS, MassLayout,
                         ModelBuildError, cog_inside_support, mass_layout, outrigger_position, rotor_positions)


__all__ = ["MJCF_DIR", "SCENE_XML", "WHEEL_MASS", "CASTER_MASS", "CASTER_RADIUS", "ROLL_PITCH_FACTOR",
           "WHEEL_HALF_WIDTH", "INTEGRATORS", "MOTORS", "PHYSICS", "ModelBuildError", "MassLayout", "rotor_positions",
           "mass_layout", "MIN_SUPPORT_MARGIN", "outrigger_position", "cog_inside_support", "BuiltModel",
           "STAND_HEIGHT", "CONTACTS", "LAW_SETTLE_RATE", "default_contact", "LAW_IMPEDANCE", "LAW_IMPRATIO", "contact_law_of", "build_spec", "build_model",
           "inertia_report"]


# package data (the repository's top-level mjcf/), wherever diffbot-mj is installed
MJCF_DIR = mjcf_dir()
SCENE_XML = MJCF_DIR / "scene.xml"

WHEEL_HALF_WIDTH = 0.006   # m, a modelling choice: the visual disc, and the real variant's collision ellipsoid

#: analytic.conventions.INTEGRATORS -> MuJoCo's enum
INTEGRATORS = {name: getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}") for name in _INTEGRATOR_NAMES}


@dataclass
class BuiltModel:
    """The compiled model plus what the runner needs to know about it.

    Attributes:
        model: the compiled ``mujoco.MjModel``.
        params: the parameters it was built for.
        motor: ``plugin`` | ``callback`` | ``builtin`` (:data:`MOTORS`).
        integrator: the MuJoCo integrator's name (:data:`INTEGRATORS`).
        outrigger: whether the second frictionless caster was added (``"auto"`` resolved).
        layout: where the mass sits (:func:`mass_layout` of ``params``, ``outrigger``, ``physics``).
        ids: MuJoCo ids of what the runner reads, by name: the bodies (``chassis``, ``left_wheel``,
            ``right_wheel``, ``caster``), site ``site_B``, geoms (``floor``, ``geom_L``, ``geom_P``, ``geom_K``,
            ``geom_K2``: -1 without the outrigger), actuators ``act_L``, ``act_P``, wheel joints ``jnt_L``,
            ``jnt_P``; under ``"real"`` also ``jnt_rotor_L``, ``jnt_rotor_P``, ``geom_chassis``.
        notes: what the build decided that the run should say (e.g. the outrigger added, the support margin).
        contact_timeconst: solref time constant of the wheel and caster contacts [s]; NaN under
            ``contact="law"`` (a stiffness and a damping per pair instead).
        physics: ``"paper"`` | ``"real"`` (:data:`PHYSICS`).
        contact: the contact :func:`build_model` resolved, ``"solver"`` | ``"law"`` (:data:`CONTACTS`).
    """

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

    Args:
        p: the parameters whose numbers are written into the spec.
        motor: ``callback`` | ``plugin`` (user dynamics driven by Python callbacks or the native plugin) |
            ``builtin`` (MuJoCo's dcmotor actuator, no shared supply resistance R_z).
        outrigger: add the second frictionless caster (:func:`outrigger_position`); not under ``"real"``.
        stand: fix the chassis to the world with the wheels in the air (:data:`STAND_HEIGHT` [m] up).
        physics: ``"paper"`` | ``"real"`` (module docstring).
        gear_timeconst: solref time constant of the rotor-wheel gear equality [s] (``"real"`` only).
        plugin_drag: under ``motor="plugin"``, whether the plugin instance also applies the chassis drag.

    Returns:
        The uncompiled ``mujoco.MjSpec`` (contacts, timestep and integrator are :func:`build_model`'s).

    Raises:
        ModelBuildError: the parameters admit no mass layout (:func:`mass_layout` names why).
        ValueError: an unknown ``motor`` or ``physics``, or an outrigger under ``"real"``.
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
        p: the parameters (mass layout, motors, contacts: :func:`build_spec`).
        dt: the timestep [s] (also sets the default contact and gear time constants, 2 dt).
        integrator: ``rk4`` | ``implicitfast`` | ``implicit`` | ``euler``.
        motor: ``callback`` | ``plugin`` | ``builtin`` (:func:`build_spec`).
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
        stand: the chassis fixed to the world, wheels in the air (:func:`build_spec`).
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
        plugin_drag: under ``motor="plugin"``, whether the plugin also applies the chassis drag
            (:func:`build_spec`).

    Returns:
        The :class:`BuiltModel`: the compiled model, its ids, mass layout, notes and resolved contact.

    Raises:
        ModelBuildError: the parameters admit no mass layout (:func:`mass_layout` names why).
        ValueError: an unknown ``physics``, ``cone``, ``integrator``, ``motor`` or ``contact``, ``dt`` or
            ``contact_timeconst`` not > 0, or a combination the docstring above excludes.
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
        law_pairs(s, p)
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
        law_solref(m, p, dt)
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


def inertia_report(m: mujoco.MjModel, chassis: int = 1) -> dict[str, float]:
    """Whole-robot mass, CoG (in B's frame) and yaw inertia about the CoG, from the COMPILED model.

    Computed at qpos0 from body_mass/body_ipos/body_inertia and the compiled frames.

    Args:
        m: the compiled model (e.g. :attr:`BuiltModel.model`).
        chassis: body id of the chassis; it and every body below it are summed.

    Returns:
        ``m`` [kg]; ``x_T``, ``y_T``, ``z_T``: the CoG [m]; ``J_T``: the yaw inertia about the CoG [kg m^2];
        ``I_xz``, ``I_yz``: the products of inertia about the CoG [kg m^2].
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
