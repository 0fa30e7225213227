"""The anchor: the same fit through MuJoCo's own ``mujoco.sysid`` (rollouts of the MuJoCo robot).

``mujoco.sysid`` fits parameters of an ``MjSpec`` by Gauss-Newton on rollouts of the
compiled model (``optimize``, MuJoCo's own least squares by default) and gives 95 %
half-widths from J^T J with one noise variance pooled over every residual
(``calculate_intervals``). Here it fits the MuJoCo robot itself (the native
``diffbot.dcmotor`` plugin, RK4) to a log, so that ``diffbot identify`` can be set beside
it on the same logs (``benchmarks/bench_identify_coverage.py --sysid``).

What it can reach: every parameter that is an MjSpec field. The motor and drag parameters
R, L, K, R_z, U_0, k_v, k_omega are the plugin instance's config attributes
(:func:`diffbot_mj.native.plugin_config`), which a ``Parameter`` modifier rewrites in the
spec before sysid compiles it; the plugin reads them per model (it recognises a model by its
pointer, timestep, integrator and attribute text, so a model compiled at a freed model's
address is re-read). Only these are offered (:data:`PLUGIN_PARAMS`): the inertial and geometric
ones are spread over several bodies (``robot.mass_layout``), which one sysid parameter does
not express.

The residual uses sysid's own pieces: ``weighted_diff`` then ``normalize_residual`` (each
signal divided by its RMS over the log times sqrt(n/2): a scale, not a noise level), with
``apply_bias`` adding one offset per signal when asked (the counterpart of
``identify --nuisance offsets``). The six signals are taken from the rollout's state as the
runner records them (``diffbot_mj.simulation``), at the log's sample times: sample k is the
state at t_k, the rollout's state after step k - 1 (sysid's default pairing of sensors with
times is one step later; with the state there is no ambiguity).
"""

from __future__ import annotations

import importlib.metadata
import io
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from analytic import Params, get_scenario
from analytic.identify import SIGNALS, LogData

from ..robot import build_model
from ..simulation import scenario_controls, settle

__all__ = ["PLUGIN_PARAMS", "SysidError", "SysidFit", "available", "fit"]

#: analytic.Params name -> the plugin's config attribute (what sysid can rewrite in the spec)
PLUGIN_PARAMS = {"R": "R", "L": "L", "K": "K", "R_z": "R_z", "U_0": "U0", "k_v": "k_v", "k_omega": "k_omega"}
_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


class SysidError(ValueError):
    """A request mujoco.sysid cannot serve (a parameter it cannot reach, the extra not installed)."""


def available() -> str | None:
    """None if ``mujoco.sysid.optimize`` exists, else why not (the extra's missing distributions).

    mujoco.sysid imports without its extra's dependencies but then leaves its optimiser out; which of them is
    missing is read from mujoco-core's own metadata (its ``sysid`` extra), never from sysid's private modules.

    Returns:
        None, or why the optimiser is missing.
    """
    import mujoco.sysid as sysid

    if hasattr(sysid, "optimize"):
        return None
    missing = []
    for req in importlib.metadata.requires("mujoco-core") or []:
        name, _, marker = req.partition(";")
        if "extra" in marker and "sysid" in marker:
            dist = name.split("[")[0].strip()
            try:
                importlib.metadata.distribution(dist)
            except importlib.metadata.PackageNotFoundError:
                missing.append(dist)
    return (f"mujoco.sysid has no optimizer: {', '.join(missing) or 'a dependency of its extra'} "
            f"{'is' if len(missing) == 1 else 'are'} missing (install the extra: "
            f"pip install 'mujoco-core[sysid]=={mujoco.__version__}')")


