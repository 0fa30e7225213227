"""The same robot in a second simulator: Drake's MultibodyPlant (optional extra ``diffbot-mj[drake]``).

pydrake is imported only inside this module's functions: without the extra, importing it works and
:func:`require_drake` raises :class:`DrakeMissing`, which the CLI turns into exit 2 with the
install command.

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
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from analytic import PAPER, Params, Trajectory, get_scenario
from analytic.conventions import DEFAULT_DT, DEFAULT_PHYSICS, PHYSICS

from .stageclock import add as add_stage
from .robot import (CASTER_MASS, CASTER_RADIUS, CONTACTS, LAW_SETTLE_RATE, WHEEL_HALF_WIDTH, WHEEL_MASS, ModelBuildError,
                    cog_inside_support, contact_law_of, default_contact, mass_layout, outrigger_position, MIN_SUPPORT_MARGIN)


__all__ = ["DRAKE_VERSION", "INSTALL_HINT", "DrakeMissing", "require_drake", "FLOOR_STIFFNESS", "PAPER_STIFFNESS",
           "SOLVERS", "TAMSI_STICTION", "geometry_law", "DrakeRobot", "build", "settle", "STALL_STEPS", "sap_stall", "simulate_drake",
           "run_start",
           "measure_drake", "Session", "record_state", "record_contacts", "rotation"]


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
    """The pydrake module, or :class:`DrakeMissing` saying how to install it."""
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
    """
    if not mu_floor > 0.5 * mu:
        raise ValueError(f"floor friction {mu_floor} must exceed half of mu = {mu}")
    kx = k * FLOOR_STIFFNESS / (FLOOR_STIFFNESS - k)
    mux = mu * mu_floor / (2.0 * mu_floor - mu)
    return kx, c / k, mux


