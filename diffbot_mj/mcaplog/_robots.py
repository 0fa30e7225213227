"""The robots of a run log and their numeric channels: each robot as declared (:class:`LoggedRobot`), and what is
fixed at the first step (:class:`RobotChannels`): every robot's columns, its ``/<robot>/state`` groups, the
``/error/<reference>_minus_<robot>`` channels, the row packer of them all, and the samples' values put into rows
and packed."""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from analytic.params import Params

from . import _records as records
from . import _scene as scene
from ._mcapfile import RunWriter
from ._rowpacker import RowPacker


__all__ = ["LoggedRobot", "RobotChannels"]


@dataclass
class LoggedRobot:
    """One robot of a run log (:meth:`diffbot_mj.mcaplog._runlogger.RunLogger.add_robot`).

    Attributes:
        name, solid, drawn, params, columns, groups, meta: as declared.
        index: its position among the robots.
        geom, rgb: how it is drawn.
        last_t, last_w, phi: the wheel angles' integration carried across batches: the last sample's time [s],
            wheel speeds [rad/s] and wheel angles [rad].
        channel_groups: its ``/<robot>/state`` groups (fixed at the first step).
        i_pose, i_w, i_pts: where its pose, wheel speeds and contact points sit in the stacked row.
        getter: row dict -> its values in column order.
    """

    name: str
    solid: bool
    index: int
    geom: scene.Geometry
    params: Params
    columns: tuple[str, ...] | None
    groups: dict[str, tuple[str, ...]]
    meta: dict[str, str]
    rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)
    drawn: bool = True                                 # False: numbers only (no /tf, scene, traces)
    # streaming state
    last_t: float | None = None
    last_w: tuple[float, float] = (0.0, 0.0)
    phi: tuple[float, float] = (0.0, 0.0)
    # fixed at the first step (RobotChannels)
    channel_groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    i_pose: list[int] = field(default_factory=list)    # x_B, y_B, alpha in the stacked row
    i_w: list[int] = field(default_factory=list)       # omega_L, omega_P (-1: absent)
    i_pts: dict[str, list[int] | None] = field(default_factory=dict)  # x_k, y_k of L, P, K, T (None: computed)
    getter: Any = None                                 # row dict -> values in column order


