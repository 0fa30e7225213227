"""Physical feasibility of a MuJoCo run: the assumptions the analytic models make, checked.

The paper's model assumes: wheels roll without slip (longitudinal and lateral),
all three wheels stay on the ground, the chassis stays planar (no roll/pitch,
no tipping), the wheel forces the model needs are available from friction, and
the simulation itself is sound (no MuJoCo warnings, no divergence). Every check
returns a finding; a broken one names the assumption. Nothing is silent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from analytic import Trajectory


__all__ = ["Thresholds", "Finding", "Feasibility", "assess"]


@dataclass(frozen=True)
class Thresholds:
    """Thresholds of the feasibility checks (SI).

    Attributes:
        slip: wheel slip speed [m/s]. MuJoCo's soft contact has a curvature slip of
            v_B omega_B timeconst / 2 (<= 1e-4 m/s in the paper's scenarios at dt = 1 ms,
            README.md "Contacts"); 1e-3 m/s is 10x that: real sliding, not softness.
        friction: friction demand |f_t| / f_n above ``friction * mu`` means the
            contact is at the edge of its cone, i.e. sliding (a fraction of mu, dimensionless).
        load: a normal load below this [N] counts as "left the ground".
        tilt: chassis roll/pitch (angle of its z axis from vertical) [rad] counted
            as tipping.
        planar: tilt [rad] above which the planar-model assumption is broken even
            if the robot does not tip (the contact points move by ~ r * tilt).
    """

    slip: float = 1e-3
    friction: float = 0.98
    load: float = 1e-6
    tilt: float = 0.05
    planar: float = 1e-3


@dataclass
class Finding:
    """One checked assumption of a run: whether it holds, the worst value seen and the limit it was held to.

    Attributes:
        assumption: the assumption's name, e.g. ``"no tipping"`` or ``"left wheel rolls without slip"``.
        ok: whether it holds over the whole run.
        value: the worst value seen (in the unit of ``limit``: [m/s] slip, [N] load, [rad] tilt, a ratio
            for friction demand, a count of warnings or other contacts, 1 for a divergence).
        limit: the threshold it was held to (:class:`Thresholds`; mu for friction demand).
        message: what was seen, in words (names the assumption's failure and when it began).
        t_first: time of the first sample that broke it [s]; None when it holds.
    """

    assumption: str
    ok: bool
    value: float
    limit: float
    message: str
    t_first: float | None = None

    def as_dict(self) -> dict:
        return {"assumption": self.assumption, "ok": self.ok, "value": _num(self.value), "limit": _num(self.limit),
                "t_first": self.t_first, "message": self.message}


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else (None if np.isnan(x) else ("inf" if x > 0 else "-inf"))


def _first(t, bad):
    idx = np.nonzero(bad)[0]
    return float(t[idx[0]]) if idx.size else None


@dataclass
class Feasibility:
    """Every assumption checked on one run (:func:`assess`): feasible when all hold.

    Attributes:
        findings: the :class:`Finding` of every check, in the order checked (soundness first).
    """

    findings: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(f.ok for f in self.findings)

    @property
    def failures(self) -> list[str]:
        return [f"{f.assumption}: {f.message}" for f in self.findings if not f.ok]

    def as_dict(self) -> dict:
        return {"ok": self.ok, "findings": [f.as_dict() for f in self.findings]}


def assess(tr: Trajectory, mu: float, thresholds: Thresholds = Thresholds()) -> Feasibility:
    """Check a MuJoCo trajectory (from :func:`diffbot_mj.simulate_scenario`).

    Args:
        tr: the run, with the runner's extra columns (N_*, slip_*, fd_*, tilt, n_other_contacts) and ``meta``
            (``warnings``, ``settle_warnings``, ``diverged_at``, ``diverged_why``).
        mu: the wheels' friction coefficient (friction demand is held to ``thresholds.friction * mu``).
        thresholds: the limits of the checks.

    Returns:
        The :class:`Feasibility` with one :class:`Finding` per assumption; when no sample is finite only
        the soundness findings (warnings, divergence).
    """
    t = tr.t
    out = Feasibility()
    meta = tr.meta
    # --- soundness first ------------------------------------------------------
    warn = dict(meta.get("warnings", {}))
    for k, v in meta.get("settle_warnings", {}).items():
        warn[f"{k} (settling)"] = v
    out.findings.append(Finding(
        "no MuJoCo warnings", not warn, float(sum(warn.values())), 0.0,
        "none" if not warn else "MuJoCo raised " + ", ".join(f"{k} x{v}" for k, v in warn.items())))
    core = tr.select(["i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "x_B", "y_B"])
    finite = np.all(np.isfinite(core), axis=1)
    div = meta.get("diverged_at")
    bad_t = div if div is not None else _first(t, ~finite)
    out.findings.append(Finding(
        "no divergence", bad_t is None, 0.0 if bad_t is None else 1.0, 0.0,
        "state finite, no reset, speeds physical throughout" if bad_t is None else
        f"simulation diverged at t = {bad_t} s: {meta.get('diverged_why') or 'non-finite state'}"
        + (f" (the run stopped there; {t[-1]:g} s of {meta.get('t_end', t[-1]):g} s recorded)" if div is not None
           else ""),
        bad_t))
    ok_rows = finite
    if not np.any(ok_rows):
        return out
    # --- contacts on the ground ----------------------------------------------
    for k, name in (("L", "left wheel"), ("P", "right wheel"), ("K", "caster")):
        N = np.where(ok_rows, tr[f"N_{k}"], np.inf)
        missing = (~np.isfinite(tr[f"x_{k}"])) & ok_rows
        lifted = missing | (N < thresholds.load)
        out.findings.append(Finding(
            f"{name} on the ground", not np.any(lifted), float(np.min(N)), thresholds.load,
            (f"min normal load {np.min(N):.3g} N" if not np.any(lifted) else
             f"{name} left the ground (no contact or load < {thresholds.load} N) in {int(lifted.sum())} samples, "
             f"first at t = {_first(t, lifted)} s"), _first(t, lifted)))
    # --- no slip -------------------------------------------------------------
    for k, name in (("L", "left wheel"), ("P", "right wheel")):
        s = np.where(ok_rows, tr[f"slip_{k}"], 0.0)
        bad = s > thresholds.slip
        out.findings.append(Finding(
            f"{name} rolls without slip", not np.any(bad), float(np.max(s)), thresholds.slip,
            (f"max slip speed {np.max(s):.3g} m/s" if not np.any(bad) else
             f"{name} slides: slip speed up to {np.max(s):.3g} m/s > {thresholds.slip} m/s, first at t = {_first(t, bad)} s"),
            _first(t, bad)))
    # --- friction demand -------------------------------------------------------
    fd = np.where(ok_rows, np.maximum(tr["fd_L"], tr["fd_P"]), 0.0)
    fd = np.where(np.isfinite(fd), fd, np.inf)
    bad = fd > thresholds.friction * mu
    out.findings.append(Finding(
        "friction demand within mu", not np.any(bad), float(np.max(fd)), float(mu),
        (f"max friction demand |f_t|/f_n = {np.max(fd):.3g} of mu = {mu:g} ({np.max(fd) / mu:.0%})"
         if not np.any(bad) else
         f"the wheels need |f_t|/f_n up to {np.max(fd):.3g} but mu = {mu:g}: friction saturates (sliding), "
         f"first at t = {_first(t, bad)} s"), _first(t, bad)))
    # --- planar / no tipping ---------------------------------------------------
    tilt = np.where(ok_rows, tr["tilt"], 0.0)
    bad = tilt > thresholds.tilt
    out.findings.append(Finding(
        "no tipping", not np.any(bad), float(np.max(tilt)), thresholds.tilt,
        (f"max tilt {np.max(tilt):.3g} rad" if not np.any(bad) else
         f"chassis tipped: roll/pitch up to {np.max(tilt):.3g} rad > {thresholds.tilt} rad, first at t = {_first(t, bad)} s"),
        _first(t, bad)))
    bad = tilt > thresholds.planar
    out.findings.append(Finding(
        "planar motion", not np.any(bad), float(np.max(tilt)), thresholds.planar,
        (f"max tilt {np.max(tilt):.3g} rad" if not np.any(bad) else
         f"chassis not planar: tilt up to {np.max(tilt):.3g} rad > {thresholds.planar} rad, first at t = {_first(t, bad)} s"),
        _first(t, bad)))
    other = np.where(ok_rows, tr["n_other_contacts"], 0.0)
    bad = other > 0
    out.findings.append(Finding(
        "only wheel and caster contacts", not np.any(bad), float(np.max(other)), 0.0,
        "none" if not np.any(bad) else f"unexpected contacts (chassis or outrigger) first at t = {_first(t, bad)} s",
        _first(t, bad)))
    return out
