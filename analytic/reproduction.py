"""Tables III-VI as printed beside the computed values, and why they differ.

Everything in the generated document is computed here; the only typed-in
numbers are the paper's printed tables (PRINTED), which are the object of study.
"""

from __future__ import annotations

import math

import numpy as np

from . import geometry
from .conventions import STATES, UNITS
from .linear import DAE_STATES, reduced_state_space, steady_state_15, steady_state_matrix
from .rigid import steady_state_rigid
from .solvers import simulate
from .params import PAPER, ParameterError, Params, names
from .scenarios import CASES, SCENARIOS, get_scenario


__all__ = ["KEYS", "UNITS", "PRINTED", "half_ulp", "printed_matches", "printed_truncates", "match_mark",
           "case_tables", "own_balance_residuals", "rounding_budget", "single_parameter_search", "claims",
           "scenario_final_states"]


KEYS = STATES

#: Tables III-VI exactly as printed (strings keep the printed digits).
PRINTED: dict[str, dict[str, str]] = {
    "A": dict(i_L="1.3514", i_P="1.3514", omega_L="6.75", omega_P="6.75", M_L="0.000001", M_P="0.000001",
              v_B="0.0013513", omega_B="0"),
    "B": dict(i_L="-0.2772", i_P="1.6287", omega_L="0.2842", omega_P="6.7818", M_L="-0.001176", M_P="1.03010",
              v_B="0.006757", omega_B="0.7776"),
    "C": dict(i_L="1.6288", i_P="-0.2773", omega_L="6.4721", omega_P="0.2842", M_L="0.00334400",
              M_P="-0.00334141", v_B="0.0129441", omega_B="-0.7776"),
    "D": dict(i_L="-0.2773", i_P="1.6286", omega_L="0.2842", omega_P="6.4721", M_L="-0.00334148",
              M_P="0.00334159", v_B="0.0005686", omega_B="0.7776"),
}


def half_ulp(s: str) -> float:
    """Half a unit of the last printed digit.

    Args:
        s: a printed decimal number, e.g. ``"-0.2772"``.

    Returns:
        0.5 * 10^-(digits after the point), e.g. 5e-5 for ``"-0.2772"``; 0.5 for an integer.
    """
    s = s.lstrip("-")
    return 0.5 * 10.0 ** (-(len(s.split(".")[1]) if "." in s else 0))


def printed_matches(value: float, printed: str, scale: float = 1.0) -> bool:
    """Does ``value / scale`` round to the printed digits?

    Args:
        value: the computed value.
        printed: the printed digits.
        scale: the factor the printed number is taken to be off by (10: printed ten times too small).

    Returns:
        True when ``value / scale`` is within half a unit of the last printed digit (plus 1e-9 relative).
    """
    return abs(value / scale - float(printed)) <= half_ulp(printed) * (1 + 1e-9)


def printed_truncates(value: float, printed: str, scale: float = 1.0) -> bool:
    """Does ``value / scale`` truncate (round toward zero) to the printed digits?

    Args:
        value: the computed value.
        printed: the printed digits.
        scale: the factor the printed number is taken to be off by.

    Returns:
        True when ``value / scale`` has the printed sign (or the print is 0) and exceeds the printed
        magnitude by less than one unit of the last digit.
    """
    x, p = value / scale, float(printed)
    ulp = 2 * half_ulp(printed)
    return (x * p > 0 or p == 0) and 0 <= (abs(x) - abs(p)) < ulp * (1 + 1e-9)


def match_mark(value: float, printed: str, scale: float) -> str:
    """The table mark of a computed value against a printed one.

    Args:
        value: the computed value.
        printed: the printed digits.
        scale: the factor the printed number is taken to be off by (not applied to a printed 0, which
            ``value`` itself is compared with).

    Returns:
        ``✓`` (rounds to the print), ``✓ truncated`` (truncates to it) or ``✗``.
    """
    if float(printed) == 0:
        return "✓" if abs(value) < half_ulp(printed) else "✗"
    if printed_matches(value, printed, scale):
        return "✓"
    if printed_truncates(value, printed, scale):
        return "✓ truncated"
    return "✗"


def case_tables() -> dict[str, dict]:
    """The steady states of every case of Tables III-VI, computed three ways.

    Returns:
        {case name: {"case", "params", "computed" (eq. 15), "as_printed_15" (eq. 15 as printed),
        "rigid" (the rigid-body model's steady state)}}.
    """
    out = {}
    for name, c in CASES.items():
        p = c.params()
        ok = steady_state_15(p, c.u_L, c.u_P)
        as_printed = steady_state_15(p, c.u_L, c.u_P, as_printed=True)
        rigid = steady_state_rigid(p, c.u_L, c.u_P)
        out[name] = {"case": c, "params": p, "computed": ok, "as_printed_15": as_printed, "rigid": rigid}
    return out


