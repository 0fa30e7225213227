"""Stepping the Drake robot and recording it: the session, the settle before t = 0, the per-step record.

:class:`Session` is a Simulator over a built :class:`diffbot_mj.drake._robot.DrakeRobot` with the state
accessors the recording needs (pydrake only inside its constructor); :func:`settle` drops the robot onto the
floor and zeroes the clock as MuJoCo's settle does, bleeding its velocities under the contact law
(:func:`bleed`); :func:`record_state` and :func:`record_contacts` fill one row of MuJoCo's columns
(``simulation.ALL_COLUMNS``) from the session, for :func:`diffbot_mj.drake.simulate_drake` and the
closed-loop plant (:mod:`diffbot_mj.drake._closedloop`).
"""

from __future__ import annotations

import math

import numpy as np

from ._robot import DrakeRobot
from ..robot import LAW_SETTLE_RATE


__all__ = ["Session", "settle", "bleed", "record_state", "record_contacts", "rotation"]


def _quat_yaw(a: float) -> np.ndarray:
    return np.array([math.cos(0.5 * a), 0.0, 0.0, math.sin(0.5 * a)])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rot(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion.

    Args:
        q: (4,) the quaternion (w, x, y, z), normalised here.

    Returns:
        (3, 3) the rotation matrix.
    """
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
    """A Simulator over a built robot, with the state accessors the recording needs.

    Args:
        robot: the built robot (pydrake is imported here).

    Attributes:
        robot: as given.
        sim: the Drake Simulator of its diagram.
        ctx: the simulator's root context.
        pctx: the plant's context.
        dctx: the drive's context (its discrete state: the two currents [A]).
        duty: the diagram's input port of the two duty cycles (u_L, u_P) [-].
        q0: where the chassis's floating position (quaternion, then position [m]) starts in q.
        v0: where the chassis's floating velocity (angular [rad/s], then linear [m/s]) starts in v.
        nq: the plant's positions.
        key_of: body index -> contact key (``L``, ``P``, ``K``, ``K2``).
        wheel_v: where the left and right wheel joints' velocities are in v.
    """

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
    """Drop the robot onto the floor at B = (0, 0), heading alpha0, settle, then zero the clock (as MuJoCo's).

    Under the contact law the settle bleeds the velocities (its pitch mode would still swing:
    ``robot.LAW_SETTLE_RATE``); after it the heading is set back to ``alpha0`` and B back to x = y = 0, the tilt
    and height kept, the velocities and currents zero.

    Args:
        s: the session to settle.
        alpha0: the heading [rad].
        seconds: how long to settle [s]; 0: no settle, only the placing.
        z0: the height of B when dropped [m]; None: the wheel radius.
    """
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
        bleed(s, seconds, LAW_SETTLE_RATE)        # its pitch mode would still swing (robot.LAW_SETTLE_RATE)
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
    """Fill a trajectory row's state columns from the session's positions, velocities and currents.

    The motor speeds (p_G x the wheels' speeds), v_B and omega_B, the heading, B's position and the tilt, pitch and
    roll of the chassis.

    Args:
        s: the session.
        row: the row, changed in place.
        col: column name -> its index in ``row``.
        q: the plant's positions (the chassis' quaternion (w, x, y, z) then its position [m] at ``s.q0``).
        v: the plant's velocities (the chassis' angular [rad/s] then linear [m/s] velocity at ``s.v0``).
        i: (2,) the motor currents i_L, i_P [A].
    """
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
    """Fill a trajectory row's contact columns from the session's contact results.

    Each wheel's and the caster's contact point [m], normal force [N] and slip [m/s], the wheels' friction demand
    (tangential over normal force), the second caster contact's normal force and the count of other contacts. A
    contact that is absent has NaN position and zero force.

    Args:
        s: the session.
        row: the row, changed in place.
        col: column name -> its index in ``row``.
    """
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


def bleed(s: _Session, seconds: float, rate: float, chunk: int = 10) -> None:
    """Advance ``seconds`` from the session's time, scaling the velocities by exp(-rate dt chunk) every ``chunk`` steps.

    Args:
        s: the session.
        seconds: the simulated time to advance [s].
        rate: the velocities' decay rate [1/s].
        chunk: the steps between two scalings.
    """
    dt = s.robot.dt
    decay = math.exp(-rate * dt * chunk)
    plant = s.robot.plant
    t0 = s.ctx.get_time()
    n = int(round(seconds / (dt * chunk)))
    for i in range(n):
        s.advance(t0 + ((i + 1) * chunk - 0.5) * dt)          # mid-step targets (simulate_drake)
        plant.SetVelocities(s.pctx, decay * plant.GetVelocities(s.pctx))
    s.advance(t0 + seconds)


# The session and the per-step recording, public for the run (diffbot_mj.drake) and the closed-loop plant
# (diffbot_mj.drake._closedloop), which steps the same robot between the controller's samples and records as
# simulate_drake does.
Session = _Session
record_state = _record
record_contacts = _record_contacts
rotation = _rot