@dataclass(frozen=True)
class SysidFit:
    """One mujoco.sysid fit.

    Attributes:
        estimates: free parameter -> estimate (SI).
        interval95: free parameter -> (low, high), the estimate +- sysid's 95 % half-width.
        offsets: signal -> fitted bias (SI), empty without offsets.
        seconds: wall time of optimize plus the intervals [s].
        residual_calls: rollout batches (one per residual evaluation of the optimiser).
    """

    estimates: dict
    interval95: dict
    offsets: dict = field(default_factory=dict)
    seconds: float = 0.0
    residual_calls: int = 0


def _set_attr(spec: mujoco.MjSpec, attr: str, value: float) -> None:
    plg = spec.plugins[0]
    cfg = dict(plg.config)
    cfg[attr] = repr(float(value))
    plg.config = cfg


def _signals_from_state(m: mujoco.MjModel, state: np.ndarray, ids: dict) -> np.ndarray:
    """The six fitted signals (n, 6) from full-physics states (n, nstate), as the runner records them."""
    o_qpos, o_qvel, o_act = 1, 1 + m.nq, 1 + m.nq + m.nv
    qpos, qvel, act = state[:, o_qpos:o_qpos + m.nq], state[:, o_qvel:o_qvel + m.nv], state[:, o_act:o_act + m.na]
    q = qpos[:, 3:7] / np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    w, x, y, z = q.T
    hx, hy = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    nh = np.hypot(hx, hy)
    hx, hy = hx / nh, hy / nh
    ez = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    out = np.empty((state.shape[0], len(SIGNALS)))
    out[:, 0] = act[:, ids["actadr_L"]]
    out[:, 1] = act[:, ids["actadr_P"]]
    out[:, 2] = ids["gear_L"] * qvel[:, ids["dof_L"]]
    out[:, 3] = ids["gear_P"] * qvel[:, ids["dof_P"]]
    out[:, 4] = qvel[:, 0] * hx + qvel[:, 1] * hy
    out[:, 5] = np.einsum("ij,ij->i", ez, qvel[:, 3:6])
    return out


