"""The paper's experiments: the steady-state cases of Tables III-VI and the
dynamic scenarios of Figs. 8-11.

Geometry of the dynamic scenarios: l_L = l_P = 0.05 m (the paper: "the point B
is in the middle between both motors"), robot at rest, axle midpoint at the
origin, heading +y (alpha = pi/2), as the paper plots them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .inputs import Constant, Input, PulseTrain, prbs
from .params import PAPER, ParameterError, Params
from .references import Lemniscate, Square, VelocityStep


__all__ = ["Case", "check_overrides", "CASES", "Scenario", "SCENARIOS", "IDENTIFICATION_SCENARIOS", "PRBS_DESIGN", "get_case", "get_scenario", "ClosedLoopScenario",
           "CLOSED_LOOP_SCENARIOS", "get_closed_loop"]


@dataclass(frozen=True)
class Case:
    """A steady-state case: constant inputs and the position of B on the axle.

    Attributes:
        name: ``A`` | ``B`` | ``C`` | ``D`` (:data:`CASES`).
        u_L, u_P: the constant inputs (duty, motor gets u * U_0 volts).
        l_L, l_P: the position of B on the axle [m] for this case.
        table: which table of the paper it reproduces (``Table III`` .. ``Table VI``).
    """

    name: str
    u_L: float
    u_P: float
    l_L: float
    l_P: float
    table: str

    def params(self, base: Params = PAPER) -> Params:
        return base.replace(l_L=self.l_L, l_P=self.l_P)

    def fixed(self) -> dict[str, float]:
        """The parameters this case fixes (its geometry) [m]."""
        return {"l_L": self.l_L, "l_P": self.l_P}


def check_overrides(what: str, fixed: dict[str, float], explicit: dict[str, float]) -> None:
    """Refuse a user value of a parameter that ``what`` (a case or scenario) fixes to another value.

    Args:
        what: the case or scenario, as named in the message.
        fixed: {name: value} the experiment fixes (its geometry).
        explicit: {name: value} the user set.

    Raises:
        ParameterError: naming the parameter, the user's value and the one the experiment uses.
    """
    for name, value in explicit.items():
        if name in fixed and value != fixed[name]:
            raise ParameterError(
                f"parameter {name} = {value!r} conflicts with {what}, which fixes {name} = {fixed[name]!r} "
                f"(its geometry); drop the override, or set {name} = {fixed[name]!r}")


CASES: dict[str, Case] = {
    "A": Case("A", 1.0, 1.0, 0.05, 0.05, "Table III"),
    "B": Case("B", 0.0, 1.0, 0.05, 0.05, "Table IV"),
    "C": Case("C", 1.0, 0.0, 0.0, 0.1, "Table V"),
    "D": Case("D", 0.0, 1.0, 0.0, 0.1, "Table VI"),
}


@dataclass(frozen=True)
class Scenario:
    """A dynamic experiment of the paper.

    Attributes:
        name: ``fig8`` | ``fig9`` | ``fig10`` (the paper's) | ``prbs`` (for identification).
        u_L, u_P: the inputs (duty, motor gets u * U_0 volts).
        t_end: duration [s].
        l_L, l_P: the position of B on the axle [m] for this experiment.
        alpha0: initial heading [rad] (pi/2: along +y).
        figure: which figure of the paper it redraws.
    """

    name: str
    u_L: Input
    u_P: Input
    t_end: float
    l_L: float = 0.05
    l_P: float = 0.05
    alpha0: float = math.pi / 2
    figure: str = ""

    def params(self, base: Params = PAPER) -> Params:
        return base.replace(l_L=self.l_L, l_P=self.l_P)

    def fixed(self) -> dict[str, float]:
        """The parameters this scenario fixes (its geometry) [m]."""
        return {"l_L": self.l_L, "l_P": self.l_P}


SCENARIOS: dict[str, Scenario] = {
    "fig8": Scenario("fig8", Constant(1.0), Constant(1.0), 20.0, figure="Fig. 8 (Table III inputs)"),
    "fig9": Scenario("fig9", Constant(0.0), Constant(1.0), 20.0, figure="Fig. 9 (Table IV inputs)"),
    "fig10": Scenario("fig10", PulseTrain(0.3, 20.0), PulseTrain(0.4, 40.0), 80.0, figure="Figs. 10 and 11"),
}


#: The prbs scenario's design (register order, bit time [s], duty levels, the two motors' register seeds), chosen
#: by the Fisher information of the candidates in :mod:`analytic.design` (docs/identification.md has the numbers).
PRBS_DESIGN: dict = {"order": 5, "bit_time": 4.0, "low": -1.0, "high": 1.0, "seeds": (1, 16)}

#: Experiments for identification, not from the paper: run with ``diffbot simulate --scenario NAME``, fitted with
#: ``diffbot identify``. Kept apart from :data:`SCENARIOS` (the paper's, which the main job runs).
IDENTIFICATION_SCENARIOS: dict[str, Scenario] = {
    "prbs": Scenario(
        "prbs",
        prbs(PRBS_DESIGN["order"], PRBS_DESIGN["bit_time"], PRBS_DESIGN["low"], PRBS_DESIGN["high"],
             PRBS_DESIGN["seeds"][0]),
        prbs(PRBS_DESIGN["order"], PRBS_DESIGN["bit_time"], PRBS_DESIGN["low"], PRBS_DESIGN["high"],
             PRBS_DESIGN["seeds"][1]),
        (2 ** PRBS_DESIGN["order"] - 1) * PRBS_DESIGN["bit_time"],
        figure=f"identification input: two pseudo-random binary sequences (order {PRBS_DESIGN['order']}, "
               f"bits of {PRBS_DESIGN['bit_time']:g} s, duty {PRBS_DESIGN['low']:g} / {PRBS_DESIGN['high']:g}, "
               "one per motor, shifted)"),
}


def get_case(name: str) -> Case:
    """A steady-state case of the paper (:data:`CASES`).

    Args:
        name: ``A`` | ``B`` | ``C`` | ``D``.

    Returns:
        The :class:`Case`.

    Raises:
        KeyError: an unknown name (the message lists the known ones).
    """
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"unknown case {name!r}; known: {', '.join(CASES)}") from None


def get_scenario(name: str) -> Scenario:
    """A paper scenario (:data:`SCENARIOS`) or an identification one (:data:`IDENTIFICATION_SCENARIOS`).

    Args:
        name: ``fig8`` | ``fig9`` | ``fig10`` | ``prbs``.

    Returns:
        The :class:`Scenario`.

    Raises:
        KeyError: an unknown name (the message lists the known ones).
    """
    try:
        return SCENARIOS[name] if name in SCENARIOS else IDENTIFICATION_SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join([*SCENARIOS, *IDENTIFICATION_SCENARIOS])}") \
            from None


@dataclass(frozen=True)
class ClosedLoopScenario:
    """An experiment of the designed controller (:mod:`analytic.control`) beside the paper's.

    Attributes:
        name: ``step_v`` | ``step_w`` | ``square`` | ``lemniscate``.
        reference: what the controller is asked to do (:mod:`analytic.references`).
        t_end: duration [s]: the reference's, plus time to settle.
        l_L, l_P: the position of B on the axle [m] (as the paper's dynamic scenarios: the middle).
        alpha0: initial heading [rad]; the robot starts at rest at B = (0, 0).
        feedforward: the inner loop feeds the model's steady state of the reference forward
            (the paths); off for the steps, whose response is the servo's own.
        figure: what it shows.
    """

    name: str
    reference: object
    t_end: float
    l_L: float = 0.05
    l_P: float = 0.05
    alpha0: float = 0.0
    feedforward: bool = True
    figure: str = ""

    @property
    def velocity_only(self) -> bool:
        return bool(self.reference.velocity_only)

    def params(self, base: Params = PAPER) -> Params:
        return base.replace(l_L=self.l_L, l_P=self.l_P)

    def fixed(self) -> dict[str, float]:
        """The parameters this scenario fixes (its geometry) [m]."""
        return {"l_L": self.l_L, "l_P": self.l_P}


def _closed_loop_scenarios() -> dict[str, ClosedLoopScenario]:
    sq, lem = Square(), Lemniscate()
    return {
        "step_v": ClosedLoopScenario("step_v", VelocityStep(v=0.05), 10.0, feedforward=False,
                                     figure="velocity loop: v_B step 0.05 m/s"),
        "step_w": ClosedLoopScenario("step_w", VelocityStep(omega=0.5), 10.0, feedforward=False,
                                     figure="velocity loop: omega_B step 0.5 rad/s (on the spot)"),
        "square": ClosedLoopScenario("square", sq, math.ceil(sq.duration()) + 3.0,
                                     figure="path follower: 1 m square at 0.08 m/s, turning on the spot"),
        "lemniscate": ClosedLoopScenario("lemniscate", lem, math.ceil(lem.duration()) + 3.0, alpha0=math.pi / 4,
                                         figure="path follower: lemniscate of Gerono, 1 m x 0.5 m, 0.08 m/s peak"),
    }


#: The closed-loop scenarios (the designed controller drives every model).
CLOSED_LOOP_SCENARIOS: dict[str, ClosedLoopScenario] = _closed_loop_scenarios()


def get_closed_loop(name: str) -> ClosedLoopScenario:
    """The closed-loop scenario ``name``.

    Args:
        name: a key of :data:`CLOSED_LOOP_SCENARIOS`.

    Returns:
        The scenario.

    Raises:
        KeyError: an unknown name (the message lists the known ones).
    """
    try:
        return CLOSED_LOOP_SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown closed-loop scenario {name!r}; known: {', '.join(CLOSED_LOOP_SCENARIOS)}") from None
