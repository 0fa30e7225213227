"""The paper's DC motors and chassis drag as MuJoCo callbacks, dispatched per model.

MuJoCo's callbacks (``mjcb_act_dyn``, ``mjcb_passive``) are process-global.
This module installs ONE dispatcher for each and keeps a registry keyed by the
address of the ``mjModel``: a model sees only the handler registered for it;
models not registered fall through to whatever callback was installed before
(or get MuJoCo's default: act_dot = 0, no extra passive force). The context
manager :func:`motor_callbacks` registers a model on entry and, when the last
registered model leaves, restores the callbacks that were installed before.

Motor (eq. 11a,b, with the common supply resistance R_z coupling both motors)::

    L di_x/dt = u_x U_0 - K w_x - R i_x - R_z (i_L + i_P)

with i_x = ``d.act`` of actuator x (the state MuJoCo integrates: every stage of
RK4 calls this), w_x = ``d.actuator_velocity`` = p_G * wheel speed (motor side)
and u_x = ``d.ctrl``. The torque K i_x is the actuator's fixed gain; the gear
p_G takes it to the wheel. J and k_r are the hinge's armature and damping.

Chassis drag (paper eq. 4, 5): force -k_v v_B h at B and torque -k_w w_B about
the vertical, added to ``qfrc_passive`` by ``mj_applyFT``; v_B is the velocity of
B along the heading h (the chassis x axis projected on the ground), w_B the
vertical component of the chassis angular velocity.

Limitation of the Python bindings (measured, mujoco 4.0.1): while ANY Python
``mjcb_*`` callback is installed, ``MjSpec.compile()`` fails with "engine
error: Python exception raised" (the compiler runs the engine on a model that
has no Python object). Compile first, then enter :func:`motor_callbacks`.
"""

from __future__ import annotations

import contextlib
import threading

import mujoco
import numpy as np

from analytic import Params


__all__ = ["MotorHandler", "installed", "registered_models", "motor_callbacks"]


class MotorHandler:
    """Callbacks of one compiled diffbot model.

    Args:
        model: the compiled model (its actuators' activation addresses and the chassis' free joint are read).
        params: the parameters of the motors (L, R, R_z, K, U_0) and the drag (k_v, k_omega).
        ids: the model's ids as :attr:`diffbot_mj.robot.BuiltModel.ids` (``act_L``, ``act_P``, ``chassis``).
        motor_dyn: whether :meth:`act_dyn` integrates the currents (``False``: this model's act_dyn falls
            through to the callback installed before).
        drag: whether :meth:`passive` applies the chassis drag; off anyway when the chassis has no free joint
            (test stand).
    """

    def __init__(self, model: mujoco.MjModel, params: Params, ids: dict, motor_dyn: bool = True,
                 drag: bool = True):
        self.p = params
        self.motor_dyn = motor_dyn
        self.drag = drag
        self.act_L = ids["act_L"]
        self.act_P = ids["act_P"]
        self.adr_L = int(model.actuator_actadr[self.act_L])
        self.adr_P = int(model.actuator_actadr[self.act_P])
        self.chassis = ids["chassis"]
        ja = int(model.body_jntadr[self.chassis])
        free = model.body_jntnum[self.chassis] == 1 and model.jnt_type[ja] == mujoco.mjtJoint.mjJNT_FREE
        self.dof = int(model.jnt_dofadr[ja]) if free else -1
        if not free:
            self.drag = False       # chassis fixed (test stand): no chassis motion, no drag
        self._f = np.zeros(3)
        self._tq = np.zeros(3)
        self.calls = {"act_dyn": 0, "passive": 0}

    def act_dyn(self, m, d, idx: int) -> float:
        self.calls["act_dyn"] += 1
        p = self.p
        iL = d.act[self.adr_L]
        iP = d.act[self.adr_P]
        i = iL if idx == self.act_L else iP
        w = d.actuator_velocity[idx]
        return (d.ctrl[idx] * p.U_0 - p.K * w - p.R * i - p.R_z * (iL + iP)) / p.L

    def passive(self, m, d) -> None:
        self.calls["passive"] += 1
        if not self.drag:
            return
        b = self.chassis
        R = d.xmat[b].reshape(3, 3)
        hx, hy = R[0, 0], R[1, 0]
        nh = (hx * hx + hy * hy) ** 0.5
        hx, hy = hx / nh, hy / nh
        # free joint: qvel[0:3] = world linear velocity of the body origin (= B),
        # qvel[3:6] = angular velocity in the body frame
        j = self.dof
        v = d.qvel[j:j + 3]
        wz = R[2] @ d.qvel[j + 3:j + 6]
        vB = v[0] * hx + v[1] * hy
        f = self._f
        f[0] = -self.p.k_v * vB * hx
        f[1] = -self.p.k_v * vB * hy
        f[2] = 0.0
        self._tq[2] = -self.p.k_omega * wz
        mujoco.mj_applyFT(m, d, f, self._tq, d.xpos[b], b, d.qfrc_passive)


_LOCK = threading.RLock()
_REGISTRY: dict[int, MotorHandler] = {}
_SAVED: dict[str, object] = {}


def _dispatch_act_dyn(m, d, idx):
    h = _REGISTRY.get(m._address)
    if h is not None and h.motor_dyn:
        return h.act_dyn(m, d, idx)
    prev = _SAVED.get("act_dyn")
    return prev(m, d, idx) if prev is not None else 0.0


def _dispatch_passive(m, d):
    h = _REGISTRY.get(m._address)
    if h is not None:
        h.passive(m, d)
        return
    prev = _SAVED.get("passive")
    if prev is not None:
        prev(m, d)


def installed() -> bool:
    """Are the diffbot dispatchers the process' current callbacks?

    Returns:
        True when both ``mjcb_act_dyn`` and ``mjcb_passive`` are this module's dispatchers.
    """
    return mujoco.get_mjcb_act_dyn() is _dispatch_act_dyn and mujoco.get_mjcb_passive() is _dispatch_passive


def registered_models() -> int:
    """How many models have a handler registered (inside :func:`motor_callbacks`) right now.

    Returns:
        The number of registered models; 0 when the dispatchers are not installed.
    """
    return len(_REGISTRY)


@contextlib.contextmanager
def motor_callbacks(model: mujoco.MjModel, handler: MotorHandler):
    """Install the dispatchers (if not yet) and register ``handler`` for ``model`` while inside.

    On exit the model is unregistered; when no model is left, the callbacks that
    were installed before the first entry are restored (also after an exception).

    Args:
        model: the compiled model (compile before entering: see the module docstring).
        handler: its :class:`MotorHandler`.

    Yields:
        ``handler``.

    Raises:
        RuntimeError: ``model`` already has a handler registered.
    """
    key = model._address
    with _LOCK:
        if key in _REGISTRY:
            raise RuntimeError("this MjModel already has diffbot callbacks registered")
        if not _REGISTRY:
            _SAVED["act_dyn"] = mujoco.get_mjcb_act_dyn()
            _SAVED["passive"] = mujoco.get_mjcb_passive()
            mujoco.set_mjcb_act_dyn(_dispatch_act_dyn)
            mujoco.set_mjcb_passive(_dispatch_passive)
        _REGISTRY[key] = handler
    try:
        yield handler
    finally:
        with _LOCK:
            _REGISTRY.pop(key, None)
            if not _REGISTRY:
                mujoco.set_mjcb_act_dyn(_SAVED.pop("act_dyn", None))
                mujoco.set_mjcb_passive(_SAVED.pop("passive", None))
