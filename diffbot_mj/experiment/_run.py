"""One experiment, run and judged once: what ``diffbot compare`` and every experiment of run-all produce.

:func:`run_experiment` runs the target on MuJoCo (:func:`diffbot_mj.comparison.compare`: the agreement with
both analytic models and every check, judged for the world it ran in), sets the predicted and emergent events
beside each other (:func:`diffbot_mj.events.events_of_run`) and, when asked, runs the second simulator beside it
(:func:`diffbot_mj.experiment._verdict.drake_beside`). The caller writes what it returns: ``metrics.json`` is its
``metrics`` (``schema_version`` 2, the same keys from ``compare`` and from run-all), the table its ``table``,
the log's ``/log`` lines its checks (:func:`diffbot_mj.outputs.compare_entries`); nobody judges it again.
"""

from __future__ import annotations

from analytic import Params
from analytic.conventions import DEFAULT_DT, DEFAULT_INTEGRATOR, DEFAULT_MOTOR

from ..comparison import CompareResult, compare
from ..events import events_of_run
from ._verdict import SIMULATORS, attach_first_event_verdict, drake_beside

__all__ = ["run_experiment"]


def run_experiment(target, params: Params, *, dt: float = DEFAULT_DT, integrator: str = DEFAULT_INTEGRATOR,
                   motor: str = DEFAULT_MOTOR, physics: str = "paper", simulators: tuple = ("mujoco",),
                   contact: str | None = None, t_end: float | None = None, on_chunk=None,
                   references: dict | None = None, drake=None) -> CompareResult:
    """Run ``target`` (a scenario or case name, or its object) and judge it, once.

    Args:
        target: ``fig8`` | ``fig9`` | ``fig10`` | ``A``..``D`` or an :class:`analytic.Scenario`.
        params: the parameters (the target's own inputs and geometry are applied on top).
        dt: the MuJoCo timestep and sample interval [s].
        integrator, motor: MuJoCo's integrator and the motor model (``plugin`` | ``callback`` | ``builtin``).
        physics: ``paper`` (the paper's world) or ``real`` (rotor inertia, the real chassis, contact).
        simulators: ``("mujoco",)`` or ``("mujoco", "drake")``: Drake's run set beside MuJoCo's.
        contact: MuJoCo's contact, ``"law"`` (the stated physical contact law) or ``"solver"`` (MuJoCo's own
            soft contact); None: the world's default (:func:`diffbot_mj.robot.default_contact`: the law
            under ``real``).
        t_end: a shorter run than the target's own [s] (None: the target's).
        on_chunk: ``f(k0, rows)`` for each chunk of samples as MuJoCo records them (a streaming log).
        references: the analytic trajectories if the caller has them already ``{"rigid", "paper"}``.
        drake: Drake's run if the caller has it already (:func:`diffbot_mj.experiment.drake_run`, e.g. to draw it
            in a streamed log); None: run here when ``simulators`` names drake.

    Returns:
        The judged :class:`~diffbot_mj.comparison.CompareResult`: its ``metrics`` carry ``events`` (and
        ``simulators`` with Drake), its checks decide ``ok``.
    """
    unknown = [s for s in simulators if s not in SIMULATORS]
    if unknown or "mujoco" not in simulators:
        raise ValueError(f"simulators = {simulators!r}: must name mujoco and may add drake ({SIMULATORS})")
    model_kwargs = {"physics": physics, **({"contact": contact} if contact else {})}
    run_kwargs = {"t_end": t_end} if t_end is not None else {}
    res = compare(target, params, dt=dt, integrator=integrator, motor=motor, on_chunk=on_chunk,
                  references=references, model_kwargs=model_kwargs, **run_kwargs)
    # the world of real parts runs the stated contact law unless told otherwise (robot.default_contact)
    law = res.trajectory.meta.get("contact") == "law"
    if law:
        res.metrics["contact"] = "law"
    # at the law the first event gets the verdict converged in dt (_verdict.event_verdict: with Drake the
    # three-way one), not MuJoCo's solver reruns, which only the paper's world judges by
    res.metrics.update(events_of_run(res.scenario, params, physics, res.trajectory, dt,
                                     rigid=res.references.get("rigid"), motor=motor, judge=not law))
    if "drake" in simulators:
        drake_beside(res, dt, physics, drake)
    elif law and physics == "real":
        attach_first_event_verdict(res, dt, ("mujoco",))
    return res
