"""What a run log records about its run beside the messages: the Header's fields (:data:`PROFILE`,
:data:`FORMAT_VERSION`), the ``diffbot.run``, ``diffbot.params``, parameter-unit and ``diffbot.versions``
metadata and the MJCF attachment (:func:`write_run_metadata`, written before the first message so that they
survive any crash), each robot's ``diffbot.robot.<name>`` metadata (:func:`robot_metadata`), and the provenance
(:func:`collect_versions`)."""

from __future__ import annotations

import datetime as _dt
from dataclasses import asdict
from typing import Any, Mapping

from analytic.params import Params, describe

from . import _records as records
from ..provenance import collect as _collect_provenance
from ._mcapfile import RunWriter
from ._rates import Rates


__all__ = ["PROFILE", "FORMAT_VERSION", "collect_versions", "write_run_metadata", "robot_metadata"]


PROFILE = ""  # no MCAP profile: protobuf messages with embedded FileDescriptorSets are self-describing
FORMAT_VERSION = "1"


def collect_versions() -> dict[str, str]:
    """The run's provenance (:func:`diffbot_mj.provenance.collect`).

    Installed versions and the source tree's git commit, never that of a repository that merely encloses the
    installed package.

    Returns:
        Name -> version (and the git commit).
    """
    return _collect_provenance()


def write_run_metadata(f: RunWriter, *, params: Params, scenario: str | None, integrator: str | None,
                       dt: float | None, reference: str | None, rates: Rates, meta: Mapping[str, Any] | None,
                       versions: Mapping[str, str] | None, mjcf_xml: str | bytes | None) -> None:
    """The run's metadata records and the ``model.xml`` attachment, into ``f`` now.

    Args:
        f: the run log's file, before its first message.
        params, scenario, integrator, dt, reference, rates, meta, versions, mjcf_xml: as for
            :class:`diffbot_mj.mcaplog._runlogger.RunLogger` (``rates`` on the sample grid; ``dt`` [s]).
    """
    run = {"scenario": scenario, "integrator": integrator, "dt_s": None if dt is None else repr(float(dt)),
           "reference": reference, "time": "log time = publish time = simulated time [ns] from t = 0",
           "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "format": f"diffbot-mj mcaplog {FORMAT_VERSION}",
           **{f"rates.{k}": v for k, v in asdict(rates).items()}}
    run.update(meta or {})
    f.add_metadata(records.META_RUN, {k: "" if v is None else str(v) for k, v in run.items()})
    f.add_metadata(records.META_PARAMS, {k: repr(v) for k, v in params.as_dict().items()})
    f.add_metadata(records.META_PARAM_UNITS, {d["name"]: d["unit"] for d in describe()})
    f.add_metadata(records.META_VERSIONS, dict(versions) if versions is not None else collect_versions())
    if mjcf_xml is not None:
        data = mjcf_xml.encode() if isinstance(mjcf_xml, str) else bytes(mjcf_xml)
        f.add_attachment("model.xml", "application/xml", data)


def robot_metadata(*, solid: bool, drawn: bool, params: Params, own_params: bool,
                   meta: Mapping[str, str]) -> dict[str, str]:
    """A robot's ``diffbot.robot.<name>`` record.

    Args:
        solid, drawn, meta: as for :meth:`diffbot_mj.mcaplog._runlogger.RunLogger.add_robot`.
        params: the robot's parameters.
        own_params: they are its own (recorded in full), not the run's.

    Returns:
        The record: ``drawn`` (solid, ghost or no), ``params`` (own or run), each own parameter's repr as
        ``params.<name>``, and ``meta``.
    """
    return {"drawn": ("solid" if solid else "ghost") if drawn else "no", "params": "own" if own_params else "run",
            **({"params." + k: repr(v) for k, v in params.as_dict().items()} if own_params else {}),
            **meta}