def fit(log: LogData, scenario, start: Params, free, *, dt: float = 1e-3, integrator: str = "rk4",
        offsets: bool = False, bounds: tuple[float, float] = (0.2, 5.0), max_iters: int = 100) -> SysidFit:
    """Fit ``free`` plugin parameters of the MuJoCo robot to ``log`` with ``mujoco.sysid``.

    Args:
        log: the log (its samples on a multiple of ``dt``, from rest at t = 0, the scenario's inputs).
        scenario: the scenario that drove the log (name or :class:`analytic.Scenario`): the rollout's inputs
            at every physics step (the log's inputs are held between its samples; they are the same).
        start: start values and every fixed parameter.
        free: names from :data:`PLUGIN_PARAMS`.
        dt: the physics step of the rollouts [s].
        integrator: as for :func:`diffbot_mj.build_model`.
        offsets: also fit one bias per signal (sysid's ``apply_bias`` on the prediction).
        bounds: each free parameter is bounded to [bounds[0], bounds[1]] x its start value.
        max_iters: the optimiser's iteration limit.

    Returns:
        A :class:`SysidFit`.

    Raises:
        SysidError: a parameter sysid cannot reach here, or the extra not installed.
    """
    why = available()
    if why:
        raise SysidError(why)
    from mujoco import sysid

    free = list(free)
    bad = [n for n in free if n not in PLUGIN_PARAMS]
    if bad or not free or len(set(free)) != len(free):
        raise SysidError(f"free = {free!r}: mujoco.sysid reaches the plugin's config attributes only, "
                         f"each once: {', '.join(PLUGIN_PARAMS)}")
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    p0 = sc.params(start)
    step = int(round(log.dt / dt))
    if step < 1 or abs(step * dt - log.dt) > 1e-9 * log.dt:
        raise SysidError(f"the log's step {log.dt!r} s is not a whole multiple of dt = {dt!r} s")
    n_steps = (log.t.size - 1) * step
    held: dict = {}

    def hook(spec):
        held["spec"] = spec

    bm = build_model(p0, dt=dt, integrator=integrator, motor="plugin", spec_hook=hook)
    spec, m = held["spec"], bm.model
    d = mujoco.MjData(m)
    settle(bm, d, sc.alpha0, 0.5)
    x0 = np.empty(mujoco.mj_stateSize(m, _STATE))
    mujoco.mj_getState(m, d, x0, _STATE)
    ids = {"actadr_L": int(m.actuator_actadr[bm.ids["act_L"]]), "actadr_P": int(m.actuator_actadr[bm.ids["act_P"]]),
           "gear_L": float(m.actuator_gear[bm.ids["act_L"], 0]), "gear_P": float(m.actuator_gear[bm.ids["act_P"], 0]),
           "dof_L": int(m.jnt_dofadr[bm.ids["jnt_L"]]), "dof_P": int(m.jnt_dofadr[bm.ids["jnt_P"]])}
    U, _ = scenario_controls(sc, n_steps, dt)
    ctrl = np.zeros((n_steps + 1, m.nu))
    ctrl[:, bm.ids["act_L"]], ctrl[:, bm.ids["act_P"]] = U[:, 0], U[:, 1]
    t_ctrl = np.arange(n_steps + 1) * dt
    ctrl_ts = sysid.TimeSeries(t_ctrl, ctrl, sysid.TimeSeries.compute_all_control_mapping(m))
    meas = sysid.TimeSeries.from_custom_map(log.t, log.y, list(SIGNALS))

    params = sysid.ParameterDict()
    for n in free:
        v = getattr(p0, n)
        params.add(sysid.Parameter(n, v, bounds[0] * v, bounds[1] * v,
                                   modifier=lambda s, prm, a=PLUGIN_PARAMS[n]: _set_attr(s, a, prm.value[0])))
    peak = np.max(np.abs(log.y), axis=0)
    if offsets:
        for k, s in enumerate(SIGNALS):
            params.add(sysid.Parameter(f"offset_{s}", 0.0, -0.1 * peak[k], 0.1 * peak[k]))
    calls = [0]

    def modify_residual(prm, pred_sensordata, measured, model, return_pred_all, state=None, **_):
        # state row j is after step j (time t_{j+1}); sample k of the log is at t_k = k * step * dt
        full = np.vstack([x0[None], state])
        assert abs(full[-1, 0] - n_steps * dt) < 1e-6 * dt, (full[-1, 0], n_steps)
        y = _signals_from_state(model, full[::step][:log.t.size], ids)
        pred = sysid.TimeSeries.from_custom_map(measured.times, y, list(SIGNALS))
        if offsets:
            for s in SIGNALS:
                pred = sysid.apply_bias(pred, s, prm[f"offset_{s}"])
        calls[0] += 1
        res = sysid.weighted_diff(predicted_data=pred.data, measured_data=measured.data)
        return sysid.normalize_residual(res, measured.data), pred, measured

    ms = sysid.ModelSequences("diffbot", spec, sc.name, x0, ctrl_ts, meas, allow_missing_sensors=True)
    residual_fn = sysid.build_residual_fn(models_sequences=[ms], modify_residual=modify_residual,
                                          resample_true=False)
    t0 = time.perf_counter()
    # the backend prints every iteration unless given a stream of its own
    opt, res = sysid.optimize(params, residual_fn, optimizer="mujoco", verbose=False, max_iters=max_iters,
                              output=io.StringIO())
    r_star, _, _ = residual_fn(res.x, opt)
    _, half = sysid.calculate_intervals(r_star, res.jac)
    seconds = time.perf_counter() - t0
    est, iv, off = {}, {}, {}
    names = opt.get_non_frozen_parameter_names()
    for k, n in enumerate(names):
        v = float(opt[n].value[0])
        if n.startswith("offset_"):
            off[n[len("offset_"):]] = v
        else:
            est[n] = v
            iv[n] = (v - float(half[k]), v + float(half[k]))
    return SysidFit(est, iv, off, seconds, calls[0])
