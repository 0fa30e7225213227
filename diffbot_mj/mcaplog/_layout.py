"""The Foxglove layout of a run (``foxglove/diffbot-layout.json`` is this, for mujoco/paper/rigid).

Left: a 3D panel whose display frame follows ``mujoco/base_link`` (position only, so the
view does not spin with the robot), with the robots, their traces and the TF tree; below
it the Log panel of ``/log`` (the run's findings and failures, and how it ended). Right,
top to bottom: motor currents, motor speeds, v_B and omega_B of every robot, then the
errors MuJoCo - analytic of currents and speeds, then of v_B, omega_B and heading.
Plot x-axis: log time = simulated time.

Regenerate with ``python -m diffbot_mj.mcaplog layout foxglove/diffbot-layout.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from . import _records as records
from ._scene import ROBOT_COLORS, robot_color


def _hex(rgb, shade: float = 0.0) -> str:
    if shade >= 0:
        c = [v + (1 - v) * shade for v in rgb]
    else:
        c = [v * (1 + shade) for v in rgb]
    return "#" + "".join(f"{round(255 * v):02x}" for v in c)


def _series(path: str, label: str, color: str) -> dict:
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label, "color": color}


def _plot(title: str, series: list[dict]) -> dict:
    return {"paths": series, "foxglovePanelTitle": title, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "showPlotValuesInLegend": False, "isSynced": True,
            "xAxisVal": "timestamp", "sidebarDimension": 240}


def _split(direction: str, first, second, pct: float = 50.0) -> dict:
    return {"direction": direction, "first": first, "second": second, "splitPercentage": pct}


def _stack(ids: list[str]):
    """Panels one above the other, equal heights."""
    if len(ids) == 1:
        return ids[0]
    return _split("column", ids[0], _stack(ids[1:]), 100.0 / len(ids))


def _three_d(robots, reference: str | None, topics, follow: bool) -> dict:
    others = [r for r in robots if r != reference]
    cfg = {
        "cameraState": {"perspective": True, "distance": 1.6, "phi": 55.0, "thetaOffset": 30.0,
                        "target": [0, 0, 0], "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                        "fovy": 45, "near": 0.01, "far": 5000},
        "followMode": "follow-position" if follow else "follow-none",
        **({"followTf": records.frame(reference, "base_link")} if follow else {}),
        "scene": {"enableStats": False, "backgroundColor": "#f4f4f4",
                  "transforms": {"showLabel": False, "axisScale": 0.25, "lineWidth": 1, "editable": False}},
        "transforms": {f"frame:{records.frame(r, link)}": {"visible": link == "base_link" and r == reference}
                       for r in robots for link in ("base_link", "left_wheel", "right_wheel")},
        "topics": {t: {"visible": True} for t in topics},
        "layers": {"grid": {"visible": True, "frameLocked": True, "label": "Grid (0.1 m)", "instanceId": "grid",
                            "layerId": "foxglove.Grid", "frameId": records.WORLD, "size": 4, "divisions": 40,
                            "lineWidth": 1, "color": "#9aa0a6", "position": [0, 0, 0], "rotation": [0, 0, 0],
                            "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                    "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                    "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
        "foxglovePanelTitle": (f"3D (following {records.frame(reference, 'base_link')}; " if follow else "3D (")
                              + (f"solid: {reference}" if reference else "")
                              + (f", ghosts: {', '.join(others)})" if others else ")"),
    }
    return cfg


def _log_panel() -> dict:
    # Foxglove's Log panel (it reads foxglove.Log messages)
    return {"foxglovePanelTitle": f"Log ({records.LOG_TOPIC}: start, checks, findings at their first time, "
                                  "events, verdict)",
            "searchTerms": [], "minLogLevel": 1, "topicToRender": records.LOG_TOPIC}


def _document(cfg: dict, left: list[str], right: list[str]) -> dict:
    if left and right:
        tree = _split("row", _stack(left) if len(left) < 2 else _split("column", left[0], _stack(left[1:]), 75.0),
                      _stack(right), 50.0)
    else:
        tree = _stack(left + right)
    return {"configById": cfg, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1.0, "messageOrder": "receiveTime"}, "layout": tree}


def layout(robots: tuple[str, ...] = ("mujoco", "paper", "rigid"), reference: str = "mujoco") -> dict:
    """The layout document (as Foxglove's "Export layout" writes it) of a compare run's log.

    The installed ``diffbot-layout.json``; :func:`layout_for_log` builds the one of a given file.

    Args:
        robots: the log's robots, in colour order.
        reference: the solid robot the 3D view follows; the errors are against it.

    Returns:
        The layout document (JSON-ready).
    """
    colors = {r: robot_color(r, i) for i, r in enumerate(robots)}
    others = [r for r in robots if r != reference]
    cfg: dict[str, dict] = {}
    three_d = "3D!diffbot"
    cfg[three_d] = _three_d(robots, reference, (records.SCENE_TOPIC, records.TRACE_TOPIC, records.TRACE_TAIL_TOPIC),
                            True)

    def per_robot(suffix: str, fields: tuple[str, ...]) -> list[dict]:
        out = []
        for r in robots:
            for j, f in enumerate(fields):
                out.append(_series(records.message_path(records.state_topic(r), suffix, f), f"{r} {f}", _hex(colors[r], -0.35 * j)))
        return out

    def errors(items: list[tuple[str, str]]) -> list[dict]:
        out = []
        for r in others:
            for j, (suffix, f) in enumerate(items):
                out.append(_series(records.message_path(records.error_topic(reference, r), suffix, f), f"{reference}-{r} {f}",
                                   _hex(colors[r], -0.6 * j / max(1, len(items) - 1))))
        return out

    plots = [
        ("Plot!currents", _plot("Motor currents i_L, i_P [A]", per_robot("current_A", ("i_L", "i_P")))),
        ("Plot!speeds", _plot("Motor speeds omega_L, omega_P [rad/s] (motor side)",
                              per_robot("motor_speed_rad_s", ("omega_L", "omega_P")))),
        ("Plot!body", _plot("v_B [m/s] and omega_B [rad/s]",
                            per_robot("v_B_m_s", ("v_B",)) + per_robot("omega_B_rad_s", ("omega_B",)))),
        ("Plot!err_motor", _plot(f"Errors {reference} - analytic: currents [A], motor speeds [rad/s]",
                                 errors([("current_A", "i_L"), ("current_A", "i_P"), ("motor_speed_rad_s", "omega_L"),
                                         ("motor_speed_rad_s", "omega_P")]))),
        ("Plot!err_body", _plot(f"Errors {reference} - analytic: v_B [m/s], omega_B [rad/s], alpha [rad]",
                                errors([("v_B_m_s", "v_B"), ("omega_B_rad_s", "omega_B"), ("heading_rad", "alpha")]))),
    ]
    for pid, c in plots:
        cfg[pid] = c
    log_panel = "RosOut!log"
    cfg[log_panel] = _log_panel()
    return _document(cfg, [three_d, log_panel], [p for p, _ in plots])


# ---------------------------------------------------------------------------- the layout of one log

#: numeric protobuf field types a plot can draw
_NUMERIC = {1, 2, 3, 4, 5, 6, 7, 13, 15, 16, 17, 18}   # double, float, (s/u)int32/64, fixed, sfixed, bool 8 left out
#: at most this many series in one plot of a channel the builder does not know
_MAX_SERIES = 16


def _repeated(fd) -> bool:
    # protobuf 6 has is_repeated; older versions only the label
    return fd.is_repeated if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED


def _fields(schema_data: bytes, type_name: str) -> dict[str, tuple[str, ...]]:
    """``{group: (field, ...)}`` of a protobuf message (``""``: its own scalar fields), numeric, non-repeated,
    one level of submessages deep: the message paths a Plot panel can draw."""
    from google.protobuf import descriptor_pb2, descriptor_pool

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    msg = pool.FindMessageTypeByName(type_name)
    out: dict[str, list[str]] = {}
    for fd in msg.fields:
        if _repeated(fd):
            continue
        if fd.message_type is not None:
            sub = [f.name for f in fd.message_type.fields if not _repeated(f) and f.type in _NUMERIC]
            if sub:
                out[fd.name] = sub
        elif fd.type in _NUMERIC:
            out.setdefault("", []).append(fd.name)
    return {k: tuple(v) for k, v in out.items()}


def log_contents(path) -> dict:
    """What a log holds, from its summary and metadata only (no message is read).

    Args:
        path: the MCAP file.

    Returns:
        ``{"topics": {topic: schema name}, "fields": {topic: {group: (field, ...)}}, "robots": [name, ...],
        "reference": name or None}``; ``fields`` for every protobuf channel with numeric fields
        (the Foxglove topics /tf, /scene/..., /log aside).
    """
    from mcap.reader import make_reader

    from ._reader import FOXGLOVE_TOPICS

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        meta = records.MetadataView({m.name: dict(m.metadata) for m in reader.iter_metadata()})
    if summary is None:
        raise ValueError(f"{path}: the MCAP file has no summary (cut short? 'diffbot recover' repairs it)")
    topics, fields = {}, {}
    for ch in sorted(summary.channels.values(), key=lambda c: c.id):
        sc = summary.schemas.get(ch.schema_id)
        topics[ch.topic] = sc.name if sc is not None else ""
        if sc is None or sc.encoding != "protobuf" or ch.topic in FOXGLOVE_TOPICS:
            continue
        try:
            f = _fields(sc.data, sc.name)
        except (KeyError, TypeError, ValueError):
            continue          # a schema this protobuf cannot load: left out of the plots
        if f:
            fields[ch.topic] = f
    robots = [k[len(records.ROBOT_META_PREFIX):] for k in meta if k.startswith(records.ROBOT_META_PREFIX)]
    robots += [t.split("/")[1] for t in fields if t.count("/") == 2 and t.endswith("/" + records.STATE)
               and not t.startswith("/error/") and t.split("/")[1] not in robots]
    robots = [r for r in robots if records.state_topic(r) in fields]
    reference = meta.get(records.META_RUN, {}).get("reference") or None
    if reference not in robots:
        solid = [r for r in robots if meta.get(records.robot_meta(r), {}).get("drawn") == "solid"]
        reference = solid[0] if solid else (robots[0] if robots else None)
    return {"topics": topics, "fields": fields, "robots": robots, "reference": reference}


def layout_for_log(path) -> dict:
    """The Foxglove layout of one log, built from the channels it has.

    One robot, two, more; any further numeric channel gets its own plot: every plotted path, the followed frame
    and every shown topic are in it. The 3D panel follows the reference robot's ``base_link`` if the log has
    ``/tf``; the plots of the robots' signals and of the errors hold only the series whose fields the log carries;
    a numeric channel that is neither a robot's state nor an error (a controller, a reference, another
    simulator's channels) gets one plot of its fields; the Log panel is there if ``/log`` is.

    Args:
        path: the .mcap file (only its summary and metadata are read).

    Returns:
        The layout as JSON-ready data (what ``layout.json`` holds).
    """
    info = log_contents(path)
    topics, fields, robots, reference = info["topics"], info["fields"], info["robots"], info["reference"]
    colors = {r: robot_color(r, i) for i, r in enumerate(robots)}
    cfg: dict[str, dict] = {}
    left: list[str] = []
    shown = [t for t in (records.SCENE_TOPIC, records.TRACE_TOPIC, records.TRACE_TAIL_TOPIC) if t in topics]
    follow = records.TF_TOPIC in topics and reference is not None
    if shown or records.TF_TOPIC in topics:
        cfg["3D!diffbot"] = _three_d(robots, reference, shown, follow)
        left.append("3D!diffbot")
    if records.LOG_TOPIC in topics:
        cfg["RosOut!log"] = _log_panel()
        left.append("RosOut!log")

    def per_robot(group: str, names: tuple[str, ...]) -> list[dict]:
        out = []
        for r in robots:
            have = fields[records.state_topic(r)].get(group, ())
            for j, f in enumerate(n for n in names if n in have):
                out.append(_series(records.message_path(records.state_topic(r), group, f), f"{r} {f}",
                                   _hex(colors[r], -0.35 * j)))
        return out

    error_topics = [t for t in fields if t.startswith("/error/")]

    def errors(items: list[tuple[str, str]]) -> list[dict]:
        out = []
        for t in error_topics:
            name = t[len("/error/"):].replace("_minus_", "-")
            other = t.rsplit("_minus_", 1)[-1]
            have = [(g, f) for g, f in items if f in fields[t].get(g, ())]
            for j, (g, f) in enumerate(have):
                out.append(_series(records.message_path(t, g, f), f"{name} {f}",
                                   _hex(colors.get(other, robot_color(other, 0)), -0.6 * j / max(1, len(have) - 1))))
        return out

    ref = reference or "reference"
    plots = [
        ("Plot!currents", "Motor currents i_L, i_P [A]", per_robot("current_A", ("i_L", "i_P"))),
        ("Plot!speeds", "Motor speeds omega_L, omega_P [rad/s] (motor side)",
         per_robot("motor_speed_rad_s", ("omega_L", "omega_P"))),
        ("Plot!body", "v_B [m/s] and omega_B [rad/s]",
         per_robot("v_B_m_s", ("v_B",)) + per_robot("omega_B_rad_s", ("omega_B",))),
        ("Plot!loads", "Normal loads N_L, N_P, N_K [N]", per_robot("contact_normal_N", ("N_L", "N_P", "N_K"))),
        ("Plot!err_motor", f"Errors {ref} - analytic: currents [A], motor speeds [rad/s]",
         errors([("current_A", "i_L"), ("current_A", "i_P"), ("motor_speed_rad_s", "omega_L"),
                 ("motor_speed_rad_s", "omega_P")])),
        ("Plot!err_body", f"Errors {ref} - analytic: v_B [m/s], omega_B [rad/s], alpha [rad]",
         errors([("v_B_m_s", "v_B"), ("omega_B_rad_s", "omega_B"), ("heading_rad", "alpha")])),
    ]
    known = {records.state_topic(r) for r in robots} | set(error_topics)
    for i, t in enumerate(t for t in fields if t not in known):
        series = []
        for g, fs in fields[t].items():
            for f in fs:
                path_ = f"{t}.{g}.{f}" if g else f"{t}.{f}"
                series.append(_series(path_, path_[len(t) + 1:], _hex(robot_color("", i + len(series)))))
        plots.append((f"Plot!{records.ident(t.strip('/'))}", f"{t} ({topics[t]})", series[:_MAX_SERIES]))
    right = []
    for pid, title, series in plots:
        if series:
            cfg[pid] = _plot(title, series)
            right.append(pid)
    return _document(cfg, left, right)


#: the layout written beside every log, built from that log (:func:`write_layout_for_log`)
LAYOUT_FILE = "layout.json"


def write_layout_for_log(mcap_path, writer=None) -> Path:
    """``layout.json`` beside ``mcap_path``, built from that log (:func:`layout_for_log`).

    Args:
        mcap_path: the .mcap file.
        writer: ``writer(path, text)``: how to write it (the caller's atomic writer); None: a plain write.

    Returns:
        The path of the layout file written.
    """
    target = Path(mcap_path).with_name(LAYOUT_FILE)
    text = json.dumps(layout_for_log(mcap_path), indent=2, allow_nan=False) + "\n"
    if writer is None:
        target.write_text(text)
    else:
        writer(target, text)
    return target


#: The closed-loop log's robots (``diffbot compare --scenario square``): MuJoCo, both analytic closed loops,
#: the reference and the odometry pose (the last two drawn as ghosts with their traces: the paths).
CLOSED_LOOP_ROBOTS = ("mujoco", "rigid", "paper", "reference", "odometry")


def closed_loop_layout(robots: tuple[str, ...] = CLOSED_LOOP_ROBOTS, reference: str = "mujoco") -> dict:
    """:func:`layout` of a closed-loop log, with the controller's panels below the plots.

    Tracking error (``reference``'s pose minus the reference), odometry drift, and from ``/controller/state`` the
    commanded against the measured speeds, the duties and saturation, the integrators.

    Args:
        robots: the log's robots, in colour order (among them "reference" and "odometry").
        reference: the solid robot the 3D view follows; the errors are against it.

    Returns:
        The layout document (JSON-ready).
    """
    doc = layout(robots, reference)
    cfg = doc["configById"]
    # the reference and the odometry are poses and speeds only: no currents or motor speeds, and their
    # errors have their own panels below
    poses = ("reference", "odometry")
    for pid in ("Plot!currents", "Plot!speeds", "Plot!err_motor", "Plot!err_body"):
        cfg[pid]["paths"] = [s for s in cfg[pid]["paths"]
                             if not any(s["value"].startswith(records.state_topic(r) + ".")
                                        or s["value"].startswith(records.error_topic(reference, r) + ".")
                                        for r in poses)]
    colors = {r: robot_color(r, i) for i, r in enumerate(robots)}
    st = records.state_topic("controller")         # the numbers-only robot of the controller's signals

    def own(items):
        return [_series(records.message_path(st, g, f), f"controller {f}", _hex(colors[reference], -0.3 * j))
                for j, (g, f) in enumerate(items)]

    def err(other, items):
        return [_series(records.message_path(records.error_topic(reference, other), g, f), f"{reference}-{other} {f}",
                        _hex(colors[other], -0.4 * j)) for j, (g, f) in enumerate(items)]

    plots = [
        ("Plot!cl_tracking", _plot(f"Tracking: {reference} - reference, x_B, y_B [m], alpha [rad]",
                                   err("reference", [("position_m", "x_B"), ("position_m", "y_B"),
                                                     ("heading_rad", "alpha")]))),
        ("Plot!cl_odometry", _plot(f"Odometry drift: {reference} - odometry, x_B, y_B [m], alpha [rad]",
                                   err("odometry", [("position_m", "x_B"), ("position_m", "y_B"),
                                                    ("heading_rad", "alpha")]))),
        ("Plot!cl_commands", _plot("Commanded and measured v_B [m/s], omega_B [rad/s]",
                                   own([("command_m_s", "v_cmd"), ("command_m_s", "v_meas"),
                                        ("command_rad_s", "omega_cmd"), ("command_rad_s", "omega_meas")]))),
        ("Plot!cl_duty", _plot("Duty before clipping u_L, u_P and saturated (1) [1]",
                               own([("duty_1", "u_L_free"), ("duty_1", "u_P_free"), ("duty_1", "saturated")]))),
        ("Plot!cl_integrators", _plot("Integrators z_v [m], z_omega [rad]",
                                      own([("integrator_m", "z_v"), ("integrator_rad", "z_omega")]))),
    ]
    for pid, c in plots:
        cfg[pid] = c
    cfg["3D!diffbot"]["foxglovePanelTitle"] = (f"3D (following {records.frame(reference, 'base_link')}; solid: "
                                               f"{reference}, ghosts: {', '.join(r for r in robots if r != reference)}; "
                                               "the reference's trace is the path asked for)")
    old_right = doc["layout"]["second"]
    doc["layout"]["second"] = _split("column", old_right, _stack([p for p, _ in plots]), 50.0)
    return doc


def _write_json(path, doc: dict) -> Path:
    """``doc`` as strict, indented JSON in ``path`` (its folder made if absent); ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    return path


def write_layout(path, **kw) -> Path:
    """Write :func:`layout` as JSON to ``path`` (its folder made if absent).

    Args:
        path: the layout file.
        **kw: passed to :func:`layout` (``robots``, ``reference``).

    Returns:
        ``path``.
    """
    return _write_json(path, layout(**kw))


__all__ = ["layout", "write_layout", "ROBOT_COLORS", "log_contents", "layout_for_log", "LAYOUT_FILE",
           "write_layout_for_log", "CLOSED_LOOP_ROBOTS", "closed_loop_layout", "write_closed_loop_layout"]


def write_closed_loop_layout(path, **kw) -> Path:
    """Write :func:`closed_loop_layout` as JSON to ``path`` (its folder made if absent).

    Args:
        path: the layout file.
        **kw: passed to :func:`closed_loop_layout` (``robots``, ``reference``).

    Returns:
        ``path``.
    """
    return _write_json(path, closed_loop_layout(**kw))