@dataclass
class DrakeRobot:
    """The built diagram and what the runner needs to read it."""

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
    from pydrake.systems.framework import BasicVector, LeafSystem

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
    """The Drake robot for ``p`` (module docstring); raises :class:`DrakeMissing` without pydrake.

    ``solver``: ``"sap"`` (the default, every command) or ``"tamsi"`` (:data:`SOLVERS`; the paper world only: TAMSI
    has no coupler constraints), the reference that does not stall (docs/limits.md section 10).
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


def _quat_yaw(a: float) -> np.ndarray:
    return np.array([math.cos(0.5 * a), 0.0, 0.0, math.sin(0.5 * a)])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class _NoDeformableHalfSpaceWarning:
    """Drake warns, once per context, that a half space takes no part in deformable contact: there is none here."""

    @staticmethod
    def filter(record) -> bool:
        return "half spaces are not currently supported for deformable contact" not in record.getMessage()


class _Session:
    """A Simulator over a built robot, with the state accessors the recording needs."""

    def __init__(self, robot: DrakeRobot):
        import logging

        from pydrake.systems.analysis import Simulator

        log = logging.getLogger("drake")
        if not any(isinstance(f, _NoDeformableHalfSpaceWarning) for f in log.filters):
            log.addFilter(_NoDeformableHalfSpaceWarning())
        self.robot = robot
        self.sim = Simulator(robot.diagram)
        self.ctx = self.sim.get_mutable_context()
        self.pctx = robot.plant.GetMyMutableContextFromRoot(self.ctx)
        self.dctx = robot.drive.GetMyMutableContextFromRoot(self.ctx)
        self.duty = robot.diagram.get_input_port(0)
        # the fixed value's own vector, written in place at every step (FixValue each step built a new value:
        # 20 us of a step's 160 us of recording)
        self._duty = self.duty.FixValue(self.ctx, np.zeros(2))
        self._cr_port = robot.plant.get_contact_results_output_port()
        ch = robot.bodies["chassis"]
        self.q0, self.v0 = ch.floating_positions_start(), ch.floating_velocities_start_in_v()
        self.nq = robot.plant.num_positions()
        keys = {"left_wheel": "L", "right_wheel": "P", "caster": "K", "outrigger": "K2"}
        self.key_of = {robot.bodies[n].index(): k for n, k in keys.items() if n in robot.bodies}
        self.wheel_v = (robot.joints["left"].velocity_start(), robot.joints["right"].velocity_start())

    def set_duty(self, u) -> None:
        self._duty.GetMutableData().get_mutable_value().SetFromVector(np.asarray(u, float))

    def advance(self, t: float) -> None:
        self.sim.AdvanceTo(t)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        plant = self.robot.plant
        return plant.GetPositions(self.pctx).copy(), plant.GetVelocities(self.pctx).copy()

    def currents(self) -> np.ndarray:
        return self.dctx.get_discrete_state(0).get_value().copy()

    def contacts(self, depth: bool = True):
        """[(key or None, force on the robot (3,), point (3,), slip speed, depth)] of the last step (``depth``
        False: None for the depth, whose point pair the recording does not read)."""
        cr = self._cr_port.Eval(self.pctx)
        out = []
        for i in range(cr.num_point_pair_contacts()):
            info = cr.point_pair_contact_info(i)
            a, b = info.bodyA_index(), info.bodyB_index()
            f = np.asarray(info.contact_force())
            if b in self.key_of:
                key = self.key_of[b]
            elif a in self.key_of:
                key, f = self.key_of[a], -f
            else:
                key = None
            out.append((key, f, np.asarray(info.contact_point()), float(info.slip_speed()),
                        float(info.point_pair().depth) if depth else None))
        return out


def settle(s: _Session, alpha0: float, seconds: float, z0: float | None = None) -> None:
    """Drop the robot onto the floor at B = (0, 0), heading alpha0, settle, then zero the clock (as MuJoCo's)."""
    plant, p = s.robot.plant, s.robot.params
    q = plant.GetDefaultPositions() if hasattr(plant, "GetDefaultPositions") else plant.GetPositions(s.pctx)
    q = np.array(q, float)
    q[s.q0:s.q0 + 4] = _quat_yaw(alpha0)
    q[s.q0 + 4:s.q0 + 7] = [0.0, 0.0, p.r if z0 is None else z0]
    plant.SetPositions(s.pctx, q)
    plant.SetVelocities(s.pctx, np.zeros(plant.num_velocities()))
    s.dctx.get_mutable_discrete_state(0).SetFromVector(np.zeros(2))
    s.set_duty([0.0, 0.0])
    s.ctx.SetTime(0.0)
    s.sim.Initialize()
    if seconds > 0 and s.robot.contact == "law":
        _bleed(s, seconds, LAW_SETTLE_RATE)        # its pitch mode would still swing (robot.LAW_SETTLE_RATE)
    elif seconds > 0:
        s.advance(seconds)
    q, _ = s.state()
    quat = q[s.q0:s.q0 + 4] / np.linalg.norm(q[s.q0:s.q0 + 4])
    R = _rot(quat)
    psi = math.atan2(R[1, 0], R[0, 0])
    tilt = _qmul(_quat_yaw(-psi), quat)
    newq = _qmul(_quat_yaw(alpha0), tilt)
    q[s.q0:s.q0 + 4] = newq / np.linalg.norm(newq)
    q[s.q0 + 4:s.q0 + 6] = 0.0
    plant.SetPositions(s.pctx, q)
    plant.SetVelocities(s.pctx, np.zeros(plant.num_velocities()))
    s.dctx.get_mutable_discrete_state(0).SetFromVector(np.zeros(2))
    s.ctx.SetTime(0.0)
    s.sim.Initialize()


def _record(s: _Session, row: np.ndarray, col: dict, q: np.ndarray, v: np.ndarray, i: np.ndarray) -> None:
    p = s.robot.params
    R = _rot(q[s.q0:s.q0 + 4])
    hx, hy = R[0, 0], R[1, 0]
    nh = math.hypot(hx, hy)
    hx, hy = hx / nh, hy / nh
    w = v[s.v0:s.v0 + 3]
    lin = v[s.v0 + 3:s.v0 + 6]
    row[col["i_L"]], row[col["i_P"]] = i
    row[col["omega_L"]] = p.p_G * v[s.wheel_v[0]]
    row[col["omega_P"]] = p.p_G * v[s.wheel_v[1]]
    row[col["v_B"]] = lin[0] * hx + lin[1] * hy
    row[col["omega_B"]] = R[:, 2] @ w
    row[col["alpha"]] = math.atan2(hy, hx)
    pos = q[s.q0 + 4:s.q0 + 7]
    row[col["x_B"]], row[col["y_B"]], row[col["z_B"]] = pos
    row[col["tilt"]] = math.atan2(math.hypot(R[2, 0], R[2, 1]), R[2, 2])
    row[col["pitch"]] = math.atan2(R[2, 0], R[2, 2])
    row[col["roll"]] = math.atan2(R[2, 1], R[2, 2])


#: each contact key's recorded column names (x, y, z, N, slip, fd), built once rather than at every step
_CONTACT_NAMES = {k: (f"x_{k}", f"y_{k}", f"z_{k}", f"N_{k}", f"slip_{k}", f"fd_{k}") for k in ("L", "P", "K")}


def _record_contacts(s: _Session, row: np.ndarray, col: dict) -> None:
    for x, y, z, nn, sl, _ in _CONTACT_NAMES.values():
        row[col[x]] = row[col[y]] = row[col[z]] = np.nan
        row[col[nn]] = row[col[sl]] = 0.0
    row[col["N_K2"]] = row[col["fd_L"]] = row[col["fd_P"]] = 0.0
    other = 0
    for key, f, pt, slip, _ in s.contacts(depth=False):
        if key is None:
            other += 1
            continue
        n = float(f[2])
        if key == "K2":
            row[col["N_K2"]] += n
            continue
        x, y, z, nn, sl, fd = _CONTACT_NAMES[key]
        row[col[x]], row[col[y]], row[col[z]] = pt
        row[col[nn]] = n
        row[col[sl]] = slip
        if key in ("L", "P"):
            ft = math.hypot(f[0], f[1])
            row[col[fd]] = ft / n if n > 0 else (np.inf if ft > 0 else 0.0)
    row[col["n_other_contacts"]] = other


#: this many steps with bit-identical wheel speeds and v_B while a current changes: SAP has stalled
STALL_STEPS = 100


def sap_stall(data: np.ndarray, col: dict, dt: float) -> float | None:
    """The first time [s] from which SAP has stalled (:data:`STALL_STEPS`), or None."""
    if len(data) <= STALL_STEPS:
        return None
    same = np.ones(len(data) - 1, bool)
    for c in ("omega_L", "omega_P", "v_B"):
        same &= np.diff(data[:, col[c]]) == 0.0
    moving = (np.diff(data[:, col["i_L"]]) != 0.0) | (np.diff(data[:, col["i_P"]]) != 0.0)
    stuck = same & moving & (np.abs(data[1:, col["omega_L"]]) + np.abs(data[1:, col["omega_P"]]) > 0)
    run = 0
    for k, v in enumerate(stuck):
        run = run + 1 if v else 0
        if run >= STALL_STEPS:
            return float((k - STALL_STEPS + 1) * dt)
    return None


def _settled(sc, p: Params, n: int, dt: float, physics: str, contact, outrigger, settle_time: float, solver: str):
    """(robot, session settled at rest, the duty of every step (n + 1, 2), notes): a run's start (simulate_drake)."""
    from .runner import scenario_controls

    robot = build(p, dt, physics, contact, outrigger, solver)
    s = _Session(robot)
    U, notes = scenario_controls(sc, n, dt)
    settle(s, sc.alpha0, settle_time)
    return robot, s, U, notes


def _run_steps(scenario, params: Params, dt: float, t_end: float | None):
    """(the scenario, its parameters, its length [s], its number of steps); a length that is not a whole number of
    steps is refused."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    T = sc.t_end if t_end is None else float(t_end)
    n = int(round(T / dt))
    if n < 1 or abs(n * dt - T) > 1e-9 * dt:
        raise ValueError(f"t_end = {T!r} s is not a whole (>= 1) number of steps dt = {dt!r} s")
    return sc, sc.params(params), T, n


def run_start(scenario, params: Params = PAPER, dt: float = DEFAULT_DT, t_end: float | None = None,
              physics: str = DEFAULT_PHYSICS, settle_time: float = 0.5) -> tuple[Session, np.ndarray]:
    """The start of :func:`simulate_drake`'s run with the same arguments (its default contact, outrigger and
    solver): the session settled at rest, and the duty of each of its ``n + 1`` steps, shape (n + 1, 2).

    Stepping it as that run does, ``set_duty(U[k])`` then ``advance((k + 0.5) dt)`` for k = 0..n, is the run's
    own simulator stepping without its recording (the floor of :mod:`diffbot_mj.sweep_cost`).
    """
    sc, p, T, n = _run_steps(scenario, params, dt, t_end)
    _, s, U, _ = _settled(sc, p, n, dt, physics, None, "auto", settle_time, "sap")
    return s, U


def simulate_drake(scenario, params: Params = PAPER, dt: float = DEFAULT_DT, t_end: float | None = None,
                   physics: str = DEFAULT_PHYSICS, contact: str | None = None, outrigger: bool | str = "auto",
                   settle_time: float = 0.5, solver: str = "sap") -> Trajectory:
    """A scenario on the Drake robot, recorded in MuJoCo's columns (``runner.ALL_COLUMNS``).

    ``solver``: as :func:`build` (``"tamsi"``: the paper world's stall-free reference of the benchmark).

    Same inputs and conventions as :func:`diffbot_mj.simulate_scenario`: row k is the state at
    t_k = k dt with the duty of the step that starts there; the contact loads of row k are those
    Drake's step from t_k solved (MuJoCo's row k: the forces mj_forward finds at t_k, that act
    during the same step).
    """
    from .runner import ALL_COLUMNS

    sc, p, T, n = _run_steps(scenario, params, dt, t_end)
    t_wall = time.perf_counter()
    robot, s, U, notes = _settled(sc, p, n, dt, physics, contact, outrigger, settle_time, solver)
    col = {c: k for k, c in enumerate(ALL_COLUMNS)}
    data = np.full((n + 1, len(ALL_COLUMNS)), np.nan)
    diverged_at = diverged_why = diverged_cause = None
    # Simulator.AdvanceTo's wall seconds (the stage clocks' "physics" of this run) and this thread's CPU seconds in
    # it (the run's own stepping cost, the floor of a sweep with Drake: sweep_cost.Throughput)
    stepping = stepping_cpu = 0.0
    finite_cols = [col["v_B"], col["omega_B"], col["i_L"], col["i_P"]]
    for k in range(n + 1):
        q, v = s.state()
        row = data[k]
        row[col["t"]] = k * dt
        row[col["u_L"]], row[col["u_P"]] = U[k]
        _record(s, row, col, q, v, s.currents())
        s.set_duty(U[k])
        # to the middle of the step: Drake handles the periodic update at t_k inside this call, and one at
        # t_{k+1} only in the next; a target on the event time itself would hinge on its last bit (measured:
        # fig8 at dt = 0.25 ms stopped updating after 16.8 s, every later target landing just short of its event)
        t_step, c_step = time.perf_counter(), time.thread_time()
        s.advance((k + 0.5) * dt)
        stepping += time.perf_counter() - t_step
        stepping_cpu += time.thread_time() - c_step
        _record_contacts(s, row, col)
        if not all(math.isfinite(row[c]) for c in finite_cols):
            diverged_at, diverged_why, diverged_cause = k * dt, "non-finite state", "non_finite"
            data = data[:k + 1]
            break
    add_stage("physics", stepping)
    data[:, col["alpha"]] = np.unwrap(data[:, col["alpha"]])
    stalled_at = sap_stall(data, col, dt) if solver == "sap" else None
    if stalled_at is not None:
        notes.append(f"SAP stalled from t = {stalled_at:.6g} s: the wheel speeds and v_B stop changing (bit for bit, "
                     f"{STALL_STEPS} steps) while the currents still do; SAP's relative stopping tolerance (1e-6 of the "
                     "generalised momentum, not settable from Python) swallows a per-step change that small "
                     "(docs/limits.md section 10)")
    from importlib.metadata import version

    dv = version("drake")
    meta = {"model": "drake", "scenario": sc.name, "dt": dt, "t_end": T, "physics": physics, "contact": robot.contact,
            "outrigger": robot.outrigger, "params": p.as_dict(), "notes": robot.notes + notes, "drake": dv,
            "diverged_at": diverged_at, "diverged_why": diverged_why,
            "diverged_cause": diverged_cause, "warnings": {},
            "contact_approximation": solver, "wall_s": time.perf_counter() - t_wall, "stalled_at": stalled_at,
            "stepping_s": stepping, "stepping_cpu_s": stepping_cpu}
    return Trajectory(data, ALL_COLUMNS, meta)


def _rest(s: _Session, seconds: float = 1.5, rate: float = 40.0, chunk: int = 10) -> None:
    """Static equilibrium: settle while bleeding velocity at ``rate`` [1/s] every ``chunk`` steps (contact_law.rest)."""
    settle(s, 0.0, 0.0)
    _bleed(s, seconds, rate, chunk)
    s.robot.plant.SetVelocities(s.pctx, np.zeros(s.robot.plant.num_velocities()))


def _bleed(s: _Session, seconds: float, rate: float, chunk: int = 10) -> None:
    """Advance ``seconds`` from the session's time, scaling the velocities by exp(-rate dt chunk) every ``chunk`` steps."""
    dt = s.robot.dt
    decay = math.exp(-rate * dt * chunk)
    plant = s.robot.plant
    t0 = s.ctx.get_time()
    n = int(round(seconds / (dt * chunk)))
    for i in range(n):
        s.advance(t0 + ((i + 1) * chunk - 0.5) * dt)          # mid-step targets (simulate_drake)
        plant.SetVelocities(s.pctx, decay * plant.GetVelocities(s.pctx))
    s.advance(t0 + seconds)


