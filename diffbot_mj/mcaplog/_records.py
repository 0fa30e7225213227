"""What goes into a run's MCAP file: topic names, numeric channel groups, their protobuf schemas.

Numeric data: one message per robot per sample on ``/<robot>/state``, and one per compared
robot on ``/error/<reference>_minus_<robot>``. Each is a protobuf message with one
submessage per group (:data:`GROUPS`) whose fields are all ``double``; the schema (a
``google.protobuf.FileDescriptorSet``, message ``diffbot_mj.state_<robot>`` or
``diffbot_mj.error_<reference>_minus_<robot>``) is built here and embedded in the file, so
Foxglove (and any MCAP reader) decodes and plots them with no extra files. The group
name carries the unit: the Foxglove message path ``/mujoco/state.current_A.i_L`` is
MuJoCo's left motor current in amperes.

One message for all groups, not one topic per group: every MCAP message costs 31 bytes
of record header and 16 of message index besides its values, so 47 topics at 200 Hz
made fig10's log 29 MB, against 12 MB of numeric data this way.
"""

from __future__ import annotations

import re

from google.protobuf import descriptor_pb2

from analytic.conventions import MUJOCO_COLUMNS, UNITS


__all__ = ["TF_TOPIC", "SCENE_TOPIC", "TRACE_TOPIC", "TRACE_TAIL_TOPIC", "LOG_TOPIC", "RUN_END", "META_RUN",
           "META_PARAMS", "META_PARAM_UNITS", "META_VERSIONS", "ROBOT_META_PREFIX", "robot_meta", "metadata_name",
           "MetadataView", "RUN_END_STATUSES",
           "RECOVERED", "WORLD", "STATE", "GROUPS", "EXTRA_UNITS", "ERROR_GROUPS", "ANGLES", "format_time_s",
           "unit_slug", "ident", "state_topic", "error_topic", "message_path", "frame",
           "numeric_schema", "grouped_schema", "foxglove_schema"]


#: Topic of the transforms (foxglove.FrameTransforms).
TF_TOPIC = "/tf"
#: Robot geometry, published once at t = 0 (foxglove.SceneUpdate, frame-locked entities).
SCENE_TOPIC = "/scene/robots"
#: Complete traces of L, P, K, T of every robot, republished every ``trace_full_period_s``.
TRACE_TOPIC = "/scene/traces"
#: The part of each trace since its last complete republication, at ``trace_hz``.
TRACE_TAIL_TOPIC = "/scene/traces_tail"
#: Findings and failures of the run on Foxglove's timeline (foxglove.Log).
LOG_TOPIC = "/log"
#: Metadata record that says how the file ended (the last record before DataEnd).
RUN_END = "diffbot.run_end"
#: The other metadata records, one naming scheme ``diffbot.*``: the run (scenario, integrator, dt, ...),
#: the parameters (SI, repr), their units, the provenance, and one record per robot (``diffbot.robot.<name>``).
META_RUN = "diffbot.run"
META_PARAMS = "diffbot.params"
META_PARAM_UNITS = "diffbot.param_units"
META_VERSIONS = "diffbot.versions"
ROBOT_META_PREFIX = "diffbot.robot."
#: Logs written before the one scheme called them ``diffbot-mj/run``, ``diffbot-mj/robot/<name>``, ...
_OLD_PREFIX = "diffbot-mj/"


def robot_meta(robot: str) -> str:
    """The metadata record of a robot: ``diffbot.robot.<robot>``.

    Args:
        robot: the robot's name.

    Returns:
        The record's name.
    """
    return ROBOT_META_PREFIX + robot


def metadata_name(name: str) -> str:
    """A metadata record's name in the ``diffbot.*`` scheme.

    Args:
        name: a record's name as a log holds it.

    Returns:
        The name in the ``diffbot.*`` scheme: an old ``diffbot-mj/...`` name translated; any other name unchanged.
    """
    if name.startswith(_OLD_PREFIX):
        rest = name[len(_OLD_PREFIX):]
        return ROBOT_META_PREFIX + rest[len("robot/"):] if rest.startswith("robot/") else "diffbot." + rest
    return name