def own_balance_residuals(name: str, omega_scale: float) -> dict[str, float]:
    """Residuals of (11a,b) [V] and (14a) [m/s] evaluated on the printed row itself.

    ``omega_scale`` multiplies the printed motor speeds (1: as printed; 10: the
    scale the other entries of the tables imply).

    Args:
        name: the case, a key of :data:`PRINTED`.
        omega_scale: the factor on the printed motor speeds [1].

    Returns:
        ``11a``, ``11b``: the residuals of the voltage balances [V]; ``v_B_from_14a`` [m/s] and
        ``omega_B_from_14b`` [rad/s]: the chassis speeds (14a,b) give for the printed motor speeds
        (values, not residuals).
    """
    c, pr = CASES[name], {k: float(v) for k, v in PRINTED[name].items()}
    p = c.params()
    iL, iP, wL, wP = pr["i_L"], pr["i_P"], omega_scale * pr["omega_L"], omega_scale * pr["omega_P"]
    r11a = c.u_L * p.U_0 - p.K * wL - p.R * iL - p.R_z * (iL + iP)
    r11b = c.u_P * p.U_0 - p.K * wP - p.R * iP - p.R_z * (iL + iP)
    v14 = p.r_G * (p.l_P * wL + p.l_L * wP) / p.track
    w14 = p.r_G * (wP - wL) / p.track
    return {"11a": r11a, "11b": r11b, "v_B_from_14a": v14, "omega_B_from_14b": w14}


def rounding_budget(name: str, omega_scale: float = 10.0) -> float:
    """Largest |residual of (11b)| [V] that the printed digits' rounding alone can cause.

    Args:
        name: the case, a key of :data:`PRINTED`.
        omega_scale: the factor on the printed motor speeds [1] (10: the tables' implied scale).

    Returns:
        The budget [V]: (R + R_z) and R_z times half a digit of i_P and i_L, plus K omega_scale times
        half a digit of omega_P.
    """
    p, pr = CASES[name].params(), PRINTED[name]
    return ((p.R + p.R_z) * half_ulp(pr["i_P"]) + p.R_z * half_ulp(pr["i_L"])
            + p.K * omega_scale * half_ulp(pr["omega_P"]))


class _Scan:
    """``base`` read like a :class:`Params` whose parameter ``name`` is an array of candidate values (n,):
    the derived quantities by Params' own properties, so that :func:`steady_state_matrix` builds the n
    matrices in one go. Never validated and never handed out: the candidate that wins is checked as a
    Params (:func:`single_parameter_search`)."""

    def __init__(self, base: Params, name: str, values: np.ndarray):
        self._base, self._name, self._values = base, name, values

    def __getattr__(self, attr: str):
        if attr == self._name:
            return self._values
        derived = getattr(Params, attr, None)
        return derived.fget(self) if isinstance(derived, property) else getattr(self._base, attr)


def single_parameter_search(name: str = "B", n: int = 1201) -> list[tuple[str, float, float]]:
    """For each parameter, the value in x0.03..x30 that best reproduces a table's printed row.

    The row's printed currents and (x10) motor speeds are the target.
    Each parameter's n candidates are solved as one stack of (15) (the same matrices and the same LAPACK
    solve as :func:`steady_state_15` one by one); among the smallest mismatches the smallest value wins, and
    a value the parameter does not allow (``Params.replace`` refuses it) is passed over for the next.

    Args:
        name: the case, a key of :data:`PRINTED`.
        n: the number of candidate values per parameter, log-spaced over x0.03..x30 of the case's value.

    Returns:
        (parameter, best value, worst relative mismatch) sorted best first; the parameters that do
        not enter (15) are left out.
    """
    c = CASES[name]
    base = c.params()
    target = {"i_L": float(PRINTED[name]["i_L"]), "i_P": float(PRINTED[name]["i_P"]),
              "omega_L": 10 * float(PRINTED[name]["omega_L"]), "omega_P": 10 * float(PRINTED[name]["omega_P"])}
    cols = [DAE_STATES.index(k) for k in target]
    t = np.array(list(target.values()))
    rows = []
    for pname in names():
        if pname in ("g", "mu", "l_T", "l_K", "T_s"):     # do not enter (15)
            continue
        v0 = getattr(base, pname)
        values = v0 * np.logspace(-1.5, 1.5, n)
        q = _Scan(base, pname, values)
        rhs = np.zeros((n, 8, 1))
        rhs[:, 0, 0], rhs[:, 1, 0] = c.u_L * q.U_0, c.u_P * q.U_0
        A = steady_state_matrix(q)
        try:
            x = np.linalg.solve(A, rhs)[:, cols, 0]
        except np.linalg.LinAlgError:       # one singular candidate stops the stack: solve them one by one
            x = np.full((n, len(cols)), np.nan)
            for k in range(n):
                try:
                    x[k] = np.linalg.solve(A[k], rhs[k])[cols, 0]
                except np.linalg.LinAlgError:
                    pass
        e = np.max(np.abs(x - t) / np.abs(t), axis=1)
        best = (math.inf, v0)
        # by mismatch, then value; a singular candidate (NaN) is never a best
        for k in (k for k in np.lexsort((values, e)) if not np.isnan(e[k])):
            try:
                base.replace(**{pname: float(values[k])})
            except ParameterError:
                continue
            best = (float(e[k]), float(values[k]))
            break
        rows.append((pname, best[1], best[0]))
    return sorted(rows, key=lambda r: r[2])


