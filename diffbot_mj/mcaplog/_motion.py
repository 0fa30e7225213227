"""The drawn robots' motion in a run log (:class:`MotionChannels`): the Foxglove channels ``/tf``, ``/scene``,
``/scene/traces`` and ``/scene/traces_tail``, the wheel angles integrated from the wheel speeds, the static
scene, the transforms, the contact points' traces (complete every ``trace_full_period_s``, a tail between)."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from analytic import geometry as _geometry

from . import _records as records
from . import _scene as scene
from ._mcapfile import RunWriter
from ._robots import LoggedRobot


__all__ = ["MotionChannels"]


class MotionChannels:
    """The 3D channels of the drawn robots, registered on the file now (after the numeric ones).

    Args:
        f: the run log's file.
        robots: every robot, in declaration order (only the drawn ones are drawn); their columns are fixed.
        offset: ``{robot: its first column in the stacked row}``.
        full_period_ns: period of the complete trace [ns].

    Raises:
        ValueError: a drawn robot without the pose columns ``x_B``, ``y_B``, ``alpha``.
    """

    def __init__(self, f: RunWriter, robots: Mapping[str, LoggedRobot], offset: Mapping[str, int],
                 full_period_ns: int) -> None:
        self._f = f
        self._robots = robots
        self._p_full = full_period_ns
        self._next_full = 0
        self.last_tf_ns: int | None = None
        self.last_trace_ns: int | None = None
        self.last_full_ns: int | None = None
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        tf_name, tf_data = records.foxglove_schema(FrameTransforms)
        su_name, su_data = records.foxglove_schema(SceneUpdate)
        tf_sid = f.add_schema(tf_name, "protobuf", tf_data)
        su_sid = f.add_schema(su_name, "protobuf", su_data)
        self._ch_tf = f.add_channel(records.TF_TOPIC, "protobuf", tf_sid)
        self._ch_scene = f.add_channel(records.SCENE_TOPIC, "protobuf", su_sid)
        self._ch_trace = f.add_channel(records.TRACE_TOPIC, "protobuf", su_sid)
        self._ch_tail = f.add_channel(records.TRACE_TAIL_TOPIC, "protobuf", su_sid)
        # point columns for traces and wheel speeds
        for rob in self._drawn():
            c = rob.columns
            o = offset[rob.name]
            need = ("x_B", "y_B", "alpha")
            missing = [n for n in need if n not in c]
            if missing:
                raise ValueError(f"robot {rob.name!r} has no column(s) {missing}: the pose is needed for /tf")
            rob.i_pose = [o + c.index(n) for n in need]
            rob.i_w = [o + c.index(n) if n in c else -1 for n in ("omega_L", "omega_P")]
            rob.i_pts = {k: ([o + c.index(f"x_{k}"), o + c.index(f"y_{k}")]
                             if f"x_{k}" in c and f"y_{k}" in c else None) for k in scene.TRACE_POINTS}
        self._tfmsg = scene.TransformsMessage([(r.name, r.geom) for r in self._drawn()])
        self._traces = scene.Traces([(r.name, r.rgb, r.solid, 1e-3 * r.index) for r in self._drawn()])

    def _drawn(self) -> list[LoggedRobot]:
        return [r for r in self._robots.values() if r.drawn]

    def wheel_angles(self, t: np.ndarray, X: np.ndarray) -> dict[str, np.ndarray]:
        """Each drawn robot's wheel angles at every sample, by the trapezoid rule, carried across calls.

        Args:
            t: (n,) simulated times [s], after those of earlier calls.
            X: (n, width) the stacked rows (``omega_L``, ``omega_P``: motor speeds [rad/s]; the wheel turns at
                omega / p_G).

        Returns:
            ``{robot: (n, 2) angles of the left and right wheel [rad]}``.
        """
        n = len(t)
        phis = {}
        for rob in self._drawn():
            w = np.stack([X[:, i] if i >= 0 else np.zeros(n) for i in rob.i_w], axis=1) / rob.params.p_G
            w = np.nan_to_num(w)
            tt = t
            if rob.last_t is not None:
                tt = np.concatenate([[rob.last_t], t])
                w = np.concatenate([[rob.last_w], w])
                phi0 = np.asarray(rob.phi)
            else:
                phi0 = np.zeros(2)
            inc = 0.5 * (w[1:] + w[:-1]) * np.diff(tt)[:, None]
            # sequential sums from the carried angle: the same numbers however the samples are batched
            ph = np.cumsum(np.concatenate([phi0[None, :], inc]), axis=0)
            if rob.last_t is not None:
                ph = ph[1:]
            phis[rob.name] = ph
            rob.last_t, rob.last_w, rob.phi = float(t[-1]), tuple(w[-1]), tuple(ph[-1])
        return phis

    def write_static(self, t_ns: int) -> None:
        """The robots' bodies on ``/scene`` at log time ``t_ns`` [ns] (once, at the first sample)."""
        ents = []
        for rob in self._drawn():
            ents += scene.robot_entities(rob.name, rob.geom, rob.rgb, rob.solid, t_ns)
        self._f.add_message(self._ch_scene, t_ns, scene.scene_update(ents).SerializeToString())

    def write_tf(self, t_ns: int, x: np.ndarray, phis: Mapping[str, np.ndarray]) -> None:
        """Every drawn robot's transforms at ``t_ns`` [ns] from its stacked row ``x`` (width,) and wheel angles
        ``{robot: (2,)}`` [rad]; a robot without a finite pose keeps its previous transform."""
        poses = {}
        for rob in self._drawn():
            xb, yb, a = (float(x[i]) for i in rob.i_pose)
            if not (math.isfinite(xb) and math.isfinite(yb) and math.isfinite(a)):
                continue  # no pose in this row: the previous transform stays
            ph = phis[rob.name]
            poses[rob.name] = (xb, yb, a, float(ph[0]), float(ph[1]))
        self._f.add_message(self._ch_tf, t_ns, self._tfmsg.serialize(t_ns, poses))
        self.last_tf_ns = t_ns

    def _points(self, rob: LoggedRobot, x: np.ndarray) -> dict[str, tuple[float, float]]:
        xb, yb, a = (float(x[i]) for i in rob.i_pose)
        out = {}
        computed = None
        for k, idx in rob.i_pts.items():
            if idx is not None:
                out[k] = (float(x[idx[0]]), float(x[idx[1]]))
            else:
                if computed is None:
                    computed = _geometry.contact_points(rob.params, np.array([xb]), np.array([yb]), np.array([a]))
                out[k] = (float(computed[k][0, 0]), float(computed[k][0, 1]))
        return out

    def write_traces(self, t_ns: int, x: np.ndarray) -> None:
        """The contact points of the stacked row ``x`` (width,) added to the traces; the tail at ``t_ns`` [ns],
        and the complete trace when its period is due."""
        for rob in self._drawn():
            pts = self._points(rob, x)
            if all(math.isfinite(v) for xy in pts.values() for v in xy):
                self._traces.add(rob.index, pts)
        if t_ns >= self._next_full:
            self.write_full_trace(t_ns)
            self._next_full = (t_ns // self._p_full + 1) * self._p_full
        self.write_tail(t_ns)
        self.last_trace_ns = t_ns

    def write_full_trace(self, t_ns: int) -> None:
        """The complete traces on ``/scene/traces`` at ``t_ns`` [ns]."""
        self._f.add_message(self._ch_trace, t_ns, self._traces.full_bytes(t_ns))
        self.last_full_ns = t_ns

    def write_tail(self, t_ns: int) -> None:
        """The traces' tail on ``/scene/traces_tail`` at ``t_ns`` [ns]."""
        self._f.add_message(self._ch_tail, t_ns, self._traces.tail_bytes(t_ns))

    def finish(self, t_ns: int, x: np.ndarray, phis: Mapping[str, np.ndarray]) -> None:
        """The last transform and the complete trace at ``t_ns`` [ns] (the last sample's row ``x`` and wheel
        angles), where not written there already."""
        if self.last_tf_ns != t_ns:
            self.write_tf(t_ns, x, phis)
        if self.last_trace_ns != t_ns:
            self.write_traces(t_ns, x)
        if self.last_full_ns != t_ns:
            # the complete trace at the very end, so that the last frame shows everything
            self.write_full_trace(t_ns)
            self.write_tail(t_ns)