def _heave_mode(s: _Session):
    """contact_law.heave_of on Drake's own mass matrix and contact Jacobians at the current state."""
    from pydrake.multibody.tree import JacobianWrtVariable

    from .contact_law import heave_of

    plant, p = s.robot.plant, s.robot.params
    M = plant.CalcMassMatrix(s.pctx)
    nv = plant.num_velocities()
    rows_n, k, grip = [], [], []
    names = {"L": "left_wheel", "P": "right_wheel", "K": "caster"}
    for key, f, pt, _, _ in s.contacts():
        if key not in names:
            continue
        body = s.robot.bodies[names[key]]
        X = plant.EvalBodyPoseInWorld(s.pctx, body)
        p_B = X.inverse().multiply(pt)
        J = plant.CalcJacobianTranslationalVelocity(s.pctx, JacobianWrtVariable.kV, body.body_frame(), p_B,
                                                     plant.world_frame(), plant.world_frame())
        rows_n.append(J[2])
        k.append(contact_law_of(p, "wheel" if key in "LP" else "caster")[0])
        if key in "LP" or p.mu_caster > 0:
            grip += [J[0], J[1]]
    for side in ("left", "right"):
        r = np.zeros(nv)
        r[s.robot.joints[f"{side}_rotor"].velocity_start()] = 1.0
        r[s.robot.joints[side].velocity_start()] = -p.gear_sense * p.p_G
        grip.append(r)
    return heave_of(M, np.array(rows_n), np.array(k), np.array(grip), vertical=s.v0 + 5)


