"""A judged check: what an experiment measured against what it allows, and what that means for its verdict.

Every check of an experiment (:func:`diffbot_mj.comparison.compare`, :func:`diffbot_mj.experiment.run_experiment`)
is a :class:`Check`; the verdict, ``metrics.json``'s ``failures`` and ``findings``, the printed table and the
run log's ``/log`` lines are all read from the one list, never from each other's text.

Severity says what a check that does not pass does:

* ``error``: the experiment fails (exit 1): under the paper's world every assumption of the paper and the
  agreement with the rigid model; under ``--physics real`` only what says the simulation cannot be trusted
  (:data:`TRUST_CHECKS` and the settled contacts carrying the robot's weight).
* ``finding``: reported, the experiment still passes: under ``--physics real`` a broken assumption of the
  paper is what the run is for.
* ``info``: measured and shown, not judged, with the reason in its message (a steady state the run stops
  short of).

A check of :data:`TRUST_CHECKS` that did not pass carries a typed ``cause`` (:data:`CAUSES`), why the
simulation itself cannot be trusted:
``diverged`` (MuJoCo reset the state, a runaway speed, B's path jumping, contacts that do not carry the robot),
``non_finite`` (a NaN or infinity in the state or the analytic references) or ``mujoco_warning`` (MuJoCo
warned without resetting). :func:`status_of` reduces a list of checks to the experiment's status: ``ok``
or the cause of its first check with a cause; a sweep row's ``status`` and ``metrics.json``'s
``status`` are that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Check", "SEVERITIES", "CAUSES", "TRUST_CHECKS", "severity_for", "failures_of", "findings_of",
           "verdict_lines", "status_of", "timed"]

#: what a check that does not pass does to the experiment (module docstring)
SEVERITIES = ("error", "finding", "info")
#: why a run cannot be trusted (a trust check's ``cause``; the module docstring)
CAUSES = ("diverged", "non_finite", "mujoco_warning")
#: the checks that fail even a ``--physics real`` run: without them the simulation itself cannot be trusted
#: (each that did not pass carries a ``cause``)
TRUST_CHECKS = ("no MuJoCo warnings", "no divergence", "no jump in B's path", "contacts carry the robot's weight",
                "analytic references finite")


@dataclass(frozen=True)
class Check:
    """One check of an experiment.

    Attributes:
        name: what was checked, e.g. ``"agreement with rigid model: v_B"`` or a paper assumption.
        passed: the value is within the tolerance.
        value: the measured value (None: not measurable, e.g. a NaN run), in ``unit``.
        tolerance: the largest value that passes, in ``unit`` (None: a yes/no check).
        unit: of value and tolerance (``"relative"`` for errors relative to a signal's peak).
        first_time: simulated time [s] at which it first failed (None: not timed, or it passed).
        severity: one of :data:`SEVERITIES`.
        message: one line for a person: the failure's text (``metrics.json`` ``failures``) if it failed.
        cause: for a check of :data:`TRUST_CHECKS` that did not pass, why the run cannot be trusted (one of
            :data:`CAUSES`); None for a check that passed and for the others (what the run measured about the
            paper's model).
    """

    name: str
    passed: bool
    value: float | None
    tolerance: float | None
    unit: str
    first_time: float | None
    severity: str
    message: str
    cause: str | None = None

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"Check {self.name!r}: severity {self.severity!r} is not one of {SEVERITIES}")
        if self.cause is not None and self.cause not in CAUSES:
            raise ValueError(f"Check {self.name!r}: cause {self.cause!r} is not one of {CAUSES} (or None)")
        if self.cause is not None and self.passed:
            raise ValueError(f"Check {self.name!r}: passed, so it has no cause (got {self.cause!r})")
        for what in ("value", "tolerance", "first_time"):
            v = getattr(self, what)
            if v is not None and not isinstance(v, (int, float)):
                raise ValueError(f"Check {self.name!r}: {what} = {v!r} must be a number or None")

    @property
    def fails(self) -> bool:
        """The experiment fails by it."""
        return not self.passed and self.severity == "error"

    def to_dict(self) -> dict:
        """JSON-ready (a value that is not finite is None: JSON has no NaN)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)
        return {"name": self.name, "passed": bool(self.passed), "value": num(self.value),
                "tolerance": num(self.tolerance), "unit": self.unit, "first_time": num(self.first_time),
                "severity": self.severity, "message": self.message, "cause": self.cause}


def severity_for(name: str, physics: str) -> str:
    """``error`` for every check in the paper's world, and for :data:`TRUST_CHECKS` in the real one.

    Args:
        name: the check's name.
        physics: ``paper`` or ``real``.

    Returns:
        ``error`` or ``finding``.
    """
    return "error" if physics == "paper" or name in TRUST_CHECKS else "finding"


def failures_of(checks) -> list[str]:
    """The messages of the checks that fail the experiment, in order.

    Args:
        checks: the experiment's checks.

    Returns:
        The messages.
    """
    return [c.message for c in checks if c.fails]


def findings_of(checks) -> list[str]:
    """The messages of the checks that did not pass and are findings, in order.

    Args:
        checks: the experiment's checks.

    Returns:
        The messages.
    """
    return [c.message for c in checks if not c.passed and c.severity == "finding"]


def timed(checks) -> tuple[list, list]:
    """(failures, findings) as ``(first time [s] or None, message)`` pairs, each in order.

    Args:
        checks: the experiment's checks.

    Returns:
        (failures, findings), two lists of (first time [s] or None, message).
    """
    return ([(c.first_time, c.message) for c in checks if c.fails],
            [(c.first_time, c.message) for c in checks if not c.passed and c.severity == "finding"])


def verdict_lines(checks, physics: str) -> list[str]:
    """The printed verdict: ``verdict: OK`` or ``FAILED`` and each failure.

    Args:
        checks: the experiment's checks.
        physics: ``paper`` or ``real`` (an OK verdict of the real world says its findings follow).

    Returns:
        The head line, then one ``  - message`` line per failure.
    """
    fails = failures_of(checks)
    if fails:
        head = "verdict: FAILED"
    elif physics == "real":
        head = "verdict: OK: the run can be trusted; the paper's assumptions that broke are findings (below)"
    else:
        head = "verdict: OK"
    return [head] + [f"  - {m}" for m in fails]


def status_of(checks) -> tuple[str, str]:
    """The run's status and its reason.

    ``("ok", "")``, or the ``cause`` and message of the first check in ``checks`` that has a cause and
    did not pass (a warning ended the run: the warning check, listed first, names it; a MuJoCo run that
    stopped without a warning: the divergence check's cause).

    Args:
        checks: the experiment's checks, in their order.

    Returns:
        (status, reason).
    """
    for c in checks:
        if c.cause is not None:
            return c.cause, c.message
    return "ok", ""
