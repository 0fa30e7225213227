"""Parameters checked to be computable before a run: a short probe of the model that will run, and, when
it fails, the parameter that causes it, its value and the range around it that computes.

``analytic.Params`` states each parameter's physical range (``m > 0 kg``). Inside it, values far from the
robot's (``m = 1e300``, ``r = 1e-30``, ``k_v = 1e300``) leave the range of numbers a model computes with in
double precision: MuJoCo's mass matrix becomes singular to rounding (``mjWARN_INERTIA``), a body's inertia
falls below ``mjMINVAL``, the paper model's exact zero-order hold overflows, the rigid model's ODE becomes
too stiff to integrate. Those are bad input (exit 2), not a run whose check failed. Which values compute
depends on the other parameters and on dt, so the limit is not a number written into ``Params``: the probe
that refuses a value also finds, by bisection of its logarithm between the preset's value (which computes)
and the given one, the range that computes with the other parameters as given.

A probe is cheap (the analytic models over a few steps; the MuJoCo robot compiled, settled and stepped a few
times, about 0.1 s); the bisection runs only on the way to an error (13 probes).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import fields as _fields
from typing import Callable

import numpy as np

from analytic.params import ParameterError, Params, describe_range
from analytic import solvers
from analytic.linear import steady_state_15
from analytic.inputs import Constant
from analytic.scenarios import Scenario

from .errors import UsageError

__all__ = ["PROBE_STEPS", "probe_analytic", "probe_mujoco", "culprits", "computable_limit", "check_computable"]

#: steps of a probe run after settling: the motors' current rises in L / R = 25 ms, 25 steps of the default dt
PROBE_STEPS = 25
#: bisection steps of the log of a refused value: a factor 10^(600 / 2^12) = 1.4 over the doubles' whole range
_BISECT = 12

Probe = Callable[[Params], "str | None"]


def probe_analytic(models: tuple[str, ...], dt: float, inputs=None) -> Probe:
    """A probe of the analytic ``models`` (paper, paper-dae, rigid).

    It runs :data:`PROBE_STEPS` steps of ``dt`` with the run's ``inputs`` (u_L, u_P; default: full duty on
    the left motor, half on the right) and answers the reason it cannot compute, or None. (The paper model's
    exact zero-order hold at U_0 = 1e100 is finite while both inputs are on and NaN where one is 0: the run's
    own inputs are probed.)

    Args:
        models: the analytic models the run uses.
        dt: the run's step [s].
        inputs: (u_L, u_P) the run's duty inputs; None: (1.0, 0.5).

    Returns:
        The probe: a callable of the parameters returning the reason as text, or None when they compute.
    """
    u_L, u_P = inputs or (1.0, 0.5)

    def probe(p: Params) -> str | None:
        try:
            ss = steady_state_15(p, 1.0, 0.5)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as e:
            return f"the paper model's steady state cannot be computed ({e})"
        bad = [k for k, v in ss.items() if not math.isfinite(v)]
        if bad:
            return f"the paper model's steady state at full duty is not finite ({', '.join(bad)})"
        for model in models:
            try:
                with np.errstate(all="ignore"):
                    tr = solvers.simulate(p, u_L, u_P, PROBE_STEPS * dt, dt=dt, model=model)
            except Exception as e:  # noqa: BLE001 - any failure of the solver is the probe's answer
                return f"the {model} model cannot be computed ({type(e).__name__}: {e})"
            sig = [c for c in ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "x_B", "y_B")
                   if not np.all(np.isfinite(tr[c]))]
            if sig:
                return f"the {model} model's {', '.join(sig)} {'is' if len(sig) == 1 else 'are'} not finite " \
                       f"within {PROBE_STEPS} steps of dt = {dt:g} s"
        return None

    return probe


def probe_mujoco(dt: float, integrator: str, motor: str, physics: str, inputs=None) -> Probe:
    """A probe of the MuJoCo robot: compiled, settled on its contacts and stepped :data:`PROBE_STEPS` times.

    It runs with the run's ``inputs`` (u_L, u_P; default: full duty on the left motor, half on the right) and
    answers the reason it cannot compute (the compiler's refusal, a MuJoCo warning, a non-finite or diverged
    state, settled contacts that do not carry the robot's weight), or None.

    Args:
        dt: the run's timestep [s].
        integrator: MuJoCo's integrator.
        motor: the motor model.
        physics: ``paper`` or ``real``.
        inputs: (u_L, u_P) the run's inputs; None: ``Constant(1.0)``, ``Constant(0.5)``.

    Returns:
        The probe: a callable of the parameters returning the reason as text, or None when they compute.
    """

    def probe(p: Params) -> str | None:
        import mujoco

        from .events import contact_trust
        from .simulation import simulate_scenario

        u_L, u_P = inputs or (Constant(1.0), Constant(0.5))
        sc = Scenario("preflight", u_L, u_P, PROBE_STEPS * dt, l_L=p.l_L, l_P=p.l_P)
        old = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda msg: None)    # the counters judge; the probe's text is not the run's
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                tr = simulate_scenario(sc, p, dt=dt, integrator=integrator, motor=motor,
                                       model_kwargs={"physics": physics})
        except (ValueError, ArithmeticError, mujoco.FatalError) as e:
            return "the MuJoCo robot cannot be built (" + " ".join(
                str(e).replace("Error: engine error: ", "").replace("Error: ", "").split()) + ")"
        finally:
            mujoco.set_mju_user_warning(old)
        meta = tr.meta
        warned = {**{f"{k} (settling)": v for k, v in meta["settle_warnings"].items()}, **meta["warnings"]}
        if warned:
            return "MuJoCo warns " + ", ".join(f"{k} x{v}" for k, v in warned.items())
        if meta["diverged_at"] is not None:
            return f"the MuJoCo run diverges at t = {meta['diverged_at']:g} s ({meta['diverged_why']})"
        ok, why = contact_trust(tr, p)
        if not ok:
            return f"the MuJoCo robot's {why}"
        return None

    return probe


def _revert(p: Params, base: Params, name: str) -> Params | None:
    try:
        return p.replace(**{name: getattr(base, name)})
    except ParameterError:
        return None


def culprits(p: Params, base: Params, explicit, probe: Probe) -> list[str]:
    """The parameters the user set whose value from ``base``, put back, makes ``probe`` pass.

    Args:
        p: the parameters that fail the probe.
        base: the preset they started from (which computes).
        explicit: the names of the parameters the user set.
        probe: the probe that refused ``p``.

    Returns:
        The names, in the order of ``explicit``.
    """
    out = []
    for name in explicit:
        if getattr(p, name) == getattr(base, name):
            continue
        q = _revert(p, base, name)
        if q is not None and probe(q) is None:
            out.append(name)
    return out


def computable_limit(p: Params, base: Params, name: str, probe: Probe) -> float | None:
    """The value of ``name`` nearest to its value in ``p`` that ``probe`` passes.

    It is approached from ``base``'s along the log of the magnitude (the other parameters as in ``p``),
    by bisection.

    Args:
        p: the parameters that fail the probe.
        base: the preset (its value of ``name`` is the start; 1e-6 with the sign of ``p``'s when it is 0).
        name: the parameter.
        probe: the probe that refused ``p``.

    Returns:
        The limit [the parameter's unit], or None when no such path computes (or the value is 0 or the start).
    """
    v = getattr(p, name)
    b = getattr(base, name)
    anchor = math.copysign(abs(b), v) if b != 0 else math.copysign(1e-6, v)
    if v == 0 or anchor == v:
        return None

    def at(x: float) -> str | None:
        try:
            return probe(p.replace(**{name: x}))
        except ParameterError as e:
            return str(e)

    if at(anchor) is not None:
        return None
    la, lv = math.log(abs(anchor)), math.log(abs(v))
    ok, bad = 0.0, 1.0                                   # fractions of the way from the anchor to v
    for _ in range(_BISECT):
        mid = 0.5 * (ok + bad)
        if at(math.copysign(math.exp(la + mid * (lv - la)), v)) is None:
            ok = mid
        else:
            bad = mid
    return math.copysign(math.exp(la + ok * (lv - la)), v)


def _interval(name: str, v: float, limit: float, unit: str) -> str:
    u = "" if unit == "1" else f" {unit}"
    if abs(v) > abs(limit):
        return f"{name} <= {limit:.2g}{u}" if v > 0 else f"{name} >= {limit:.2g}{u}"
    return f"{name} >= {limit:.2g}{u}" if v > 0 else f"{name} <= {limit:.2g}{u}"


def check_computable(p: Params, base: Params, explicit, probe: Probe, what: str) -> None:
    """Refuse parameters ``probe`` cannot compute with (exit 2), naming the parameter the user set that causes it.

    The message gives its value, its computable range with the other parameters as given, and its physical
    range.

    A probe failure no parameter the user set explains (the defaults fail it, or dt does) is left to the run,
    whose checks name it.

    Args:
        p: the run's parameters.
        base: the preset the user's values replace (the physics variant's).
        explicit: the names the user set (``--params``, ``--set``).
        probe: :func:`probe_analytic` or :func:`probe_mujoco`.
        what: the run, e.g. ``"simulate fig9 --model mujoco at dt = 0.001 s"``.

    Raises:
        UsageError: naming the parameter(s).
    """
    changed = [n for n in explicit if getattr(p, n) != getattr(base, n)]
    if not changed:
        return
    why = probe(p)
    if why is None:
        return
    names = culprits(p, base, changed, probe)
    if not names:
        if probe(base) is not None:
            return                                      # the preset fails too: not the user's values
        shown = ", ".join(f"{n} = {getattr(p, n):g}" for n in changed)
        raise UsageError(f"{what}: with {shown} {why}; these values leave the range of numbers the model computes "
                         "with, and putting back the preset's value of any one of them does not help: bring them "
                         "nearer to the values 'diffbot params' lists")
    fields = {f.name: f for f in _fields(Params)}
    parts = []
    for n in names:
        v, f = getattr(p, n), fields[n]
        lim = computable_limit(p, base, n, probe)
        unit = f.metadata["unit"]
        rng = ("" if lim is None else f"computable here: about {_interval(n, v, lim, unit)}, found by this probe with the "
               "other parameters as given; ")
        parts.append(f"{n} = {v:g}{'' if unit == '1' else ' ' + unit} ({rng}physically allowed {describe_range(f)}, "
                     f"the preset's {getattr(base, n):g})")
    raise UsageError(f"{what}: {'; '.join(parts)}: {why}; the value leaves the range of numbers the model computes "
                     "with in double precision")
