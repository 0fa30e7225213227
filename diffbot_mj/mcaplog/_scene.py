"""Foxglove messages of the 3D scene: transforms, robot geometry, traces.

Frames (z up, the paper's plane is z = 0):

* ``<robot>/base_link``: at B on the ground, x along the heading, y to the left;
  child of ``world`` with translation (x_B, y_B, 0) and yaw alpha.
* ``<robot>/left_wheel``, ``<robot>/right_wheel``: wheel centres (0, l_L, r) and
  (0, -l_P, r) in base_link, turned about y by the wheel angle (integral of
  omega / p_G; positive rolls forward).

Every model is a robot of its own in the same world; the MuJoCo one is drawn
solid, the analytic ones as translucent ghosts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from analytic.params import Params

from ._records import WORLD, frame


__all__ = ["ROBOT_COLORS", "GHOST_ALPHA", "TRACE_POINTS", "robot_color", "Geometry", "robot_entities", "scene_update",
           "Traces", "TransformsMessage"]


#: Colours (r, g, b) of the robots; others cycle through _MORE.
ROBOT_COLORS = {"mujoco": (0.20, 0.42, 0.85), "paper": (0.95, 0.55, 0.10), "paper-dae": (0.80, 0.25, 0.60),
                "rigid": (0.15, 0.70, 0.35), "drake": (0.15, 0.15, 0.15)}
_MORE = [(0.55, 0.35, 0.80), (0.85, 0.20, 0.20), (0.10, 0.65, 0.70), (0.50, 0.50, 0.50)]
GHOST_ALPHA = 0.35
#: The points traced, with the shade of the robot colour each gets (0 = the colour, +: lighter, -: darker).
TRACE_POINTS = {"L": -0.35, "P": 0.0, "K": 0.45, "T": 0.25}


def robot_color(name: str, index: int) -> tuple[float, float, float]:
    """A robot's colour in the 3D scene: its own (:data:`ROBOT_COLORS`), else one of a few more by ``index``.

    Args:
        name: the robot's name.
        index: its position among the log's robots (picks a colour for a name without its own).

    Returns:
        (r, g, b) in [0, 1].
    """
    return ROBOT_COLORS.get(name, _MORE[index % len(_MORE)])


def _shade(rgb, s: float):
    if s >= 0:
        return tuple(c + (1 - c) * s for c in rgb)
    return tuple(c * (1 + s) for c in rgb)


def _color(rgb, a: float) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _ts(t_ns: int) -> Timestamp:
    ts = Timestamp()
    ts.FromNanoseconds(int(t_ns))
    return ts


def _pose(x=0.0, y=0.0, z=0.0, q=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))


_IDENTITY = _pose()
_Q_Z_TO_Y = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # cylinder axis (z) onto the wheel axle (y)


@dataclass(frozen=True)
class Geometry:
    """Dimensions of the drawn robot [m], from the parameters.

    Attributes:
        l_L: distance of the left wheel contact from point B [m].
        l_P: distance of the right wheel contact from point B [m].
        l_K: distance of the caster contact K ahead of the wheel axle [m].
        l_T: distance of the centre of gravity T ahead of B [m].
        r: driving wheel radius [m].
        wheel_width: the drawn wheels' width [m].
        caster_radius: the drawn caster's radius [m].
    """

    l_L: float
    l_P: float
    l_K: float
    l_T: float
    r: float
    wheel_width: float
    caster_radius: float

    @classmethod
    def from_params(cls, p: Params) -> "Geometry":
        return cls(l_L=p.l_L, l_P=p.l_P, l_K=p.l_K, l_T=p.l_T, r=p.r,
                   wheel_width=min(0.4 * p.r, 0.25 * p.track), caster_radius=min(0.25 * p.r, 0.25 * abs(p.l_K) + 1e-3))

    @property
    def a(self) -> float:
        return 0.5 * (self.l_P - self.l_L)


def robot_entities(name: str, g: Geometry, rgb, solid: bool, t_ns: int = 0) -> list[SceneEntity]:
    """Chassis + caster + CoG marker (frame-locked to base_link) and both wheels (to the wheel frames).

    Args:
        name: the robot's name (its frames ``<name>/base_link``, ``<name>/left_wheel``, ...).
        g: its drawn dimensions.
        rgb: its colour, (r, g, b) in [0, 1].
        solid: drawn opaque (True) or as a translucent ghost (:data:`GHOST_ALPHA`).
        t_ns: the entities' timestamp [ns].

    Returns:
        The entities: the chassis, then the left and right wheels.
    """
    alpha = 1.0 if solid else GHOST_ALPHA
    col = _color(rgb, alpha)
    dark = _color(_shade(rgb, -0.55), alpha)
    light = _color(_shade(rgb, 0.6), alpha)
    w, r, rc = g.wheel_width, g.r, g.caster_radius
    gap = 0.15 * w
    y_left, y_right = g.l_L - 0.5 * w - gap, -g.l_P + 0.5 * w + gap
    if y_left <= y_right:  # wheels too close to leave room: a chassis as wide as the axle
        y_left, y_right = g.l_L, -g.l_P
    x_back = -0.6 * r
    x_front = max(g.l_K, g.l_T, 0.0) + rc + 0.01
    z_lo, z_hi = 2.2 * rc, r + 0.3 * r
    chassis = CubePrimitive(
        pose=_pose(0.5 * (x_back + x_front), 0.5 * (y_left + y_right), 0.5 * (z_lo + z_hi)),
        size=Vector3(x=x_front - x_back, y=y_left - y_right, z=z_hi - z_lo), color=col)
    caster = SpherePrimitive(pose=_pose(g.l_K, -g.a, rc), size=Vector3(x=2 * rc, y=2 * rc, z=2 * rc), color=dark)
    strut = CylinderPrimitive(pose=_pose(g.l_K, -g.a, 0.5 * (rc + z_lo)),
                              size=Vector3(x=0.5 * rc, y=0.5 * rc, z=max(z_lo - rc, 1e-3)), bottom_scale=1,
                              top_scale=1, color=dark)
    cog = SpherePrimitive(pose=_pose(g.l_T, 0.0, z_hi + 0.2 * rc), size=Vector3(x=rc, y=rc, z=rc), color=light)
    meta = [KeyValuePair(key="robot", value=name), KeyValuePair(key="drawn", value="solid" if solid else "ghost")]
    ents = [SceneEntity(timestamp=_ts(t_ns), frame_id=frame(name, "base_link"), id=f"{name}/chassis",
                        frame_locked=True, cubes=[chassis], spheres=[caster, cog], cylinders=[strut], metadata=meta)]
    for side in ("left_wheel", "right_wheel"):
        tyre = CylinderPrimitive(pose=_pose(q=_Q_Z_TO_Y), size=Vector3(x=2 * r, y=2 * r, z=w), bottom_scale=1,
                                 top_scale=1, color=dark)
        spoke = CubePrimitive(pose=_pose(), size=Vector3(x=1.9 * r, y=1.1 * w, z=0.25 * r), color=light)
        ents.append(SceneEntity(timestamp=_ts(t_ns), frame_id=frame(name, side), id=f"{name}/{side}",
                                frame_locked=True, cylinders=[tyre], cubes=[spoke], metadata=meta))
    return ents


def scene_update(entities: list[SceneEntity]) -> SceneUpdate:
    """A SceneUpdate holding ``entities``.

    Args:
        entities: the scene's entities.

    Returns:
        The message.
    """
    return SceneUpdate(entities=entities)


class Traces:
    """The /scene/traces and /scene/traces_tail SceneUpdates, kept and grown in place.

    Each robot has one entity per message, with a line strip for each of L, P, K, T in
    ``world``. A trace sample appends one point to every line of both messages (rebuilding
    them costs ~1 us a point, and a complete trace of fig10 has ~10 000); after the
    complete trace is published, the tail keeps only its last point, so that the last
    complete trace plus the last tail always hold every sample.

    Args:
        robots: ``[(name, rgb, solid, z), ...]``; z [m] lifts each robot's traces apart.
    """

    def __init__(self, robots: list[tuple[str, tuple[float, float, float], bool, float]]) -> None:
        self.full = SceneUpdate()
        self.tail = SceneUpdate()
        self._lines: list[tuple[list[LinePrimitive], list[LinePrimitive]]] = []
        self._z: list[float] = []
        for name, rgb, solid, z in robots:
            pair = []
            for msg, suffix in ((self.full, "trace"), (self.tail, "trace_tail")):
                ent = msg.entities.add(frame_id=WORLD, id=f"{name}/{suffix}", frame_locked=False, metadata=[
                    KeyValuePair(key="robot", value=name), KeyValuePair(key="points", value=" ".join(TRACE_POINTS))])
                lines = []
                for shade in TRACE_POINTS.values():
                    lines.append(ent.lines.add(type=LinePrimitive.LINE_STRIP, pose=_IDENTITY,
                                               thickness=2.5 if solid else 1.5, scale_invariant=True,
                                               color=_color(_shade(rgb, shade), 1.0 if solid else 0.8)))
                pair.append(lines)
            self._lines.append((pair[0], pair[1]))
            self._z.append(float(z))

    def add(self, robot: int, points: dict[str, tuple[float, float]]) -> None:
        """One sample of robot number ``robot``: ``points[k] = (x, y)`` [m] for k in L, P, K, T."""
        z = self._z[robot]
        for lines in self._lines[robot]:
            for line, key in zip(lines, TRACE_POINTS):
                x, y = points[key]
                line.points.add(x=x, y=y, z=z)

    def _stamp(self, msg: SceneUpdate, t_ns: int) -> None:
        for ent in msg.entities:
            ent.timestamp.FromNanoseconds(int(t_ns))

    def full_bytes(self, t_ns: int) -> bytes:
        """The complete traces at ``t_ns``; the tails restart from their last point."""
        self._stamp(self.full, t_ns)
        data = self.full.SerializeToString()
        for _, tail in self._lines:
            for line in tail:
                del line.points[:-1]
        return data

    def tail_bytes(self, t_ns: int) -> bytes:
        """The traces since the last complete one, at ``t_ns``."""
        self._stamp(self.tail, t_ns)
        return self.tail.SerializeToString()


class TransformsMessage:
    """One FrameTransforms message, updated in place every tick (building it anew costs ~20 us per transform).

    Args:
        robots: (name, drawn dimensions) of every robot: its base_link under the world frame and its wheels under
            the base_link.
    """

    def __init__(self, robots: list[tuple[str, Geometry]]) -> None:
        self.msg = FrameTransforms()
        self._slots = {}
        for name, g in robots:
            base = frame(name, "base_link")
            trs = []
            for parent, child, xyz in ((WORLD, base, (0.0, 0.0, 0.0)),
                                       (base, frame(name, "left_wheel"), (0.0, g.l_L, g.r)),
                                       (base, frame(name, "right_wheel"), (0.0, -g.l_P, g.r))):
                tf = self.msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
                tf.translation.x, tf.translation.y, tf.translation.z = xyz
                tf.rotation.w = 1.0
                trs.append(tf)
            self._slots[name] = trs

    def serialize(self, t_ns: int, poses: dict[str, tuple[float, float, float, float, float]]) -> bytes:
        """``poses[robot] = (x_B, y_B, alpha, phi_L, phi_R)``; robots not given keep their last pose."""
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        for tf in self.msg.transforms:
            tf.timestamp.seconds = sec
            tf.timestamp.nanos = nsec
        for name, (x, y, a, pl, pr) in poses.items():
            base, left, right = self._slots[name]
            base.translation.x = x
            base.translation.y = y
            base.rotation.z = math.sin(0.5 * a)
            base.rotation.w = math.cos(0.5 * a)
            left.rotation.y = math.sin(0.5 * pl)
            left.rotation.w = math.cos(0.5 * pl)
            right.rotation.y = math.sin(0.5 * pr)
            right.rotation.w = math.cos(0.5 * pr)
        return self.msg.SerializeToString()
