"""The contact law measured on the Drake robot: its sag at rest and its undamped heave frequency.

Drake's counterpart of :func:`diffbot_mj.contact_law.measure_mujoco`: the robot of real parts under
``contact="law"`` brought to static equilibrium (velocities bled), its heave mode from Drake's own mass
matrix and contact Jacobians (:func:`diffbot_mj.contact_law.heave_of`), and an undamped run along that
mode whose frequency is measured (pydrake only inside the functions).
"""

from __future__ import annotations

import numpy as np

from analytic import Params

from ._robot import build
from ._session import Session, bleed, settle
from ..robot import contact_law_of
from ..contact_law import heave_of, LawMeasurement, modal_frequency, predicted_sag


__all__ = ["measure_drake"]


def _rest(s: Session, seconds: float = 1.5, rate: float = 40.0, chunk: int = 10) -> None:
    """Static equilibrium: settle while bleeding velocity at ``rate`` [1/s] every ``chunk`` steps (contact_law.rest)."""
    settle(s, 0.0, 0.0)
    bleed(s, seconds, rate, chunk)
    s.robot.plant.SetVelocities(s.pctx, np.zeros(s.robot.plant.num_velocities()))


def _heave_mode(s: Session):
    """contact_law.heave_of on Drake's own mass matrix and contact Jacobians at the current state."""
    from pydrake.multibody.tree import JacobianWrtVariable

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
    law: Drake has no virtual contact mass).

    Args:
        p: the physical parameters (the robot of real parts, ``physics="real"``).
        dt: the undamped run's time step [s].
        periods: the undamped run's length in periods of the predicted heave mode.
        amplitude: the undamped run's starting velocity along the heave mode, vertically [m/s].
        rest_dt: the time step of the run that finds the rest [s].

    Returns:
        A :class:`diffbot_mj.contact_law.LawMeasurement`: sag [m] per contact and heave frequency [Hz],
        measured and predicted.

    Raises:
        DrakeMissing: without pydrake.
    """
    s = Session(build(p, rest_dt, "real", "law"))
    _rest(s)
    q, _ = s.state()
    s.advance(s.ctx.get_time() + rest_dt)   # one more step at rest (mid-step to mid-step): its contact results are the resting loads
    sag = {key: depth for key, _, _, _, depth in s.contacts() if key in ("L", "P", "K")}
    mode = _heave_mode(s)
    u = Session(build(p.replace(c_wheel=0.0, c_caster=0.0), dt, "real", "law"))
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