class RobotChannels:
    """Every robot's columns and numeric channels, fixed at the first step: their schemas and channels are
    registered on the file now (each robot's ``/<robot>/state``, then the errors to the reference).

    Args:
        f: the run log's file.
        robots: ``{name: robot}`` in declaration order; a robot without columns gets ``first_columns[name]``.
        first_columns: ``{robot: its columns}`` from the first sample.
        reference: robot whose differences to every other robot are logged (None: no error channels).
        single_precision: the robots compared with the reference, and the errors, as ``float``.
        units: ``{column: unit}``.

    Attributes:
        offset: ``{robot: its first column in the stacked row}``; width: columns of the stacked row.
        err_map: ``(robot, column) -> position among the error values``.
        packer: the :class:`RowPacker` of every numeric channel.
    """

    def __init__(self, f: RunWriter, robots: Mapping[str, LoggedRobot], first_columns: Mapping[str, tuple[str, ...]],
                 *, reference: str | None, single_precision: bool, units: Mapping[str, str]) -> None:
        self._gather: list[int] = []  # column index into the stacked (n, total) matrix, robot channels
        self._err_a: list[int] = []
        self._err_b: list[int] = []
        self._err_angle: list[bool] = []
        packer_channels: list[tuple] = []  # (channel id, group sizes[, "float"]): RowPacker
        self.offset: dict[str, int] = {}
        self._robots = robots

        def numeric_channel(topic: str, type_name: str, groups: dict[str, tuple[str, ...]],
                            meta: dict[str, str]) -> tuple:
            single = single_precision and reference in robots and meta.get("robot") != reference
            sid = f.add_schema(type_name, "protobuf", records.grouped_schema(type_name, groups, single))
            group_units = {g: tuple(units.get(c, "") for c in cs) for g, cs in groups.items()}
            cid = f.add_channel(topic, "protobuf", sid, {
                **meta, "groups": " ".join(groups),
                **{f"fields.{g}": " ".join(cs) for g, cs in groups.items()},
                **{f"units.{g}": " ".join(u) for g, u in group_units.items()}})
            return (cid, tuple(len(cs) for cs in groups.values())) + (("float",) if single else ())

        col0 = 0
        for rob in robots.values():
            if rob.columns is None:
                rob.columns = tuple(first_columns[rob.name])
            self.offset[rob.name] = col0
            col0 += len(rob.columns)
        self.width = col0
        err_channels = []
        self.err_map: dict[tuple[str, str], int] = {}  # (robot, column) -> position among the error values
        for rob in robots.values():
            cols = rob.columns
            used: set[str] = {"t"}
            groups = dict(records.GROUPS)
            groups.update(rob.groups)
            rob_groups = {}
            for suffix, wanted in groups.items():
                present = tuple(c for c in wanted if c in cols)
                if present:
                    rob_groups[records.ident(suffix)] = present
                    used.update(present)
            by_unit: dict[str, list[str]] = {}
            for c in cols:
                if c not in used:
                    by_unit.setdefault(records.unit_slug(units.get(c, "1")), []).append(c)
            for slug, cs in by_unit.items():
                rob_groups[f"extra_{slug}"] = tuple(cs)
            rob.channel_groups = rob_groups
            packer_channels.append(numeric_channel(records.state_topic(rob.name),
                                                   "diffbot_mj." + records.ident(f"state_{rob.name}"),
                                                   rob_groups, {"robot": rob.name}))
            self._gather += [self.offset[rob.name] + cols.index(c) for cs in rob_groups.values() for c in cs]
        ref = robots.get(reference) if reference else None
        if ref is not None:
            for rob in robots.values():
                if rob is ref:
                    continue
                err_groups = {}
                for suffix in records.ERROR_GROUPS + tuple(records.ident(g) for g in ref.groups):
                    a_fields = ref.channel_groups.get(suffix, ())
                    b_fields = rob.channel_groups.get(suffix, ())
                    present = tuple(c for c in a_fields if c in b_fields)
                    if present:
                        err_groups[suffix] = present
                if not err_groups:
                    continue
                err_channels.append(numeric_channel(records.error_topic(ref.name, rob.name),
                                                    "diffbot_mj." + records.ident(f"error_{ref.name}_minus_{rob.name}"),
                                                    err_groups, {"error": f"{ref.name} - {rob.name}"}))
                for present in err_groups.values():
                    for c in present:
                        self.err_map[(rob.name, c)] = len(self._err_a) + present.index(c)
                    self._err_a += [self.offset[ref.name] + ref.columns.index(c) for c in present]
                    self._err_b += [self.offset[rob.name] + rob.columns.index(c) for c in present]
                    self._err_angle += [c in records.ANGLES for c in present]
        self.packer = RowPacker(packer_channels + err_channels)
        self._gather_a = np.asarray(self._gather, dtype=np.intp)
        self._err_a_a = np.asarray(self._err_a, dtype=np.intp)
        self._err_b_a = np.asarray(self._err_b, dtype=np.intp)
        self._err_angle_a = np.asarray(self._err_angle, dtype=bool)
        for rob in robots.values():
            c = rob.columns
            rob.getter = operator.itemgetter(*c) if len(c) > 1 else (lambda row, _c=c: tuple(row[k] for k in _c))

    def fill(self, X: np.ndarray, i: int, rows: Mapping[str, Mapping[str, float] | Any]) -> None:
        """Row ``i`` of ``X`` (n, width) from one sample's ``{robot: {column: value} or values in column order}``
        (a missing column: NaN)."""
        for rob in self._robots.values():
            row = rows[rob.name]
            o = self.offset[rob.name]
            if isinstance(row, dict):
                try:
                    X[i, o:o + len(rob.columns)] = rob.getter(row)
                except KeyError:
                    X[i, o:o + len(rob.columns)] = [row.get(c, math.nan) for c in rob.columns]
            elif isinstance(row, Mapping):
                X[i, o:o + len(rob.columns)] = [row.get(c, math.nan) for c in rob.columns]
            else:
                X[i, o:o + len(rob.columns)] = row

    def pack(self, t_ns: np.ndarray, Xs: np.ndarray, rows: np.ndarray, errors) -> np.ndarray:
        """The numeric channels' Message records of the logged samples.

        Args:
            t_ns: (m,) uint64 log times of the logged samples [ns].
            Xs: (m, width) their stacked rows.
            rows: (m,) their indexes in the batch, increasing.
            errors: ``[(batch index, {robot: {column: reference - robot}}), ...]``: errors given instead of
                computed (those of a sample not logged are dropped).

        Returns:
            (m, packer.width) uint8 records (:meth:`RowPacker.pack`).
        """
        err = Xs[:, self._err_a_a] - Xs[:, self._err_b_a]
        if self._err_angle_a.any():
            e = err[:, self._err_angle_a]
            err[:, self._err_angle_a] = (e + math.pi) % (2 * math.pi) - math.pi
        for i, e in errors:  # explicit errors of row i, if row i is logged
            j = int(np.searchsorted(rows, i))
            if j < len(rows) and rows[j] == i:
                for (robot, vals) in e.items():
                    for c, v in vals.items():
                        err[j, self.err_map[(robot, c)]] = v
        V = np.concatenate([Xs[:, self._gather_a], err], axis=1)
        return self.packer.pack(t_ns, V)
