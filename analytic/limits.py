"""Where the paper's model stops holding: predicted contact loads, friction demand, first events.

From a rigid-body trajectory (the paper's model with the CoG terms, ``model="rigid"``)
this module computes, with the full force and moment balance of docs/limits.md:

* the normal load of each wheel and the caster over time, including the inertial
  forces at the CoG height ``h_T``, the drag force at the axle height ``r`` and,
  for ``physics="real"``, the rotors' reaction (J dw/dt, pitch) and gyroscopic
  (J w w_B, roll) moments; under ``physics="paper"`` the rotors push nothing back,
  as in that world (only the wheels' own spin inertia does);
* the friction demand |F| / N of each wheel, with the statically indeterminate
  lateral force split between the wheels in proportion to their normal loads;
* the predicted first time of each event: ``slip`` (demand reaching
  :data:`SATURATION_FRACTION` mu on a loaded wheel), ``lift_off`` (a normal load below
  :data:`LIFT_FRACTION` m g) and ``tip`` (a lift-off that lasts), each held for
  :data:`HOLD` -- the same thresholds and hysteresis MuJoCo's events are timed by.

No MuJoCo here: numpy and the analytic model only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .linear import kinematic_rows
from .rigid import RigidModel
from .params import PAPER, Params
from .trajectory import Trajectory


__all__ = ["PHYSICS", "CONTACTS", "KINDS", "REAL_DEFAULTS", "base_params", "tip_pair", "Event", "Prediction", "loads",
           "demand_of", "first_run", "events_of", "predict"]


PHYSICS = ("paper", "real")
CONTACTS = ("left_wheel", "right_wheel", "caster")
KINDS = ("slip", "lift_off", "tip")

#: What the real robot's world changes in the defaults (docs/limits.md): a tyre's friction.
REAL_DEFAULTS = {"mu": 1.0}

# One definition of each event for the prediction and for MuJoCo (diffbot_mj.events.emergent uses these
# same constants), so that predicted and emergent onsets are comparable (docs/limits.md, "Thresholds").
#: A wheel saturates when its friction demand |F| / N reaches this fraction of mu. MuJoCo's elliptic cone
#: holds a sliding contact at |f_t| / f_n = mu only to rounding (measured: 1.00000000 mu), so a threshold at
#: mu itself would hinge on the last bit; below saturation MuJoCo's demand stays within 4e-4 (of ~5) of the
#: predicted one in fig9, 1/14 of the 0.1 % margin.
SATURATION_FRACTION = 0.999
#: A contact is unloaded below this fraction of the robot's weight m g.
LIFT_FRACTION = 0.01
#: An unloaded or saturated state must hold this long to count (hysteresis) [s]; the event is timed at the
#: onset of that run.
HOLD = 0.005


def base_params(physics: str = "paper") -> Params:
    """The preset a ``--physics`` variant starts from (``--set`` and TOML apply on top).

    Args:
        physics: ``paper`` (the paper's values) or ``real`` (with :data:`REAL_DEFAULTS` applied).

    Returns:
        The preset's parameters.

    Raises:
        ValueError: an unknown physics.
    """
    _check_physics(physics)
    return PAPER if physics == "paper" else PAPER.replace(**REAL_DEFAULTS)


def _check_physics(physics: str) -> None:
    if physics not in PHYSICS:
        raise ValueError(f"physics = {physics!r}; allowed: {', '.join(PHYSICS)}")


def tip_pair(lifted: str) -> str:
    """The pair of contacts the robot tips over when ``lifted`` leaves the ground.

    Args:
        lifted: the contact that lifts off, one of :data:`CONTACTS`.

    Returns:
        The other two contacts joined by ``+``, in :data:`CONTACTS` order (e.g. ``right_wheel+caster``).
    """
    return "+".join(c for c in CONTACTS if c != lifted)


@dataclass(frozen=True)
class Event:
    """One event: what, where, when.

    Attributes:
        kind: ``slip`` | ``lift_off`` | ``tip``.
        contact: ``left_wheel`` | ``right_wheel`` | ``caster``; for ``tip`` the pair
            of contacts tipped over, e.g. ``right_wheel+caster``.
        t: onset time [s].
        note: how it was found.
    """

    kind: str
    contact: str
    t: float
    note: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Event.kind = {self.kind!r}; allowed: {', '.join(KINDS)}")


@dataclass(frozen=True)
class Prediction:
    """Predicted contact loads and events of one rigid-body trajectory.

    Attributes:
        t: (n,) sample times [s].
        normal: (n, 3) normal loads [N], columns :data:`CONTACTS`.
        traction: (n, 2, 2) ground force on each wheel in the body frame [N]:
            ``traction[:, w] = (longitudinal, lateral)``, w = 0 left, 1 right.
        demand: (n, 2) friction demand |F| / N of each wheel (inf where N <= 0 and the wheel is pushed, 0 where
            it has neither load nor force).
        events: the first event of each kind and contact, sorted by time.
        physics: ``paper`` | ``real``.
        mu: the friction coefficient the demand was compared with.
        notes: assumptions that shaped the numbers.
    """

    t: np.ndarray
    normal: np.ndarray
    traction: np.ndarray
    demand: np.ndarray
    events: tuple
    physics: str
    mu: float
    notes: tuple = field(default_factory=tuple)

    @property
    def first(self) -> Event | None:
        """The first event (ends the prediction's validity), or None: the model holds throughout."""
        return self.events[0] if self.events else None

    def verdict(self) -> str:
        """``valid`` or the kind of the first event."""
        return "valid" if self.first is None else self.first.kind


def loads(p: Params, traj: Trajectory, physics: str = "paper",
          wheel_spin_inertia: float = 0.0, products: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Normal loads and wheel traction along a rigid-body trajectory.

    Args:
        p: parameters (the trajectory's geometry applied).
        traj: a trajectory with the columns t, u_L, u_P, i_L, i_P, omega_L, omega_P
            (the rigid-body model's, or any run of the same robot).
        physics: ``paper`` (rotors without reaction) | ``real`` (rotor bodies geared
            by ``p.gear_sense``).
        wheel_spin_inertia: each wheel's own spin inertia [kg m^2] (a body in both
            worlds; the MuJoCo robot's is 0.5 m_w r^2).
        products: the whole robot's products of inertia about its CoG (I_xz, I_yz) [kg m^2],
            tensor elements in the body frame (a caster below the axle makes I_xz != 0); the
            yawing robot's angular momentum (I_xz, I_yz, J_T) omega_B adds the moments
            (I_xz dw_B - I_yz w_B^2) about x and (I_yz dw_B + I_xz w_B^2) about y.

    Returns:
        normal (n, 3) [N] in :data:`CONTACTS` order, traction (n, 2, 2) [N].
    """
    _check_physics(physics)
    x = np.column_stack([traj["i_L"], traj["i_P"], traj["omega_L"], traj["omega_P"]])
    u = np.column_stack([traj["u_L"], traj["u_P"]])
    model = RigidModel(p)
    dx = model.rhs(x.T, u.T).T                              # every sample at once (elementwise)
    w, dw = x[:, 2:4], dx[:, 2:4]                          # motor side
    gv, gw = kinematic_rows(p)
    v_B, w_B = w @ gv, w @ gw
    dv_B, dw_B = dw @ gv, dw @ gw
    a_x = dv_B - p.l_T * w_B**2                            # CoG acceleration, body frame
    a_y = v_B * w_B + p.l_T * dw_B
    # spin angular momentum about the axle (+y, a forward-rolling wheel spins about +y)
    H = wheel_spin_inertia * w.sum(axis=1) / p.p_G
    dH = wheel_spin_inertia * dw.sum(axis=1) / p.p_G
    if physics == "real":
        j_ax = p.J - wheel_spin_inertia / p.p_G**2         # the rotor body's axial inertia
        H = H + p.gear_sense * j_ax * w.sum(axis=1)
        dH = dH + p.gear_sense * j_ax * dw.sum(axis=1)
    I_xz, I_yz = products
    dH_x = -w_B * H + I_xz * dw_B - I_yz * w_B**2          # z x y = -x: gyroscopic roll moment
    dH_y = dH + I_yz * dw_B + I_xz * w_B**2
    a = 0.5 * (p.l_P - p.l_L)
    mg = p.m * p.g
    # moments about the ground point below B (docs/limits.md, eq. L1-L3)
    A = np.array([[1.0, 1.0, 1.0],
                  [p.l_L, -p.l_P, -a],
                  [0.0, 0.0, p.l_K]])
    rhs = np.column_stack([np.full_like(a_x, mg),
                           dH_x - p.m * p.h_T * a_y,
                           p.l_T * mg - p.r * p.k_v * v_B - dH_y - p.m * p.h_T * a_x])
    normal = np.linalg.solve(A, rhs.T).T
    M = p.K * x[:, :2] - p.k_r * w - p.J * dw              # eq. (12a,b), motor side
    F_x = M / p.r_G
    F_lat = p.m * a_y                                      # the caster is frictionless
    NL, NP = normal[:, 0], normal[:, 1]
    tot = NL + NP
    share_L = np.where(tot > 0, NL / np.where(tot > 0, tot, 1.0), 0.5)
    traction = np.empty((len(a_x), 2, 2))
    traction[:, 0, 0], traction[:, 1, 0] = F_x[:, 0], F_x[:, 1]
    traction[:, 0, 1] = F_lat * share_L
    traction[:, 1, 1] = F_lat * (1.0 - share_L)
    return normal, traction


def demand_of(normal: np.ndarray, traction: np.ndarray) -> np.ndarray:
    """(n, 2) |F| / N of each wheel; inf where the wheel carries no load and is pushed.

    Args:
        normal: (n, 3) normal loads [N], columns :data:`CONTACTS` (the wheels' are the first two).
        traction: (n, 2, 2) ground force on each wheel in the body frame [N] (longitudinal, lateral).

    Returns:
        (n, 2) the friction demand [1] of the left and right wheel; 0 where a wheel has neither load nor force.
    """
    f = np.hypot(traction[:, :, 0], traction[:, :, 1])
    N = normal[:, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(N > 0, f / np.where(N > 0, N, 1.0), np.where(f > 0, np.inf, 0.0))
    return d


def first_run(mask: np.ndarray, n_hold: int) -> int | None:
    """Index of the first sample that starts a run of >= n_hold True samples (or runs to the end).

    Args:
        mask: (n,) the condition per sample.
        n_hold: the number of samples a run must last.

    Returns:
        The run's first index, or None when no run qualifies.
    """
    m = np.asarray(mask, bool).ravel()
    n = len(m)
    # runs of True as [start, end) from the edges of the padded mask
    edge = np.diff(np.concatenate(([False], m, [False])).astype(np.int8))
    start, end = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
    hit = np.flatnonzero((end - start >= n_hold) | (end == n))
    return int(start[hit[0]]) if hit.size else None


def events_of(t: np.ndarray, normal: np.ndarray, demand: np.ndarray, mu: float,
              tip_hold: float = 0.05, weight: float = 0.0, hold: float = HOLD,
              saturation: float = SATURATION_FRACTION, lift_fraction: float = LIFT_FRACTION) -> tuple:
    """Predicted events (sorted by time): first saturation per wheel, first lift-off per contact, tip.

    The thresholds and hysteresis are those of :func:`diffbot_mj.events.emergent`: a wheel
    saturates at demand >= ``saturation * mu`` while it carries >= ``lift_fraction * weight``;
    a contact is unloaded below ``lift_fraction * weight``; either state must last ``hold``
    seconds (or to the end of the run) and is timed at its onset. A tip is predicted at the
    onset of the first lift-off that lasts ``tip_hold`` seconds (or to the end of the run):
    a shorter one is a hop, the load returns.

    Args:
        t: (n,) uniform sample times [s].
        normal: (n, 3) normal loads [N], columns :data:`CONTACTS`.
        demand: (n, 2) friction demand of each wheel (:func:`demand_of`).
        mu: the friction coefficient [1].
        tip_hold: how long a lift-off must last to be a tip [s].
        weight: the robot's weight m g [N] (0: unloaded means a load <= 0).
        hold: how long a saturated or unloaded state must last to count [s].
        saturation: the fraction of mu at which a wheel saturates [1].
        lift_fraction: the fraction of ``weight`` below which a contact is unloaded [1].

    Returns:
        The events (``slip``, ``lift_off``, ``tip``), sorted by time, then by kind.
    """
    out = []
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    n_hold = max(1, int(round(hold / dt)))
    n_min = lift_fraction * weight
    unloaded = normal < n_min if n_min > 0 else normal <= 0
    for w, name in enumerate(CONTACTS[:2]):
        k = first_run((demand[:, w] >= saturation * mu) & ~unloaded[:, w], n_hold)
        if k is not None:
            out.append(Event("slip", name, float(t[k]), f"friction demand reaches {saturation:g} mu = "
                             f"{saturation * mu:.4g} on a loaded wheel for >= {hold * 1e3:g} ms"))
    n_tip = max(1, int(round(tip_hold / dt)))
    tips = []
    for c, name in enumerate(CONTACTS):
        k = first_run(unloaded[:, c], n_hold)
        if k is not None:
            out.append(Event("lift_off", name, float(t[k]), f"predicted normal load < {lift_fraction:g} m g for "
                             f">= {hold * 1e3:g} ms"))
        k = first_run(unloaded[:, c], n_tip)
        if k is not None:
            tips.append((float(t[k]), name))
    if tips:
        tt, name = min(tips)
        out.append(Event("tip", tip_pair(name), tt,
                         f"{name} stays unloaded >= {tip_hold * 1e3:g} ms (or to the end)"))
    return tuple(sorted(out, key=lambda e: (e.t, KINDS.index(e.kind))))


def predict(p: Params, traj: Trajectory, physics: str = "paper", wheel_spin_inertia: float = 0.0,
            tip_hold: float = 0.05, products: tuple[float, float] = (0.0, 0.0)) -> Prediction:
    """Predicted limits of the paper's model along ``traj`` (see the module docstring).

    Args:
        p: parameters, with the scenario's geometry applied (``scenario.params(base)``).
        traj: the rigid-body trajectory, e.g. ``analytic.simulate_scenario(sc, base, model="rigid")``.
        physics: ``paper`` | ``real``.
        wheel_spin_inertia: each wheel's own spin inertia [kg m^2].
        tip_hold: how long a lift-off must last to be a tip [s].
        products: (I_xz, I_yz) about the CoG [kg m^2] (:func:`loads`).

    Returns:
        The loads, friction demand and first events along the trajectory, with the assumptions made.

    Raises:
        ValueError: an unknown physics.
    """
    normal, traction = loads(p, traj, physics, wheel_spin_inertia, products)
    demand = demand_of(normal, traction)
    t = np.asarray(traj.t, float)
    notes = ("lateral force split between the wheels in proportion to their normal loads (statically "
             "indeterminate: both wheels' lateral forces act on the axle line)",
             f"CoG height h_T = {p.h_T:g} m; rotors {'geared, reacting on the chassis' if physics == 'real' else 'without reaction (paper world)'}")
    return Prediction(t, normal, traction, demand, events_of(t, normal, demand, p.mu, tip_hold, p.m * p.g), physics, p.mu,
                      notes)
