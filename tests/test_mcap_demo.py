"""Runs to log, for the MCAP tests and benchmarks/bench_mcap.py (imports the simulator; mcaplog does not).

* :func:`demo_trajectories`: the analytic paper and rigid runs and a stand-in "mujoco"
  (rigid, slightly perturbed, with a MuJoCo run's extra columns); fast, deterministic.
* :func:`mujoco_trajectories`: a real MuJoCo run and both analytic models on its grid.
"""

from __future__ import annotations


def demo_trajectories(scenario: str = "fig10", dt: float = 1e-3, t_end: float | None = None):
    """paper and rigid from the analytic package, and a stand-in "mujoco": rigid, slightly perturbed.

    Until the MuJoCo runner exists this is what the tests and the benchmark log; the
    stand-in's columns get the extras a MuJoCo run has (contact normal loads, friction demand).
    """
    import numpy as np

    import analytic
    from analytic.trajectory import Trajectory

    paper = analytic.simulate_scenario(scenario, model="paper", dt=dt)
    rigid = analytic.simulate_scenario(scenario, model="rigid", dt=dt)
    d = rigid.data.copy()
    cols = list(rigid.columns)
    t = d[:, 0]
    for j, c in enumerate(cols):
        if c in ("t", "u_L", "u_P"):
            continue
        scale = np.max(np.abs(d[:, j])) or 1.0
        d[:, j] = d[:, j] * 1.002 + 1e-3 * scale * np.sin(2 * np.pi * 0.37 * t + j)
    p = analytic.get_scenario(scenario).params(analytic.PAPER)
    w = p.m * p.g / 4
    extra = {"N_L": np.full_like(t, w), "N_P": np.full_like(t, w), "N_K": np.full_like(t, 2 * w),
             "fd_L": np.abs(np.sin(t)) * 0.1, "fd_P": np.abs(np.cos(t)) * 0.1, "slip_L": np.zeros_like(t),
             "slip_P": np.zeros_like(t), "slip_K": np.full_like(t, 1e-3), "z_B": np.full_like(t, p.r)}
    mj = Trajectory(np.column_stack([d] + list(extra.values())), tuple(cols) + tuple(extra),
                    {"model": "mujoco (stand-in: rigid, perturbed)", "scenario": scenario})
    out = {"mujoco": mj, "paper": paper, "rigid": rigid}
    if t_end is not None:
        out = {k: Trajectory(v.data[v.t <= t_end + 1e-12], v.columns, dict(v.meta)) for k, v in out.items()}
    return out, p




def write_demo(path, trajectories=None, params=None, *, scenario: str = "fig10", t_end: float | None = None,
               rates=None, mjcf_xml=None, logs=(), **kw):
    """Log ``demo_trajectories`` (or the given ones) the way a MuJoCo run is logged; returns the path.

    ``logs``: ``[(t_s, level, message, name), ...]`` for ``/log`` after the samples (t_s >= the last sample).
    """
    from diffbot_mj.mcaplog import Rates, RunLogger

    if trajectories is None:
        trajectories, params = demo_trajectories(scenario, t_end=t_end)
    kw.setdefault("versions", {"diffbot-mj": "test", "mujoco": "none (stand-in)", "git_commit": "test"})
    with RunLogger(path, params=params, scenario=scenario, integrator="analytic (stand-in)", dt=1e-3,
                   rates=rates or Rates(), mjcf_xml=mjcf_xml, **kw) as log:
        log.add_robot("mujoco", solid=True)
        log.add_robot("paper")
        log.add_robot("rigid")
        log.log_trajectories(trajectories)
        for t_s, level, message, name in logs:
            log.log(t_s, level, message, name=name)
    return path


def write_broken_tf_file(path):
    """For checking the checkers: a file like ours in every respect the checks look at, but mujoco/base_link hangs from 'nowhere'."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.Log_pb2 import Log
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from diffbot_mj.mcaplog._mcapfile import RunWriter
    from diffbot_mj.mcaplog import LOG_TOPIC
    from diffbot_mj.mcaplog._records import (RUN_END, SCENE_TOPIC, TF_TOPIC, TRACE_TAIL_TOPIC, TRACE_TOPIC,
                                             foxglove_schema)

    f = RunWriter(path)
    for name in ("diffbot.run", "diffbot.params", "diffbot.versions"):
        f.add_metadata(name, {})
    name, data = foxglove_schema(FrameTransforms)
    cid = f.add_channel(TF_TOPIC, "protobuf", f.add_schema(name, "protobuf", data))
    name, data = foxglove_schema(SceneUpdate)
    sid = f.add_schema(name, "protobuf", data)
    for topic in (SCENE_TOPIC, TRACE_TOPIC, TRACE_TAIL_TOPIC):
        f.add_channel(topic, "protobuf", sid)
    name, data = foxglove_schema(Log)
    f.add_channel(LOG_TOPIC, "protobuf", f.add_schema(name, "protobuf", data))
    msg = FrameTransforms()
    msg.transforms.add(parent_frame_id="nowhere", child_frame_id="mujoco/base_link").rotation.w = 1
    f.add_message(cid, 0, msg.SerializeToString())
    f.finish(last_metadata=(RUN_END, {"status": "complete", "reason": "", "t_end_s": "0.0"}))
    return path


def mujoco_trajectories(scenario: str = "fig10", t_end: float | None = None, **runner_kw):
    """A real MuJoCo run (``diffbot_mj.simulate_scenario``) and the paper and rigid models on its grid.

    Returns ``({"mujoco", "paper", "rigid": Trajectory}, params, mjcf_xml)``.
    """
    import numpy as np

    import analytic
    import diffbot_mj
    from analytic.trajectory import Trajectory

    p = analytic.get_scenario(scenario).params(analytic.PAPER)
    mj = diffbot_mj.simulate_scenario(scenario, t_end=t_end, **runner_kw)
    dt = float(mj.meta.get("dt", 1e-3))
    out = {"mujoco": mj}
    for model in ("paper", "rigid"):
        tr = analytic.simulate_scenario(scenario, model=model, dt=dt)
        keep = tr.t <= mj.t[-1] + 1e-12
        out[model] = Trajectory(tr.data[keep], tr.columns, dict(tr.meta))
        if len(out[model].t) != len(mj.t) or not np.allclose(out[model].t, mj.t, rtol=0, atol=1e-9):
            raise ValueError(f"{model}: its grid differs from the MuJoCo run's")
    spec = diffbot_mj.build_spec(p)
    spec.compile()
    return out, p, spec.to_xml()
