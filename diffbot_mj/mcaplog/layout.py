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

from . import records
from .scene import ROBOT_COLORS, robot_color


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


def layout(robots: tuple[str, ...] = ("mujoco", "paper", "rigid"), reference: str = "mujoco") -> dict:
    """The layout document (as Foxglove's "Export layout" writes it)."""
    colors = {r: robot_color(r, i) for i, r in enumerate(robots)}
    others = [r for r in robots if r != reference]
    cfg: dict[str, dict] = {}
    three_d = "3D!diffbot"
    cfg[three_d] = {
        "cameraState": {"perspective": True, "distance": 1.6, "phi": 55.0, "thetaOffset": 30.0,
                        "target": [0, 0, 0], "targetOffset": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                        "fovy": 45, "near": 0.01, "far": 5000},
        "followMode": "follow-position",
        "followTf": records.frame(reference, "base_link"),
        "scene": {"enableStats": False, "backgroundColor": "#f4f4f4",
                  "transforms": {"showLabel": False, "axisScale": 0.25, "lineWidth": 1, "editable": False}},
        "transforms": {f"frame:{records.frame(r, link)}": {"visible": link == "base_link" and r == reference}
                       for r in robots for link in ("base_link", "left_wheel", "right_wheel")},
        "topics": {records.SCENE_TOPIC: {"visible": True}, records.TRACE_TOPIC: {"visible": True},
                   records.TRACE_TAIL_TOPIC: {"visible": True}},
        "layers": {"grid": {"visible": True, "frameLocked": True, "label": "Grid (0.1 m)", "instanceId": "grid",
                            "layerId": "foxglove.Grid", "frameId": records.WORLD, "size": 4, "divisions": 40,
                            "lineWidth": 1, "color": "#9aa0a6", "position": [0, 0, 0], "rotation": [0, 0, 0],
                            "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                    "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                    "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
        "foxglovePanelTitle": f"3D (following {records.frame(reference, 'base_link')}; solid: {reference}, "
                              f"ghosts: {', '.join(others)})",
    }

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
    log_panel = "RosOut!log"  # Foxglove's Log panel (it reads foxglove.Log messages)
    cfg[log_panel] = {"foxglovePanelTitle": f"Log ({records.LOG_TOPIC}: findings, failures, how the run ended)",
                      "searchTerms": [], "minLogLevel": 1, "topicToRender": records.LOG_TOPIC}
    return {"configById": cfg, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1.0, "messageOrder": "receiveTime"},
            "layout": _split("row", _split("column", three_d, log_panel, 75.0), _stack([p for p, _ in plots]), 50.0)}


#: The closed-loop log's robots (``diffbot compare --scenario square``): MuJoCo, both analytic closed loops,
#: the reference and the odometry pose (the last two drawn as ghosts with their traces: the paths).
CLOSED_LOOP_ROBOTS = ("mujoco", "rigid", "paper", "reference", "odometry")


def closed_loop_layout(robots: tuple[str, ...] = CLOSED_LOOP_ROBOTS, reference: str = "mujoco") -> dict:
    """:func:`layout` of a closed-loop log, with the controller's panels below the plots: tracking error
    (``reference``'s pose minus the reference), odometry drift, and from ``/controller/state`` the commanded
    against the measured speeds, the duties and saturation, the integrators."""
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


def write_layout(path, **kw) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(layout(**kw), indent=2) + "\n")
    return path


__all__ = ["layout", "write_layout", "ROBOT_COLORS", "CLOSED_LOOP_ROBOTS", "closed_loop_layout",
           "write_closed_loop_layout"]


def write_closed_loop_layout(path, **kw) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(closed_loop_layout(**kw), indent=2) + "\n")
    return path