class MetadataView(dict):
    """A log's metadata ``{name: {key: value}}`` under the ``diffbot.*`` names, whatever the file used.

    Reading code written against the old names (``"diffbot-mj/run"``) still finds its record: a
    lookup by an old name is translated; iteration shows each record once, under its new name.

    Args:
        records_: the metadata records, record name (old or new scheme) -> {key: value}; None: empty.
    """

    def __init__(self, records_: dict[str, dict[str, str]] | None = None) -> None:
        super().__init__()
        for k, v in (records_ or {}).items():
            self[k] = v

    def __setitem__(self, key: str, value) -> None:
        super().__setitem__(metadata_name(key), value)

    def __missing__(self, key: str):
        new = metadata_name(key)
        if new != key and dict.__contains__(self, new):
            return dict.__getitem__(self, new)
        raise KeyError(key)

    def __contains__(self, key) -> bool:
        return dict.__contains__(self, metadata_name(key) if isinstance(key, str) else key)

    def get(self, key, default=None):
        return self[key] if key in self else default


#: Its ``status`` values: written by the logger, and by recover().
RUN_END_STATUSES = ("complete", "interrupted", "failed")
RECOVERED = "recovered"
#: The world frame (x east, y north, z up; the paper's plane is z = 0).
WORLD = "world"

#: Last part of a robot's numeric topic: ``/<robot>/state``.
STATE = "state"
#: Numeric groups of a robot: group (submessage field) name -> the columns (present ones are logged).
#: Names end with the unit of every field of the group.
GROUPS: dict[str, tuple[str, ...]] = {
    "input_duty": ("u_L", "u_P"),
    "current_A": ("i_L", "i_P"),
    "motor_speed_rad_s": ("omega_L", "omega_P"),
    "motor_torque_Nm": ("M_L", "M_P"),
    "v_B_m_s": ("v_B",),
    "omega_B_rad_s": ("omega_B",),
    "heading_rad": ("alpha",),
    "position_m": ("x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K", "x_T", "y_T"),
    # MuJoCo's extras (diffbot_mj.simulation.EXTRA); absent from the analytic models
    "contact_normal_N": ("N_L", "N_P", "N_K", "N_K2"),
    "friction_demand": ("fd_L", "fd_P"),
    "slip_m_s": ("slip_L", "slip_P", "slip_K"),
    "contact_height_m": ("z_L", "z_P", "z_K"),
    "attitude_rad": ("tilt", "roll", "pitch"),
    "height_B_m": ("z_B",),
    "other_contacts_count": ("n_other_contacts",),
}

#: Units of the MuJoCo extras (channel metadata; analytic.trajectory.UNITS has the others).
EXTRA_UNITS: dict[str, str] = {c: UNITS[c] for c in MUJOCO_COLUMNS}

#: Groups whose error (reference - model) is logged on ``/error/<ref>_minus_<model>`` (``.<group>.<field>``).
#: Inputs are not compared (they are the same by construction).
ERROR_GROUPS: tuple[str, ...] = ("current_A", "motor_speed_rad_s", "motor_torque_Nm", "v_B_m_s",
                                 "omega_B_rad_s", "heading_rad", "position_m")

#: Columns that are angles: their errors are wrapped to [-pi, pi).
ANGLES: frozenset[str] = frozenset({"alpha"})

#: unit -> group name suffix for extra columns not in a group (MuJoCo's contact loads, slip, ...).
_UNIT_SLUG = {"N": "N", "N*m": "Nm", "m/s": "m_s", "rad/s": "rad_s", "m": "m", "rad": "rad", "A": "A",
              "V": "V", "1": "1", "W": "W", "s": "s"}


def format_time_s(t_ns: int) -> str:
    """Integer nanoseconds as an exact decimal string of seconds: ``1500000000`` -> ``"1.5"``.

    Args:
        t_ns: the time [ns].

    Returns:
        The time in seconds, exact, without trailing zeros (at least one decimal).
    """
    t_ns = int(t_ns)
    sign, t_ns = ("-", -t_ns) if t_ns < 0 else ("", t_ns)
    s, ns = divmod(t_ns, 1_000_000_000)
    frac = f"{ns:09d}".rstrip("0") or "0"
    return f"{sign}{s}.{frac}"


def unit_slug(unit: str) -> str:
    """``"m/s"`` -> ``"m_s"``: a unit as it appears at the end of a topic name.

    Args:
        unit: the unit, e.g. "N*m".

    Returns:
        The unit's slug: a known unit's, else its runs of other characters than letters and digits replaced by
        ``_`` ("1" if nothing is left).
    """
    if unit in _UNIT_SLUG:
        return _UNIT_SLUG[unit]
    return re.sub(r"[^A-Za-z0-9]+", "_", unit).strip("_") or "1"


