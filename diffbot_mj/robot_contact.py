"""The contact laws of the MuJoCo robot: which contact a world gets, each kind's stated law, the law as MuJoCo pairs.

Under ``contact="law"`` (the robot of real parts' default) every robot-floor contact obeys the stated law of
:class:`analytic.Params`, F_n = k delta + c d(delta)/dt with Coulomb friction mu, per kind (wheel, caster,
chassis): one explicit floor pair per robot collision geom (:func:`law_pairs`), its direct solref set on the
compiled model from the kind's stiffness and damping (:func:`law_solref`). docs/limits.md "Contact law"
derives the mapping. Drake's robot reads the same law (:func:`contact_law_of`).
"""

from __future__ import annotations

import mujoco

from analytic import Params


__all__ = ["CONTACTS", "LAW_IMPEDANCE", "LAW_IMPRATIO", "LAW_SETTLE_RATE", "default_contact", "contact_law_of",
           "law_pairs", "law_solref"]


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
    """The contact a world gets unless told.

    The robot of real parts obeys the stated law of Params (``"law"``, the same in both simulators), unless
    a solver time constant is asked for (a study of MuJoCo's own soft contact); the paper's world keeps its
    stiff solver contact (``"solver"``).

    Args:
        physics: ``paper`` or ``real``.
        contact_timeconst: the solver time constant asked for [s]; None: none.

    Returns:
        ``"law"`` or ``"solver"``.
    """
    return "law" if physics == "real" and contact_timeconst is None else "solver"


def contact_law_of(p: Params, kind: str) -> tuple[float, float, float]:
    """The stated law of a contact kind: (stiffness [N/m], damping [N s/m], friction coefficient [1]).

    Args:
        p: the parameters holding the laws.
        kind: ``"wheel"`` | ``"caster"`` | ``"chassis"`` (the chassis box lands with the caster's law).

    Returns:
        (stiffness [N/m], damping [N s/m], friction coefficient [1]).

    Raises:
        ValueError: an unknown kind.
    """
    if kind == "wheel":
        return p.k_wheel, p.c_wheel, p.mu
    if kind in ("caster", "chassis"):
        return p.k_caster, p.c_caster, (p.mu_caster if kind == "caster" else p.mu)
    raise ValueError(f"unknown contact kind {kind!r}; known: wheel, caster, chassis")


def _kind_of(geom_name: str) -> str:
    return geom_name.split("_")[-2] if geom_name.endswith("_wheel_collision") else geom_name.split("_")[0]


def law_pairs(s: mujoco.MjSpec, p: Params) -> None:
    """One explicit floor pair per robot collision geom, carrying its kind's law (numbers: :func:`law_solref`).

    Explicit pairs take their solref, solimp, friction and condim from the pair alone, so no
    mixing rule of MuJoCo's (solmix average, larger friction, priority) stands between the law and
    the contact; the geoms' dynamic floor contacts are switched off (conaffinity 0).

    Args:
        s: the robot's spec, changed in place (pairs added, impratio set).
        p: the parameters holding the laws.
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


def law_solref(m: mujoco.MjModel, p: Params, dt: float) -> None:
    """Direct (negative) solref of each law pair, from its kind's stiffness and damping.

    MuJoCo's direct reference is a_ref = -(B v + K d r) with K = -solref[0]/d^2, B = -solref[1]/d,
    and a row's force f = (a_ref - a_1)/R, R = (1 - d)/d A_hat, A_hat = body_invweight0 (the floor's
    is 0). At rest (a_1 = 0) f = -(solref[0] r + solref[1] v)/((1 - d) A_hat): solref = -(k, c)(1 - d) A_hat
    gives F = k delta + c d(delta)/dt (delta = -r), the virtual mass of LAW_IMPEDANCE aside.
    Friction rows: a_ref = -v_t/dt (B = 1/dt, the paper world's stiff rolling contact).

    Args:
        m: the compiled model, changed in place.
        p: the parameters holding the laws.
        dt: the timestep [s].
    """
    d = LAW_IMPEDANCE
    for i in range(m.npair):
        g = int(m.pair_geom2[i])
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        k, c, _ = contact_law_of(p, _kind_of(name))
        a_hat = float(m.body_invweight0[m.geom_bodyid[g], 0] + m.body_invweight0[m.geom_bodyid[m.pair_geom1[i]], 0])
        m.pair_solref[i] = [-k * (1.0 - d) * a_hat, -c * (1.0 - d) * a_hat]
        m.pair_solreffriction[i] = [-1.0, -d / dt]
