"""The robot built in Drake: its MultibodyPlant, contact and motors (optional extra ``diffbot-mj[drake]``).

pydrake is imported only inside this module's functions: without the extra, importing it works and
:func:`require_drake` raises :class:`DrakeMissing`, which the CLI turns into exit 2 with the
install command. Stepping and recording the built robot is :mod:`diffbot_mj.drake._session`'s, a run
:mod:`diffbot_mj.drake`'s.

The robot is built from the same :class:`analytic.Params` and the same mass layout
(:func:`diffbot_mj.robot.mass_layout`): chassis (floating), two wheels on revolute joints at B +/- l,
the caster welded below the chassis (and the outrigger where the paper's world adds it), and

* ``physics="paper"``: each wheel's rotor and gearbox as Drake's reflected inertia of a joint
  actuator (rotor inertia J - I_spin/p_G^2, gear ratio p_G: it adds p_G^2 J - I_spin to the joint's
  mass matrix diagonal and pushes nothing back on the chassis, as MuJoCo's armature);
* ``physics="real"``: a rotor body per motor on its own revolute joint in the chassis, geared to its
  wheel by a coupler constraint (rotor angle = gear_sense p_G wheel angle), the CoG at h_T, thin
  ellipsoid wheels, a chassis box that can land.

Contact: Drake's point contact (``contact_model="point"``) solved by the discrete SAP solver at the
run's dt (``DiscreteContactApproximation.kSap``): it models dissipation as a linear Kelvin-Voigt term
with a relaxation time tau [s], F_n = k (delta + tau d(delta)/dt), which is the law's
F_n = k delta + c d(delta)/dt exactly with tau = c / k (the Hunt-Crossley approximations, kLagged
and kSimilar, would make the damping proportional to the load instead). Drake combines the two
geometries of a pair as: stiffness in series, k = k1 k2 / (k1 + k2); relaxation times summed; friction
2 mu1 mu2 / (mu1 + mu2). The floor is given :data:`FLOOR_STIFFNESS`, tau = 0 and the largest friction
of the robot's kinds, and each robot geometry the value that makes the pair's combination equal to
its kind's law (:func:`geometry_law`). Under ``contact="law"`` SAP's near-rigid regularisation is
off (``sap_near_rigid_threshold = 0``) so that the stated stiffness is the one solved; the paper's
world takes a stiff contact (:data:`PAPER_STIFFNESS`) with the regularisation on (SAP's
near-rigid limit, its counterpart of MuJoCo's stiff solref there).

The motors (11a,b) with the shared supply resistance R_z and the chassis drag (-k_v v_B at B,
-k_omega omega_B) are one Drake system, :class:`Drive` (built in :func:`build`): its discrete state is
the two currents, advanced every dt by the exact solution of (11a,b) with the step's duty and the
wheel speeds at the step's start; it outputs the wheel torques p_G K i and the drag as an externally
applied spatial force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from analytic import PAPER, Params
from analytic.conventions import DEFAULT_DT, DEFAULT_PHYSICS, PHYSICS

from ..robot import (CASTER_MASS, CASTER_RADIUS, CONTACTS, WHEEL_HALF_WIDTH, WHEEL_MASS, cog_inside_support,
                     contact_law_of, default_contact, mass_layout, outrigger_position, MIN_SUPPORT_MARGIN)


__all__ = ["DRAKE_VERSION", "INSTALL_HINT", "DrakeMissing", "require_drake", "FLOOR_STIFFNESS", "PAPER_STIFFNESS",
           "SOLVERS", "TAMSI_STICTION", "geometry_law", "DrakeRobot", "build"]


DRAKE_VERSION = "1.51.1"
INSTALL_HINT = ("Drake is not installed: pip install 'diffbot-mj[drake]' (drake==" + DRAKE_VERSION
                + ", Linux/macOS, Python 3.11+), or bash scripts/setup.sh")
#: The floor's point stiffness [N/m]: 1e6 x the stiffest law, so the series combination
#: k_f k_x / (k_f + k_x) is corrected exactly (geometry_law), never ill-conditioned
FLOOR_STIFFNESS = 1e13
#: The paper's world: a stiff contact, resolved by SAP's near-rigid limit at every dt used here
PAPER_STIFFNESS = 1e9
#: Drake's discrete solvers: SAP (every command) and TAMSI (the paper world's stall-free reference, benchmarks only:
#: it always takes a Newton step, so a slow approach does not stall it; deprecated in Drake, kept in 1.51.1)
SOLVERS = ("sap", "tamsi")
#: TAMSI's regularised friction creeps at (F_t / 2 mu N) x this speed [m/s]: at fig9's peak demand 5.6 of mu = 20,
#: 1.4e-7 m/s, 2.3e-7 of v_B's peak (Drake's default 1e-4 m/s would creep 2.3e-5, beyond the 2e-5 tolerance)
TAMSI_STICTION = 1e-6


class DrakeMissing(RuntimeError):
    """pydrake cannot be imported (the optional extra is not installed)."""


def require_drake():
    """The pydrake module, or :class:`DrakeMissing` saying how to install it.

    Only the bindings this package uses are imported, not pydrake.all (every binding): measured 0.30 s of CPU
    against 0.50 s, paid once by every process that runs Drake.

    Returns:
        The ``pydrake`` module.

    Raises:
        DrakeMissing: pydrake cannot be imported (the message is :data:`INSTALL_HINT` and the import error).
    """
    try:
        import pydrake  # noqa: F401
        # the bindings this module uses, not pydrake.all (every binding): measured 0.30 s of CPU against 0.50 s,
        # paid once by every process that runs Drake
        import pydrake.common.value  # noqa: F401
        import pydrake.geometry  # noqa: F401
        import pydrake.math  # noqa: F401
        import pydrake.multibody.math  # noqa: F401
        import pydrake.multibody.plant  # noqa: F401
        import pydrake.multibody.tree  # noqa: F401
        import pydrake.systems.analysis  # noqa: F401
        import pydrake.systems.framework  # noqa: F401
    except ImportError as e:
        raise DrakeMissing(f"{INSTALL_HINT} ({e})") from None
    return pydrake


def geometry_law(k: float, c: float, mu: float, mu_floor: float) -> tuple[float, float, float]:
    """(stiffness, relaxation time, friction) of a robot geometry so that its pair with the floor has (k, c, mu).

    Inverts Drake's rules: 1/k = 1/k_x + 1/k_floor, tau = tau_x + 0, mu = 2 mu_x mu_f / (mu_x + mu_f).

    Args:
        k: the pair's contact stiffness [N/m].
        c: the pair's damping [N s/m] (the relaxation time is c / k [s]).
        mu: the pair's friction coefficient.
        mu_floor: the floor's friction coefficient, > mu / 2.

    Returns:
        (stiffness [N/m], relaxation time [s], friction coefficient) of the robot's geometry.

    Raises:
        ValueError: ``mu_floor`` is not above half of ``mu``.
    """
    if not mu_floor > 0.5 * mu:
        raise ValueError(f"floor friction {mu_floor} must exceed half of mu = {mu}")
    kx = k * FLOOR_STIFFNESS / (FLOOR_STIFFNESS - k)
    mux = mu * mu_floor / (2.0 * mu_floor - mu)
    return kx, c / k, mux


@dataclass
class DrakeRobot:
    """The built diagram and what the runner needs to read it.

    Attributes:
        diagram: the Drake diagram (plant, scene graph, drive).
        plant: its MultibodyPlant.
        drive: its :class:`Drive` system (the motors (11a,b) and the chassis drag; its discrete state the two
            currents [A]).
        params: the parameters it was built from.
        physics: ``paper`` | ``real``.
        contact: ``solver`` | ``law``.
        dt: the plant's and the drive's time step [s].
        outrigger: whether the outrigger caster was added (the CoG too close to, or outside, the L-P-K
            triangle's edge).
        bodies: body name (``chassis``, ``left_wheel``, ``right_wheel``, ``caster``, ...) -> the plant's body.
        joints: joint name (``left``, ``right``, ``left_rotor``, ...) -> the plant's joint.
        notes: what the build decided on its own (e.g. the outrigger), for the run's notes.
    """

    diagram: object
    plant: object
    drive: object
    params: Params
    physics: str
    contact: str
    dt: float
    outrigger: bool
    bodies: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def _drive_class():
    from pydrake.common.value import AbstractValue
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.systems.framework import LeafSystem

    class Drive(LeafSystem):
        """Motors (11a,b) with the shared R_z, and the chassis drag, as one discrete Drake system."""

        def __init__(self, p: Params, dt: float, nx: int, wheel_v: tuple[int, int], chassis_q: int,
                     chassis_v: int, chassis_index):
            super().__init__()
            self.p = p
            A = -(p.R * np.eye(2) + p.R_z * np.ones((2, 2))) / p.L
            self.Phi = sla.expm(A * dt)
            self.Psi = np.linalg.solve(A, self.Phi - np.eye(2)) / p.L
            self.wheel_v = wheel_v
            self.cq, self.cv, self.chassis_index = chassis_q, chassis_v, chassis_index
            self.nq = nx - 0
            self.x_in = self.DeclareVectorInputPort("plant_state", nx)
            self.u_in = self.DeclareVectorInputPort("duty", 2)
            self.xd = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)
            self.DeclareVectorOutputPort("wheel_torque", 2, self._torque,
                                         prerequisites_of_calc={self.xd_ticket()})
            self.DeclareAbstractOutputPort("drag", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                           self._drag, prerequisites_of_calc={self.all_input_ports_ticket()})
            self._force = ExternallyAppliedSpatialForce()
            self._force.body_index = chassis_index
            self._force.p_BoBq_B = np.zeros(3)
            self._SpatialForce = SpatialForce
            self.n_v_offset = None

        def _omega(self, x):
            return self.p.p_G * np.array([x[self.n_q + self.wheel_v[0]], x[self.n_q + self.wheel_v[1]]])

        def _update(self, context, discrete_state):
            x = self.x_in.Eval(context)
            u = self.u_in.Eval(context)
            i = context.get_discrete_state(0).get_value()
            b = u * self.p.U_0 - self.p.K * self._omega(x)
            discrete_state.get_mutable_vector(0).SetFromVector(self.Phi @ i + self.Psi @ b)

        def _torque(self, context, out):
            i = context.get_discrete_state(0).get_value()
            out.SetFromVector(self.p.p_G * self.p.K * i)

        def _drag(self, context, out):
            x = self.x_in.Eval(context)
            qw, qx, qy, qz = x[self.cq:self.cq + 4]
            n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
            # chassis x axis (heading before projection) and z axis in the world
            ex = np.array([1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy)])
            ez = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)])
            h = np.array([ex[0], ex[1], 0.0])
            h /= np.linalg.norm(h)
            w = x[self.n_q + self.cv:self.n_q + self.cv + 3]
            v = x[self.n_q + self.cv + 3:self.n_q + self.cv + 6]
            v_B = float(v @ h)
            w_B = float(ez @ w)
            self._force.F_Bq_W = self._SpatialForce(-self.p.k_omega * w_B * ez, -self.p.k_v * v_B * h)
            out.set_value([self._force])

    return Drive


def build(p: Params = PAPER, dt: float = DEFAULT_DT, physics: str = DEFAULT_PHYSICS, contact: str | None = None,
          outrigger: bool | str = "auto", solver: str = "sap") -> DrakeRobot:
    """The Drake robot for ``p`` (module docstring).

    Args:
        p: the physical parameters (SI).
        dt: the time step [s], > 0.
        physics: ``paper`` | ``real``.
        contact: ``solver`` | ``law`` (``law`` only with ``real``); None: the world's default (``law`` for
            ``real``, ``solver`` for ``paper``).
        outrigger: add the outrigger caster; ``"auto"``: where the CoG is closer to the L-P-K triangle's edge than
            the least support margin (never on ``real``).
        solver: ``"sap"`` (the default, every command) or ``"tamsi"`` (:data:`SOLVERS`; the paper world only: TAMSI
            has no coupler constraints), the reference that does not stall (docs/limits.md section 10).

    Returns:
        The built robot.

    Raises:
        DrakeMissing: without pydrake.
        ValueError: an unknown physics, contact or solver, a contact or solver the world does not take, or
            ``dt`` not > 0.
    """
    require_drake()
    from pydrake.geometry import (Box, CollisionFilterDeclaration, Ellipsoid, GeometrySet, HalfSpace,
                                  ProximityProperties, Sphere, AddContactMaterial)
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
    from pydrake.multibody.tree import (FixedOffsetFrame, RevoluteJoint, RotationalInertia, SpatialInertia,
                                        WeldJoint)
    from pydrake.systems.framework import DiagramBuilder

    if physics not in PHYSICS:
        raise ValueError(f"unknown physics {physics!r}; known: {', '.join(PHYSICS)}")
    if contact is None:
        contact = default_contact(physics)
    if contact not in CONTACTS:
        raise ValueError(f"unknown contact {contact!r}; known: {', '.join(CONTACTS)}")
    if contact == "law" and physics != "real":
        raise ValueError("contact='law' is the robot of real parts' contact (physics='real')")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt!r} s must be > 0 s")
    if solver not in SOLVERS:
        raise ValueError(f"solver = {solver!r}: must be one of {', '.join(SOLVERS)}")
    if solver == "tamsi" and (physics != "paper" or contact == "law"):
        raise ValueError(f"solver = 'tamsi' is for the paper world (physics='paper'), not physics={physics!r}: the "
                         "rotor bodies' coupler constraints need SAP")
    real = physics == "real"
    inside, margin = cog_inside_support(p)
    notes = []
    if real:
        outrigger = False
    elif outrigger == "auto":
        outrigger = margin < MIN_SUPPORT_MARGIN
    outrigger = bool(outrigger)
    if outrigger:
        notes.append(f"support: CoG T outside the L-P-K triangle (margin {margin * 1e3:.1f} mm): outrigger caster")
    lay = mass_layout(p, outrigger, physics)
    a = 0.5 * (p.l_P - p.l_L)

    config = MultibodyPlantConfig()
    config.time_step = dt
    config.discrete_contact_approximation = solver
    if solver == "tamsi":
        config.stiction_tolerance = TAMSI_STICTION
    config.contact_model = "point"
    config.sap_near_rigid_threshold = 0.0 if contact == "law" else 1.0
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(config, builder)

    def inertia(mass, com, diag):
        return SpatialInertia.MakeFromCentralInertia(mass, np.asarray(com, float), RotationalInertia(*map(float, diag)))

    chassis = plant.AddRigidBody("chassis", inertia(lay.m_chassis, lay.chassis_com, lay.chassis_inertia))
    bodies = {"chassis": chassis}
    joints = {}
    if contact == "law":
        kinds = {"wheel": contact_law_of(p, "wheel"), "caster": contact_law_of(p, "caster"),
                 "chassis": contact_law_of(p, "chassis")}
    else:
        wheel_mu = p.mu
        kinds = {"wheel": (PAPER_STIFFNESS, PAPER_STIFFNESS * dt, wheel_mu),
                 "caster": (PAPER_STIFFNESS, PAPER_STIFFNESS * dt, 0.0),
                 "chassis": (PAPER_STIFFNESS, PAPER_STIFFNESS * dt, p.mu)}
    mu_floor = max([1.0] + [mu for _, _, mu in kinds.values()])

    def props(kind):
        k, c, mu = kinds[kind]
        kx, tau, mux = geometry_law(k, c, mu, mu_floor)
        pp = ProximityProperties()
        AddContactMaterial(dissipation=0.0 if solver == "tamsi" else None, point_stiffness=kx, friction=CoulombFriction(mux, mux), properties=pp)
        pp.AddProperty("material", "relaxation_time", tau)
        return pp

    floor = ProximityProperties()
    AddContactMaterial(dissipation=0.0 if solver == "tamsi" else None, point_stiffness=FLOOR_STIFFNESS,
                       friction=CoulombFriction(mu_floor, mu_floor), properties=floor)
    floor.AddProperty("material", "relaxation_time", 0.0)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "floor", floor)

    geoms = []
    for side, y in (("left", p.l_L), ("right", -p.l_P)):
        wb = plant.AddRigidBody(f"{side}_wheel", inertia(WHEEL_MASS, [0, 0, 0], lay.wheel_inertia))
        fr = plant.AddFrame(FixedOffsetFrame(f"{side}_axle", chassis.body_frame(), RigidTransform([0.0, y, 0.0])))
        j = plant.AddJoint(RevoluteJoint(f"{side}_wheel_joint", fr, wb.body_frame(), [0.0, 1.0, 0.0],
                                         damping=lay.damping))
        act = plant.AddJointActuator(f"{side}_motor", j)
        if not real:
            act.set_default_rotor_inertia(lay.armature / p.p_G**2)
            act.set_default_gear_ratio(p.p_G)
        shape = Ellipsoid(p.r, WHEEL_HALF_WIDTH, p.r) if real else Sphere(p.r)
        geoms.append(plant.RegisterCollisionGeometry(wb, RigidTransform(), shape, f"{side}_wheel_collision",
                                                     props("wheel")))
        bodies[f"{side}_wheel"] = wb
        joints[side] = j
    casters = [("caster", np.array([p.l_K, -a]))] + ([("outrigger", outrigger_position(p))] if outrigger else [])
    for name, xy in casters:
        cb = plant.AddRigidBody(name, inertia(CASTER_MASS, [0, 0, 0], [lay.caster_inertia] * 3))
        plant.AddJoint(WeldJoint(f"{name}_weld", chassis.body_frame(), cb.body_frame(),
                                 RigidTransform([xy[0], xy[1], CASTER_RADIUS - p.r])))
        geoms.append(plant.RegisterCollisionGeometry(cb, RigidTransform(), Sphere(CASTER_RADIUS),
                                                     f"{name}_collision", props("caster")))
        bodies[name] = cb
    if real:
        for (side, xy) in zip(("left", "right"), lay.rotor_positions):
            rb = plant.AddRigidBody(f"{side}_rotor", inertia(p.rotor_mass, [0, 0, 0], lay.rotor_inertia))
            fr = plant.AddFrame(FixedOffsetFrame(f"{side}_rotor_seat", chassis.body_frame(),
                                                 RigidTransform([xy[0], xy[1], 0.0])))
            rj = plant.AddJoint(RevoluteJoint(f"{side}_rotor_joint", fr, rb.body_frame(), [0.0, 1.0, 0.0]))
            plant.AddCouplerConstraint(rj, joints[side], p.gear_sense * p.p_G)
            joints[f"{side}_rotor"] = rj
        x0, x1 = min(0.0, p.l_K) - 0.02, max(p.l_K, p.l_T, 0.0) + 0.02
        y0, y1 = -p.l_P + 0.01, p.l_L - 0.01
        box = Box(x1 - x0, max(y1 - y0, 0.01), 0.4 * p.r)
        geoms.append(plant.RegisterCollisionGeometry(
            chassis, RigidTransform([0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.3 * p.r]), box, "chassis_collision",
            props("chassis")))
    plant.Finalize()
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(geoms)))

    nq = plant.num_positions()
    Drive = _drive_class()
    wheel_v = (joints["left"].velocity_start(), joints["right"].velocity_start())
    drive = builder.AddSystem(Drive(p, dt, plant.num_multibody_states(), wheel_v, chassis.floating_positions_start(),
                                    chassis.floating_velocities_start_in_v(), chassis.index()))
    drive.n_q = nq
    builder.Connect(plant.get_state_output_port(), drive.get_input_port(0))
    builder.Connect(drive.get_output_port(0), plant.get_actuation_input_port())
    builder.Connect(drive.get_output_port(1), plant.get_applied_spatial_force_input_port())
    builder.ExportInput(drive.get_input_port(1), "duty")
    diagram = builder.Build()
    return DrakeRobot(diagram, plant, drive, p, physics, contact, dt, outrigger, bodies, joints, notes)