def claims() -> dict[str, object]:
    """The text's claims, computed.

    Returns:
        ``eigenvalues`` (the real parts of the reduced model's eigenvalues at fig9's parameters, sorted
    [1/s]), ``fig9_omega_L_range`` [rad/s],
        ``fig9_omega_L_sign_change_t`` [s] (None without a sign change), ``wheel_trace_gap_B_position`` [m]
        (B in the middle of the axle against B at the left wheel), ``wheel_travel_fig9`` [m] and
        ``cog_steady``: (l_T [m], paper steady state, rigid steady state) of case B for l_T = 0, 0.02, 0.04.
    """
    out: dict[str, object] = {}
    p = get_scenario("fig9").params()
    ev = np.sort(np.linalg.eigvals(reduced_state_space(p).A).real)
    out["eigenvalues"] = ev
    f9 = simulate(p, 0.0, 1.0, 20.0)
    out["fig9_omega_L_range"] = (float(f9["omega_L"].min()), float(f9["omega_L"].max()))
    k = int(np.argmax(np.diff(np.sign(f9["omega_L"][1:])) != 0)) + 1
    out["fig9_omega_L_sign_change_t"] = float(f9.t[k + 1]) if np.any(np.diff(np.sign(f9["omega_L"][1:])) != 0) else None
    # Wheel traces with B in the middle vs B at the left wheel (same inputs, same wheels).
    mid = simulate(PAPER.replace(l_L=0.05, l_P=0.05), 0.0, 1.0, 20.0)
    left = simulate(PAPER.replace(l_L=0.0, l_P=0.1), 0.0, 1.0, 20.0, xy0=(-0.05, 0.0))
    out["wheel_trace_gap_B_position"] = max(
        float(np.max(np.hypot(mid[f"x_{w}"] - left[f"x_{w}"], mid[f"y_{w}"] - left[f"y_{w}"]))) for w in "LP")
    out["wheel_travel_fig9"] = float(np.sum(np.hypot(np.diff(mid["x_P"]), np.diff(mid["y_P"]))))
    # CoG position in steady state: paper model vs rigid-body model, case B, l_T 0 .. 0.04.
    out["cog_steady"] = []
    for lT in (0.0, 0.02, 0.04):
        q = CASES["B"].params(PAPER.replace(l_T=lT))
        out["cog_steady"].append((lT, steady_state_15(q, 0, 1), steady_state_rigid(q, 0, 1)))
    return out


def scenario_final_states(known: dict | None = None) -> list[tuple[str, str, float, dict[str, float]]]:
    """(scenario, model, t_end, final sample) of every dynamic scenario on both analytic models.

    Args:
        known: ``{(scenario, model): Trajectory}`` already simulated (the main job's references); one is used
            where its ``meta`` says it is this very run (the scenario, model, dt 1 ms, the scenario's t_end, its
            parameters) and it has every sample, the rest are simulated here. None: all are simulated.

    Returns:
        One (scenario, model, t_end [s], {column: last value}) per scenario and model (``paper``, ``rigid``).
    """
    out = []
    for name, sc in SCENARIOS.items():
        p = sc.params()
        for model in ("paper", "rigid"):
            tr = (known or {}).get((name, model))
            m = {} if tr is None else tr.meta
            if not (m.get("scenario") == name and m.get("model") == model and m.get("dt") == 1e-3 and m.get("t_end") == sc.t_end
                    and m.get("params") == p.as_dict() and len(tr.t) == int(round(sc.t_end / 1e-3)) + 1):
                tr = simulate(p, sc.u_L, sc.u_P, sc.t_end, model=model, alpha0=sc.alpha0)
            out.append((name, model, sc.t_end, {k: float(tr[k][-1]) for k in tr.columns}))
    return out

