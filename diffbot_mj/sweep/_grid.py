"""A sweep's grid and what it computes: the grid parsed from ``--grid name=v1,v2,...``, and :class:`SweepSpec`,
checked before anything runs.

Every error here is a :class:`~diffbot_mj.errors.UsageError` worded for the command line (the option, its
value and the allowed range): a sweep is refused before its first point runs. Besides the parameters of
:class:`analytic.Params`, ``u_L`` and ``u_P`` are grid names: the scenario's input replaced by that constant
duty (-1 .. 1). Points are the grid's product, the last name fastest (:meth:`SweepSpec.point`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import analytic
from analytic import Params
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_PHYSICS, INTEGRATORS, PHYSICS
from analytic.overrides import parse_value
from analytic.params import ParameterError, names as param_names
from analytic.scenarios import CLOSED_LOOP_SCENARIOS
from analytic.inputs import Constant
from analytic.limits import base_params
from analytic.control import check_sample_period

from ..errors import UsageError

__all__ = ["INPUT_NAMES", "INPUT_RANGE", "FORMAT", "parse_grid", "SweepSpec", "make_spec"]

#: constant inputs as grid names: the scenario's input replaced by this duty (the motor gets u U_0 volts)
INPUT_NAMES = ("u_L", "u_P")
INPUT_RANGE = (-1.0, 1.0)
#: the identity's format (SweepSpec.identity): a resumed sweep of another format is a different sweep
FORMAT = 2
_CROSS_FIELDS = ("l_L", "l_P", "J", "J_T", "m", "l_T")      # the fields of Params' cross-field checks


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """The ``--grid`` options as a grid: ``["R_z=0,0.1", "l_T=0,0.02"]`` -> ``{"R_z": [0, 0.1], "l_T": [0, 0.02]}``.

    Args:
        items: ``name=v1,v2,...`` strings, each name a parameter or constant input, given once.

    Returns:
        ``{name: [values]}`` in the order given (values parsed as the parameter's, SI units).

    Raises:
        UsageError: (exit 2) a malformed item, an unknown or repeated name, a value out of range, no item.
    """
    grid: dict[str, list[float]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not values.strip() or not name:
            raise UsageError(f"--grid {item!r}: expected name=v1,v2,... e.g. --grid R_z=0,0.1,0.2")
        if name not in param_names() and name not in INPUT_NAMES:
            raise UsageError(f"--grid {item!r}: unknown parameter name {name!r}; known: {', '.join(param_names())} "
                             f"and the constant inputs {', '.join(INPUT_NAMES)}")
        if name in grid:
            raise UsageError(f"--grid {name} is given twice; give each parameter once, with all its values")
        try:
            grid[name] = [parse_value(name, v.strip()) for v in values.split(",")]
        except ParameterError as e:
            raise UsageError(f"--grid {item!r}: {e}") from None
        if name in INPUT_NAMES:
            _check_inputs(name, grid[name])
    if not grid:
        raise UsageError("a sweep needs at least one --grid name=v1,v2,...")
    return grid


def _check_inputs(name: str, values) -> None:
    lo, hi = INPUT_RANGE
    for v in values:
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
            raise UsageError(f"--grid {name}={v!r}: a constant input is a duty, allowed {lo:g} .. {hi:g} "
                             "(the motor gets u U_0 volts)")


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes (not how): the identity a resumed sweep must match.

    Attributes:
        scenario: a scenario name of :data:`analytic.SCENARIOS` (or a closed-loop one).
        grid: ``((name, (v1, v2, ...)), ...)``; points are their product, last name fastest.
        params: the base parameters (the scenario's l_L, l_P and then the grid replace fields).
        dt: MuJoCo timestep and output step [s].
        n_steps: rollout length; t_end = n_steps * dt [s].
        integrator: ``rk4`` | ``implicitfast`` | ``euler``.
        physics: the MuJoCo world, ``paper`` | ``real`` (and the predictor's).
        converge: time MuJoCo's first event (first crossing) at dt, dt/2, ... until it moves less than
            max(5 ms, 2 %) (:func:`diffbot_mj.experiment.converged_first_event`) at every ok point with an
            event on either side (``converged`` column; empty inside the no-slip regime); on ``real``
            with Drake the three-way verdict (``verdict``), whose MuJoCo study is the same.
        simulators: ``("mujoco",)`` or ``("mujoco", "drake")`` (see :func:`make_spec`).

    Raises:
        UsageError: (exit 2) an unknown scenario, integrator or physics, an empty grid, fewer than one step,
            other simulators, or ``converge`` with an integrator other than rk4.
    """

    scenario: str
    grid: tuple[tuple[str, tuple[float, ...]], ...]
    params: Params
    dt: float
    n_steps: int
    integrator: str = DEFAULT_INTEGRATOR
    physics: str = DEFAULT_PHYSICS
    converge: bool = False
    simulators: tuple[str, ...] = ("mujoco",)

    def __post_init__(self):
        if self.scenario not in _scenario_names():
            raise UsageError(f"--scenario {self.scenario!r}: unknown; known: {', '.join(_scenario_names())}")
        if self.integrator not in INTEGRATORS:
            raise UsageError(f"--integrator {self.integrator!r}: unknown; known: {', '.join(INTEGRATORS)}")
        if not self.grid or any(not vals for _, vals in self.grid):
            raise UsageError("a sweep needs at least one --grid name=v1,v2,... with at least one value")
        if not (isinstance(self.n_steps, int) and self.n_steps >= 1):
            raise UsageError(f"n_steps = {self.n_steps!r}: a sweep needs at least one step")
        if self.physics not in PHYSICS:
            raise UsageError(f"--physics {self.physics!r}: unknown; known: {', '.join(PHYSICS)}")
        if tuple(self.simulators) not in (("mujoco",), ("mujoco", "drake")):
            raise UsageError(f"--simulators {','.join(self.simulators)}: allowed: mujoco or mujoco,drake")
        if self.converge and self.integrator != "rk4":
            raise UsageError(f"--converge with --integrator {self.integrator}: the convergence verdicts rerun "
                             "the rk4 robot only; drop one of the two")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.grid)

    @property
    def closed_loop(self) -> bool:
        """A closed-loop scenario: the controller designed on (16)-(18) drives every point."""
        return self.scenario in CLOSED_LOOP_SCENARIOS

    @property
    def t_end(self) -> float:
        return self.n_steps * self.dt

    @property
    def n_points(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    def point(self, index: int) -> tuple[float, ...]:
        """The grid values of point ``index`` (itertools.product order)."""
        out = []
        for _, vals in reversed(self.grid):
            index, k = divmod(index, len(vals))
            out.append(vals[k])
        return tuple(reversed(out))

    def point_params(self, index: int) -> Params:
        sc = _get_scenario(self.scenario)
        return sc.params(self.params).replace(**{k: v for k, v in zip(self.names, self.point(index))
                                                 if k not in INPUT_NAMES})

    def point_scenario(self, index: int) -> "analytic.scenarios.Scenario":
        """The scenario of point ``index``: its geometry the point's (a gridded l_L, l_P stays), its
        inputs constants where ``u_L`` / ``u_P`` are grid names, its length :attr:`t_end`."""
        import dataclasses

        sc = _get_scenario(self.scenario)
        p = self.point_params(index)
        if self.closed_loop:
            return dataclasses.replace(sc, l_L=p.l_L, l_P=p.l_P, t_end=self.t_end)
        inputs = {k: Constant(float(v)) for k, v in zip(self.names, self.point(index)) if k in INPUT_NAMES}
        return dataclasses.replace(sc, l_L=p.l_L, l_P=p.l_P, t_end=self.t_end, **inputs)

    def identity(self) -> dict:
        """JSON-able description; equal identities compute bit-identical rows."""
        import mujoco

        return {"format": FORMAT, "scenario": self.scenario, "grid": {n: list(v) for n, v in self.grid},
                "params": self.params.as_dict(), "dt": self.dt, "n_steps": self.n_steps, "t_end": self.t_end,
                "integrator": self.integrator, "physics": self.physics, "converge": self.converge,
                "mujoco": mujoco.__version__,
                # only when Drake runs: a MuJoCo-only sweep keeps the identity (and resumes) it had
                **({"simulators": list(self.simulators)} if self.simulators != ("mujoco",) else {})}


def make_spec(scenario: str, grid: dict[str, list[float]], params: Params | None = None, dt: float = DEFAULT_DT,
              t_end: float | None = None, integrator: str = DEFAULT_INTEGRATOR, physics: str = DEFAULT_PHYSICS,
              converge: bool = False, simulators: tuple[str, ...] = ("mujoco",)) -> SweepSpec:
    """A checked :class:`SweepSpec` (every error a :class:`UsageError` naming option, value and range).

    Args:
        scenario: a scenario name of :data:`analytic.SCENARIOS` or a closed-loop one.
        grid: ``{name: [v1, v2, ...]}`` (:func:`parse_grid`), parameter names or constant inputs (SI units).
        params: base parameters (default: the physics variant's, :func:`analytic.limits.base_params`).
        dt: MuJoCo timestep and output step [s].
        t_end: rollout length [s], a whole multiple of ``dt``; default the scenario's.
        integrator: ``rk4`` | ``implicitfast`` | ``euler``.
        physics: ``paper`` | ``real``.
        converge: add the convergence verdict of every ok point with an event (4 more runs each).
        simulators: ``("mujoco",)`` or ``("mujoco", "drake")``: also Drake's first event at every ok point
            (:data:`DRAKE_COLUMNS`; needs the optional extra diffbot-mj[drake]).

    Returns:
        The spec.

    Raises:
        UsageError: (exit 2) any option out of its range, named with its value.
    """
    if physics not in PHYSICS:
        raise UsageError(f"--physics {physics!r}: unknown; known: {', '.join(PHYSICS)}")
    params = base_params(physics) if params is None else params
    if scenario not in _scenario_names():
        raise UsageError(f"--scenario {scenario!r}: unknown; known: {', '.join(_scenario_names())}")
    sc = _get_scenario(scenario)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise UsageError(f"--dt {dt!r}: the timestep must be a finite number > 0 s (e.g. 0.001)")
    dt = float(dt)
    T = sc.t_end if t_end is None else t_end
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not math.isfinite(T) or T <= 0:
        raise UsageError(f"--t-end {T!r}: must be a finite number > 0 s (a whole multiple of --dt {dt:g} s)")
    T = float(T)
    ratio = T / dt
    n = round(ratio)
    # a t_end typed in decimal is a multiple of dt to within a few ulps of the ratio
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        lo, hi = math.floor(ratio), math.ceil(ratio)
        valid = sorted({k * dt for k in (lo, hi) if k >= 1} or {dt})
        raise UsageError(f"--t-end {T:g} s is not a whole multiple of --dt {dt:g} s ({ratio:.6g} steps); "
                         f"the nearest valid values are " + " and ".join(f"{v:.10g} s" for v in valid))
    if integrator not in INTEGRATORS:
        raise UsageError(f"--integrator {integrator!r}: unknown; known: {', '.join(INTEGRATORS)}")
    base = sc.params(params)
    closed = scenario in CLOSED_LOOP_SCENARIOS
    for name, vals in grid.items():
        if name in INPUT_NAMES and closed:
            raise UsageError(f"--grid {name}: scenario {scenario} is closed loop, its controller sets the inputs; "
                             "grid a parameter instead (e.g. T_s, mu, U_0)")
        if name in INPUT_NAMES:
            _check_inputs(name, vals)
            continue
        if name not in param_names():
            raise UsageError(f"--grid {name}: unknown parameter name {name!r}; known: {', '.join(param_names())} "
                             f"and the constant inputs {', '.join(INPUT_NAMES)}")
        for v in vals:
            try:
                base.replace(**{name: v})
            except ParameterError as e:
                raise UsageError(f"--grid {name}={v!r}: {e}") from None
            if closed and name == "T_s":
                _check_closed_loop_timing(float(v), dt, T, f"--grid T_s={v!r}")
    if closed and "T_s" not in grid:
        _check_closed_loop_timing(base.T_s, dt, T, f"parameter T_s = {base.T_s!r} s")
    spec = SweepSpec(scenario, tuple((k, tuple(float(v) for v in vals)) for k, vals in grid.items()), params, dt,
                     int(n), integrator, physics, bool(converge), tuple(simulators))
    # combinations: Params checks l_L + l_P > 0 and J > 0 or J_T + m l_T^2 > 0 across fields; every
    # combination of the grid's values of those fields is checked before anything runs (the other
    # axes were checked one by one above; a point that still fails becomes an "error" row)
    cross = [k for k in spec.names if k in _CROSS_FIELDS]
    axes = dict(spec.grid)
    for combo in itertools.product(*(axes[k] for k in cross)):
        try:
            base.replace(**dict(zip(cross, combo)))
        except ParameterError as e:
            pt = ", ".join(f"{k}={v:g}" for k, v in zip(cross, combo))
            raise UsageError(f"--grid points with {pt}: {e}") from None
    if physics == "real":
        _check_law_range(spec, base)
    return spec


#: the fields the contact law's static sag depends on (contact_law.static_loads, predicted_sag)
_SAG_FIELDS = ("k_wheel", "k_caster", "m", "g", "l_T", "l_K", "l_L", "l_P", "r")


def _check_law_range(spec: SweepSpec, base: Params) -> None:
    """Refuse (exit 2) grid points whose contacts sink out of the contact law's range: such a robot rests on
    its chassis, and its row would be a finding about a robot that has no wheels."""
    from ..contact_law import law_range_violations

    axes = [(k, vals) for k, vals in spec.grid if k in _SAG_FIELDS]
    for combo in itertools.product(*(vals for _, vals in axes)):
        point = dict(zip((k for k, _ in axes), combo))
        outside = law_range_violations(base.replace(**point))
        if outside:
            pt = ", ".join(f"{k}={v:g}" for k, v in point.items()) or "every point"
            raise UsageError(f"--grid points with {pt} (--physics real): " + "; ".join(outside))


def _scenario_names() -> list[str]:
    return sorted(analytic.SCENARIOS) + sorted(CLOSED_LOOP_SCENARIOS)


def _get_scenario(name: str):
    return CLOSED_LOOP_SCENARIOS[name] if name in CLOSED_LOOP_SCENARIOS else analytic.get_scenario(name)


def _check_closed_loop_timing(T_s: float, dt: float, t_end: float, what: str) -> None:
    """A closed-loop sweep's sample period: a whole multiple of --dt, and the run a whole number of samples."""
    try:
        check_sample_period(T_s, dt)
    except ValueError as e:
        raise UsageError(f"{what}: {e}") from None
    n = round(t_end / T_s)
    if n < 1 or abs(n * T_s - t_end) > 1e-9 * t_end:
        raise UsageError(f"{what}: the run's {t_end:g} s is not a whole number of controller samples T_s = "
                         f"{T_s:g} s (allowed: --t-end a multiple of T_s)")
