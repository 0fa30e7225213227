"""The paper's analytic model of a differentially steered robot (numpy/scipy only).

Public API; the modules starting with ``_`` are private.
"""

from . import geometry, inputs
from .linear import (DAE_STATES, REDUCED_STATES, IndexReducedDAE, StateSpace, descriptor, index_reduced,
                      kinematic_rows, reduced_coefficients, reduced_rhs_17, reduced_state_space,
                      steady_state_15, steady_state_matrix)
from .rigid import RigidModel, mass_matrix, steady_state_rigid
from .solvers import EXTRA_COLUMNS, MODELS, ModelError, SolverError, simulate, steady_state
from .inputs import Constant, Function, PulseTrain, Samples
from .params import PAPER, ParameterError, Params
from .scenarios import CASES, SCENARIOS, Case, Scenario, get_case, get_scenario
from .trajectory import COLUMNS, Trajectory


def simulate_scenario(scenario: Scenario | str, params: Params = PAPER, model: str = "paper",
                      dt: float = 1e-3, method: str = "auto") -> Trajectory:
    """Run one of the paper's scenarios with its geometry applied to ``params``.

    Args:
        scenario: a :class:`Scenario` or its name (``fig8`` | ``fig9`` | ``fig10`` | ``prbs``).
        params: the base parameters (the scenario's geometry applied on top).
        model: ``paper`` | ``paper-dae`` | ``rigid`` (:func:`simulate`).
        dt: output step [s] (:func:`simulate`).
        method: ``zoh`` | ``ode`` | ``auto`` (:func:`simulate`).

    Returns:
        The :class:`Trajectory` of :func:`simulate`, with ``meta["scenario"]`` its name.

    Raises:
        KeyError: an unknown scenario name.
        ModelError: as :func:`simulate`.
    """
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    p = sc.params(params)
    tr = simulate(p, sc.u_L, sc.u_P, sc.t_end, dt=dt, model=model, alpha0=sc.alpha0, method=method)
    tr.meta["scenario"] = sc.name
    return tr


__all__ = [n for n in dir() if not n.startswith("_")]


