"""Which experiment determines what: the Fisher information of candidate inputs on a log's grid.

A log's inputs decide which parameters its signals can separate (the paper's fig9, one motor at a
constant duty, leaves k_v, m and l_T nearly collinear). Each candidate input of :data:`CANDIDATES` is
sampled on the same grid (rate and length) as the log, and its Fisher information about the free
parameters is taken at the same parameter values with the same absolute sensor noise (the log's own,
per signal), so the candidates differ in their inputs only. The ranking is by the worst relative
Cramer-Rao standard error over the free parameters (the one the experiment determines least), with
the D-criterion (log det F / p, the volume of the confidence ellipsoid) beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import identify as ident
from .inputs import Function, Input, Samples
from .params import Params
from .scenarios import IDENTIFICATION_SCENARIOS, SCENARIOS

__all__ = ["CANDIDATES", "candidate_inputs", "InputScore", "rank_inputs"]


def _steps(t_end: float) -> tuple[Input, Input]:
    # each motor on and off once, at different times, so the two responses do not overlap
    q = t_end / 4
    return (Samples(np.array([0.0, 2 * q]), np.array([0.8, 0.0])),
            Samples(np.array([0.0, q, 3 * q]), np.array([0.0, 0.8, 0.0])))


def _chirp(t_end: float) -> tuple[Input, Input]:
    # a logarithmic sweep 0.02 .. 2 Hz about duty 0.5, the right motor a quarter period behind the left
    f0, f1 = 0.02, 2.0
    k = math.log(f1 / f0) / t_end

    def phase(t):
        return 2 * math.pi * f0 * (math.exp(k * t) - 1.0) / k

    return (Function(lambda t: 0.5 + 0.4 * math.sin(phase(t))),
            Function(lambda t: 0.5 + 0.4 * math.sin(phase(t) - math.pi / 2)))


#: Candidate inputs: name -> what it is (each is sampled over a log's own duration).
CANDIDATES: dict[str, str] = {
    "fig8": SCENARIOS["fig8"].figure + ": both motors at duty 1",
    "fig9": SCENARIOS["fig9"].figure + ": the right motor at duty 1",
    "fig10": SCENARIOS["fig10"].figure + ": pulse trains 0.3 / 20 s and 0.4 / 40 s",
    "steps": "each motor stepped to 0.8 and back once, a quarter of the log apart",
    "chirp": "a logarithmic sine sweep 0.02-2 Hz about duty 0.5, the motors a quarter period apart",
    "prbs": IDENTIFICATION_SCENARIOS["prbs"].figure,
}


def candidate_inputs(name: str, t_end: float) -> tuple[Input, Input]:
    """The inputs (u_L, u_P) of candidate ``name`` for a log of ``t_end`` [s].

    Args:
        name: a key of :data:`CANDIDATES` (a scenario's or an identification scenario's name, ``steps`` or
            ``chirp``).
        t_end: the log's length [s]; ``steps`` and ``chirp`` are laid out over it.

    Returns:
        (u_L, u_P), each a duty input [1] of time [s].

    Raises:
        IdentifyError: an unknown candidate.
    """
    if name in SCENARIOS:
        return SCENARIOS[name].u_L, SCENARIOS[name].u_P
    if name in IDENTIFICATION_SCENARIOS:
        return IDENTIFICATION_SCENARIOS[name].u_L, IDENTIFICATION_SCENARIOS[name].u_P
    if name == "steps":
        return _steps(t_end)
    if name == "chirp":
        return _chirp(t_end)
    raise ident.IdentifyError(f"input candidate {name!r}: allowed {', '.join(CANDIDATES)}")


@dataclass(frozen=True)
class InputScore:
    """One candidate input's Fisher information about the free parameters.

    Attributes:
        name: the candidate (:data:`CANDIDATES`).
        rel_stderr: {parameter: relative Cramer-Rao standard error, all free jointly} (inf: not identified).
        worst: the largest of them.
        d_criterion: log det F / p of the relative Fisher matrix (larger: a smaller confidence ellipsoid).
    """

    name: str
    rel_stderr: dict
    worst: float
    d_criterion: float


def rank_inputs(log: ident.LogData, start: Params, free, model: str, noise: dict[str, float],
                candidates=tuple(CANDIDATES)) -> list[InputScore]:
    """The candidates' Fisher information on ``log``'s grid at ``start``, best (smallest worst error) first.

    Args:
        log: supplies the grid (t); its own inputs are scored too, as ``"this log"``.
        start: the parameters where the sensitivities are taken.
        free: the parameters to determine.
        model: ``paper`` | ``rigid``.
        noise: {signal: sigma [SI]}, the same absolute noise for every candidate.
        candidates: the names of the candidates to score (keys of :data:`CANDIDATES`); default all.

    Returns:
        One score per candidate and for the log itself, sorted by the worst relative Cramer-Rao standard
        error, then by the larger D-criterion.

    Raises:
        IdentifyError: an invalid free list or model, or an unknown candidate.
    """
    free = ident.check_free(free, model)
    t_end = float(log.t[-1])
    logs = {"this log": log}
    for name in candidates:
        u_L, u_P = candidate_inputs(name, t_end)
        u = np.stack([np.asarray(u_L(log.t), float), np.asarray(u_P(log.t), float)], axis=1)
        logs[name] = ident.LogData(log.t, u, np.zeros_like(log.y), source=f"input candidate {name}")
    out = []
    for name, lg in logs.items():
        F, se = ident.fisher_information(lg, start, free, model, noise=noise)
        w = np.linalg.eigvalsh(F)
        d = float(np.sum(np.log(w)) / len(free)) if w[0] > 0 else -math.inf
        rel = {n: float(v) for n, v in zip(free, se)}
        out.append(InputScore(name, rel, max(rel.values()), d))
    return sorted(out, key=lambda s: (s.worst, -s.d_criterion))