def ident(text: str) -> str:
    """A protobuf identifier from any text.

    Args:
        text: the text.

    Returns:
        The text with every character other than a letter, digit or ``_`` replaced by ``_``, prefixed by ``_``
        when empty or starting with a digit.
    """
    s = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return s if s and not s[0].isdigit() else "_" + s


def state_topic(robot: str) -> str:
    """``/<robot>/state``: every numeric group of one robot, one message per sample.

    Args:
        robot: the robot's name.

    Returns:
        The topic.
    """
    return f"/{robot}/{STATE}"


def error_topic(reference: str, robot: str) -> str:
    """``/error/<reference>_minus_<robot>``: reference - robot of every :data:`ERROR_GROUPS` group.

    Args:
        reference: the reference robot's name.
        robot: the compared robot's name.

    Returns:
        The topic.
    """
    return f"/error/{reference}_minus_{robot}"


def message_path(topic: str, group: str, column: str | None = None) -> str:
    """Foxglove message path of a group (or of one of its columns): ``/mujoco/state.current_A.i_L``.

    Args:
        topic: the numeric topic.
        group: the group (submessage field).
        column: the column within the group; None: the path of the group itself.

    Returns:
        The message path.
    """
    return f"{topic}.{group}" if column is None else f"{topic}.{group}.{column}"


def frame(robot: str, link: str) -> str:
    """TF frame id of one link of one robot, e.g. ``mujoco/base_link``.

    Args:
        robot: the robot's name.
        link: the link's name.

    Returns:
        The frame id.
    """
    return f"{robot}/{link}"


def _proto_file(type_name: str):
    """A proto3 file for the message ``type_name`` (package.name) and that message, still empty."""
    package, _, name = type_name.rpartition(".")
    fdp = descriptor_pb2.FileDescriptorProto(name=f"{type_name.replace('.', '/')}.proto", package=package,
                                             syntax="proto3")
    return fdp, fdp.message_type.add(name=name)


def numeric_schema(type_name: str, fields: tuple[str, ...]) -> bytes:
    """Serialized FileDescriptorSet of a message of ``double`` fields (proto3).

    Args:
        type_name: the message's full protobuf name (package.name).
        fields: the fields' names, field k+1 = fields[k] (made identifiers by :func:`ident`).

    Returns:
        The serialized FileDescriptorSet.
    """
    fdp, msg = _proto_file(type_name)
    for k, f in enumerate(fields, start=1):
        msg.field.add(name=ident(f), number=k, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                      label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL, json_name=ident(f))
    return descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


def grouped_schema(type_name: str, groups, single: bool = False) -> bytes:
    """Serialized FileDescriptorSet of a message with one submessage field per group.

    Field k+1 = the k-th group, named as the group, each of ``double`` fields (``float`` if ``single``; proto3):
    ``{group: (column, ...)}``.

    The submessage types are nested in the message, named ``<group>_group`` (a field and a type of
    the same message may not share a name).

    Args:
        type_name: the message's full protobuf name (package.name).
        groups: ``{group: (column, ...)}``, in field order.
        single: the columns' fields are ``float`` (single precision), not ``double``.

    Returns:
        The serialized FileDescriptorSet.
    """
    fdp, msg = _proto_file(type_name)
    for k, (group, fields) in enumerate(groups.items(), start=1):
        sub = msg.nested_type.add(name=f"{ident(group)}_group")
        for j, f in enumerate(fields, start=1):
            sub.field.add(name=ident(f), number=j, type=descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT if single
                          else descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                          label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL, json_name=ident(f))
        msg.field.add(name=ident(group), number=k, type=descriptor_pb2.FieldDescriptorProto.TYPE_MESSAGE,
                      type_name=f".{type_name}.{sub.name}", label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
                      json_name=ident(group))
    return descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


def foxglove_schema(message_class) -> tuple[str, bytes]:
    """(full name, serialized FileDescriptorSet with all dependencies) of a foxglove_schemas_protobuf class.

    Args:
        message_class: the protobuf message class, e.g. foxglove_schemas_protobuf's FrameTransforms.

    Returns:
        (the message's full protobuf name, its serialized FileDescriptorSet with all dependencies).
    """
    from mcap_protobuf.schema import build_file_descriptor_set

    return message_class.DESCRIPTOR.full_name, build_file_descriptor_set(message_class).SerializeToString()