def measure_drake(p: Params, dt: float = 5e-5, periods: int = 20, amplitude: float = 1e-3, rest_dt: float = 1e-3):
    """Sag at rest and undamped heave frequency of the Drake robot under ``contact="law"`` (contact_law.measure_mujoco).

    The rest is found at ``rest_dt`` (SAP is implicit: an equilibrium does not depend on the step);
    the undamped run is a second robot built with c = 0 at ``dt``, started from that rest state. SAP's
    frequency error falls as dt^2 (measured: -0.56 % at 1e-4 s, -0.14 % at 5e-5 s, of which 0.0 % is the
    law: Drake has no virtual contact mass). Returns a :class:`diffbot_mj.contact_law.LawMeasurement`.
    """
    from .contact_law import LawMeasurement, modal_frequency, predicted_sag

    s = _Session(build(p, rest_dt, "real", "law"))
    _rest(s)
    q, _ = s.state()
    s.advance(s.ctx.get_time() + rest_dt)   # one more step at rest (mid-step to mid-step): its contact results are the resting loads
    sag = {key: depth for key, _, _, _, depth in s.contacts() if key in ("L", "P", "K")}
    mode = _heave_mode(s)
    u = _Session(build(p.replace(c_wheel=0.0, c_caster=0.0), dt, "real", "law"))
    u.robot.plant.SetPositions(u.pctx, q)
    u.robot.plant.SetVelocities(u.pctx, amplitude * mode.qvel)
    u.dctx.get_mutable_discrete_state(0).SetFromVector(np.zeros(2))
    u.ctx.SetTime(0.0)
    u.sim.Initialize()
    n = int(round(periods / mode.frequency / dt))
    y = np.empty(n)
    for i in range(n):
        u.advance((i + 0.5) * dt)
        y[i] = mode.modal_row @ u.robot.plant.GetVelocities(u.pctx)
    f = modal_frequency((np.arange(n) + 1) * dt, y)
    return LawMeasurement(sag, predicted_sag(p), f, mode.frequency)


# The session and the per-step recording, public for the closed-loop plant (diffbot_mj.closedloop_drake),
# which steps the same robot between the controller's samples and records as simulate_drake does.
Session = _Session
record_state = _record
record_contacts = _record_contacts
rotation = _rot
