"""The contact law of the robot of real parts, predicted and measured (docs/limits.md "Contact law").

Each contact kind has F_n = k delta + c d(delta)/dt (``Params.k_wheel``, ``c_wheel``, ``k_caster``,
``c_caster``) and Coulomb friction. Two consequences a simulator must reproduce:

* **static sag**: the resting loads are statically determinate (three contacts, three equilibrium
  equations), so each contact sinks by delta_i = N_i / k_i, independent of any solver setting;
* **heave frequency**: with the damping set to zero the resting robot is a linear vibrating system,
  mass matrix M (of the bodies that ``robot.mass_layout`` builds from Params) and stiffness
  K = J_n^T diag(k) J_n (the contacts' normal Jacobians), constrained by the gearboxes and by the
  wheels' tangential grip. Its heave mode is the generalised eigenvector of (N^T K N, N^T M N), N
  the null space of the constraints, with the largest vertical share.

:func:`measure_mujoco` times both in MuJoCo; ``diffbot_mj.drake.measure_drake`` in Drake.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg as sla

from analytic import Params

from .robot import CASTER_RADIUS, BuiltModel, build_model, contact_law_of
from .simulation import settle


__all__ = ["SAG_TOL", "FREQ_TOL", "static_loads", "predicted_sag", "HeaveMode", "rest", "heave_of", "heave_mode",
           "modal_frequency", "LawMeasurement", "measure_mujoco", "MAX_SAG_SHARE", "law_range_violations"]


#: Both are the specification's acceptance bands (2 %); the measured errors are 1e-5 (sag) and
#: 0.15 % (frequency: MuJoCo's virtual contact mass, robot.LAW_IMPEDANCE) in MuJoCo.
SAG_TOL = 0.02
FREQ_TOL = 0.02


#: The largest static penetration the linear law describes, as a share of the contact's radius. The wheel's
#: law is a 5 mm Winkler tread on r = 50 mm linearised at its resting load (docs/limits.md section 9): at
#: delta = 0.1 r the tread is squeezed through and the rim meets the floor; the caster's is Hertz contact,
#: whose contact radius sqrt(R delta) reaches a third of the ball's radius there. The defaults sink
#: 7.2e-5 m (0.14 % of r) and 3.1e-6 m (0.02 % of the caster's).
MAX_SAG_SHARE = 0.1


def law_range_violations(p: Params) -> list[str]:
    """The contacts whose predicted static sag leaves the linear law's range (:data:`MAX_SAG_SHARE`).

    A stiffness such as ``k_wheel = 1e-300`` computes, but the robot it describes has no wheels: it sinks
    through them and rests on its chassis, and every finding of such a run is about a robot nobody has.

    Args:
        p: the parameters (the contact stiffnesses and what sets the resting loads).

    Returns:
        One sentence per offending parameter, naming its value, the sag, the limit and the allowed range
        (empty when every contact is inside the law's range). Contacts the static balance leaves unloaded
        or pulling (a robot that tips at rest) are judged by the run, not here.
    """
    loads, sag = static_loads(p), predicted_sag(p)
    out: list[str] = []
    for name, k, contacts, radius, what in (("k_wheel", p.k_wheel, ("L", "P"), p.r, "wheel radius r"),
                                            ("k_caster", p.k_caster, ("K",), CASTER_RADIUS, "caster radius")):
        worst = max(contacts, key=lambda c: sag[c])
        limit = MAX_SAG_SHARE * radius
        if loads[worst] > 0 and not sag[worst] <= limit:
            k_min = loads[worst] / limit
            out.append(f"{name} = {k:g} N/m sinks contact {worst} by {sag[worst]:.3g} m under its resting load "
                       f"{loads[worst]:.3g} N, more than {MAX_SAG_SHARE:.0%} of the {what} ({radius:g} m), where the "
                       f"linear contact law stops describing a wheel or ball (docs/limits.md section 9): allowed "
                       f"{name} >= {k_min:.3g} N/m with these loads, which m, g, l_T, l_K, l_L and l_P set (the default "
                       f"{name} is {Params.__dataclass_fields__[name].default:g} N/m)")
    return out


def static_loads(p: Params) -> dict[str, float]:
    """Normal loads [N] of the robot at rest on L, P, K: force, roll and pitch balance about B_0.

    Args:
        p: the parameters (m, g, l_L, l_P, l_K, l_T).

    Returns:
        {"L", "P", "K"} -> normal load [N]; a negative one pulls (the robot would tip at rest).
    """
    a = 0.5 * (p.l_P - p.l_L)
    A = np.array([[1.0, 1.0, 1.0], [p.l_L, -p.l_P, -a], [0.0, 0.0, p.l_K]])
    b = np.array([p.m * p.g, 0.0, p.l_T * p.m * p.g])
    n = np.linalg.solve(A, b)
    return {"L": float(n[0]), "P": float(n[1]), "K": float(n[2])}


def predicted_sag(p: Params) -> dict[str, float]:
    """Penetration [m] of each contact at rest, N_i / k_i.

    Args:
        p: the parameters (the resting loads' and the stiffnesses k_wheel, k_caster).

    Returns:
        {"L", "P", "K"} -> sag [m].
    """
    n = static_loads(p)
    return {"L": n["L"] / p.k_wheel, "P": n["P"] / p.k_wheel, "K": n["K"] / p.k_caster}


@dataclass(frozen=True)
class HeaveMode:
    """The predicted heave mode of the resting robot (MuJoCo's generalised coordinates).

    Attributes:
        frequency: the heave mode's frequency [Hz].
        qvel: (nv,) mode shape as a velocity, vertical chassis speed 1 m/s.
        modal_row: (nv,) row that maps qvel to this mode's (mass-normalised) velocity.
        all_frequencies: every mode's frequency of the constrained linear system [Hz], ascending.
    """

    frequency: float          # Hz
    qvel: np.ndarray          # (nv,) mode shape as a velocity, vertical chassis speed 1 m/s
    modal_row: np.ndarray     # (nv,) row that maps qvel to this mode's (mass-normalised) velocity
    all_frequencies: np.ndarray


def rest(bm: BuiltModel, d: mujoco.MjData, seconds: float = 1.5, rate: float = 40.0) -> None:
    """Put the robot at its static equilibrium: settle under an added velocity decay of ``rate`` [1/s].

    The runner's settle zeroes velocities once; this robot's pitch mode (the rotors' 14 kg m^2
    about the axle on the caster's spring, ~4 Hz) is damped with a ratio of ~2e-4 and would rock for
    minutes. 40/s damps it near critically (a much larger rate overdamps it: it would creep).

    Args:
        bm: the built model.
        d: its data, changed in place (at rest, time 0).
        seconds: how long the decayed settle runs [s].
        rate: the velocity decay [1/s].
    """
    settle(bm, d, 0.0, 0.05)
    decay = float(np.exp(-rate * bm.model.opt.timestep))
    for _ in range(int(round(seconds / bm.model.opt.timestep))):
        mujoco.mj_step(bm.model, d)
        d.qvel[:] *= decay
    d.qvel[:] = 0.0
    d.time = 0.0
    mujoco.mj_forward(bm.model, d)


def _contacts(bm: BuiltModel, d: mujoco.MjData) -> dict[str, int]:
    keys = {bm.ids["geom_L"]: "L", bm.ids["geom_P"]: "P", bm.ids["geom_K"]: "K"}
    out = {}
    for i in range(d.ncon):
        c = d.contact[i]
        for g in (c.geom1, c.geom2):
            if g in keys:
                out[keys[g]] = i
    return out


def heave_mode(bm: BuiltModel, d: mujoco.MjData) -> HeaveMode:
    """The linear model's heave mode at the rest state ``d`` (module docstring).

    Args:
        bm: the built model (``contact="law"``, physics ``real``: rotor joints).
        d: its data at rest (:func:`rest`), with the contacts active.

    Returns:
        The heave mode.
    """
    m, p = bm.model, bm.params
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    rows_n, k, grip = [], [], []
    for key, i in sorted(_contacts(bm, d).items()):
        c = d.contact[i]
        g = c.geom2 if c.geom1 == bm.ids["floor"] else c.geom1
        jp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jp, None, c.pos, m.geom_bodyid[g])
        fr = c.frame.reshape(3, 3)
        rows_n.append(fr[0] @ jp)
        k.append(contact_law_of(p, "wheel" if key in "LP" else "caster")[0])
        if key in "LP" or p.mu_caster > 0:
            grip += [fr[1] @ jp, fr[2] @ jp]
    for side in ("L", "P"):
        r = np.zeros(m.nv)
        r[m.jnt_dofadr[bm.ids[f"jnt_rotor_{side}"]]] = 1.0
        r[m.jnt_dofadr[bm.ids[f"jnt_{side}"]]] = -p.gear_sense * p.p_G
        grip.append(r)
    return heave_of(M, np.array(rows_n), np.array(k), np.array(grip), vertical=2)


def heave_of(M: np.ndarray, Jn: np.ndarray, k: np.ndarray, G: np.ndarray, vertical: int) -> HeaveMode:
    """Heave mode of mass matrix M (nv, nv), contact normals Jn (nc, nv) with stiffnesses k (nc,), constraints G.

    ``vertical``: the index of the chassis' vertical speed in the velocity vector (the mode is the one
    with the largest share of it, scaled to 1 m/s there).

    Args:
        M: (nv, nv) the mass matrix [SI].
        Jn: (nc, nv) the contacts' normal Jacobians.
        k: (nc,) the contacts' stiffnesses [N/m].
        G: (ng, nv) the velocity constraints (gearboxes, tangential grip), G qvel = 0.
        vertical: as above.

    Returns:
        The heave mode.
    """
    N = sla.null_space(G)
    K = Jn.T @ np.diag(k) @ Jn
    w2, X = sla.eigh(N.T @ K @ N, N.T @ M @ N)
    shapes = N @ X
    share = np.abs(shapes[vertical]) / np.linalg.norm(shapes, axis=0)
    j = int(np.argmax(share))
    v = shapes[:, j] / shapes[vertical, j]
    return HeaveMode(float(np.sqrt(w2[j]) / (2 * np.pi)), v, X[:, j] @ N.T @ M,
                     np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi))


def modal_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency [Hz] of an oscillating signal from its interpolated zero crossings (>= 4 needed).

    Args:
        t: (n,) sample times [s].
        y: (n,) the signal, oscillating about 0.

    Returns:
        The frequency [Hz]: half the crossings per second, between the first and last crossing.

    Raises:
        ValueError: fewer than 4 zero crossings.
    """
    s = np.signbit(y)
    idx = np.flatnonzero(s[:-1] != s[1:])
    if idx.size < 4:
        raise ValueError(f"{idx.size} zero crossings: too few to time an oscillation")
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return float((idx.size - 1) / (2.0 * (tc[-1] - tc[0])))


@dataclass(frozen=True)
class LawMeasurement:
    """Sag [m] per contact (measured, predicted), heave frequency [Hz] (measured, predicted).

    Attributes:
        sag: {contact: sag [m]} measured at rest.
        sag_predicted: {contact: sag [m]} predicted, N_i / k_i.
        frequency: the measured undamped heave frequency [Hz].
        frequency_predicted: the linear model's heave frequency [Hz].
    """

    sag: dict
    sag_predicted: dict
    frequency: float
    frequency_predicted: float

    def sag_errors(self) -> dict[str, float]:
        return {k: self.sag[k] / self.sag_predicted[k] - 1.0 for k in self.sag_predicted}

    @property
    def frequency_error(self) -> float:
        return self.frequency / self.frequency_predicted - 1.0


def measure_mujoco(p: Params, dt: float = 1e-4, periods: int = 20, amplitude: float = 1e-3) -> LawMeasurement:
    """Sag at rest and undamped heave frequency of the MuJoCo robot under ``contact="law"``.

    The heave run starts at rest with the contact damping set to zero and the velocity of the
    predicted heave mode (``amplitude`` m/s vertically, ~5 um of travel); its frequency is timed on
    that mode's velocity. ``dt`` resolves the law (at 1e-4 s RK4's phase error is < 1e-6).

    Args:
        p: the parameters of the robot of real parts.
        dt: the timestep [s].
        periods: how many predicted heave periods the run lasts.
        amplitude: the initial vertical chassis speed of the mode [m/s].

    Returns:
        The measured and predicted sag and heave frequency.
    """
    bm = build_model(p, physics="real", contact="law", dt=dt)
    m = bm.model
    d = mujoco.MjData(m)
    rest(bm, d)
    sag = {key: -float(d.contact[i].dist) for key, i in _contacts(bm, d).items()}
    mode = heave_mode(bm, d)
    m.pair_solref[:, 1] = 0.0                 # undamped: only the springs and the masses
    d.qvel[:] = amplitude * mode.qvel
    n = int(round(periods / mode.frequency / dt))
    y = np.empty(n)
    for i in range(n):
        mujoco.mj_step(m, d)
        y[i] = mode.modal_row @ d.qvel
    f = modal_frequency((np.arange(n) + 1) * dt, y)
    return LawMeasurement(sag, predicted_sag(p), f, mode.frequency)
