"""A discrete controller designed on the paper's reduced model (16)-(18), and its linear predictions.

Inner loop (velocity): the reduced model dx/dt = A x + B u, y = C x (eq. 18,
x = i_L, i_P, omega_L, omega_P, y = v_B, omega_B) is discretised exactly for a
zero-order hold of period ``T_s`` (:func:`zoh`: Ad = e^{A T_s}, Bd = int_0^T_s
e^{A s} ds B) and augmented with the integrals of the velocity errors,
z_{k+1} = z_k + T_s (r_k - C x_k). A discrete LQR (:func:`dlqr`) on the
augmented state gives u_k = -K_x x_k - K_z z_k; optionally the model's steady
state is fed forward (u_k = u_ss(r) - K_x (x_k - x_ss(r)) - K_z z_k), which
makes a slowly varying reference a near-steady state of the loop. The robot
measures the whole state x: both motor currents and both wheel speeds. Each
duty is clipped to |u| <= 1 (what a motor driver does, channel by channel) and
both integrators stop while any channel saturates (conditional integration:
the anti-windup).

Outer loop (path): a Kanayama-type tracking law on the pose kinematics (9),
with the heading term independent of the reference speed so that turning on
the spot (v_r = 0) is still corrected::

    e_x =  cos a (x_r - x) + sin a (y_r - y)      (along the heading)
    e_y = -sin a (x_r - x) + cos a (y_r - y)      (to the left)
    e_a = wrap(a_r - a)
    v = v_r cos e_a + k_x e_x
    w = w_r + k_y v_r e_y + k_a sin e_a

The pose it steers by is odometry of the wheels' motor angles, as a real robot
has it. The loops as they run, sample by sample: :mod:`analytic.controllers`.

Predictions of the linear model (:class:`Design`): closed-loop eigenvalues,
the step responses of v_B and omega_B between and at the samples (rise time
10-90 %, overshoot, 2 % settling time), gain and phase margins at the plant
input with one loop broken at a time (the other closed), and the largest step
the loop follows without saturating.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm, solve_discrete_are
from scipy.optimize import brentq

from .linear import reduced_state_space
from .params import Params


__all__ = ["ControlError", "Weights", "zoh", "dlqr", "StepMetrics", "step_metrics", "Margin", "scalar_margins",
           "Design", "design", "check_sample_period"]


class ControlError(ValueError):
    """A controller setting that cannot work (named, with the allowed range)."""


def check_sample_period(T_s: float, dt: float) -> int:
    """The number of simulation steps per controller sample (``T_s`` a whole multiple of ``dt``).

    Args:
        T_s: the controller's sample period [s].
        dt: the simulation step [s].

    Returns:
        T_s / dt, an integer >= 1.

    Raises:
        ControlError: naming T_s, dt and the nearest valid values.
    """
    if not (math.isfinite(T_s) and T_s > 0):
        raise ControlError(f"parameter T_s = {T_s!r} s must be > 0 s")
    n = round(T_s / dt)
    if n < 1 or abs(n * dt - T_s) > 1e-9 * T_s:
        lo, hi = max(1, math.floor(T_s / dt)) * dt, max(1, math.ceil(T_s / dt)) * dt
        raise ControlError(f"parameter T_s = {T_s!r} s is not a whole multiple of the run's dt = {dt!r} s "
                           f"(allowed: n * dt, n >= 1; nearest: {lo:.6g} s or {hi:.6g} s)")
    return int(n)


@dataclass(frozen=True)
class Weights:
    """LQR weights, normalised by the design's step sizes.

    J = sum q_y |S y|^2 + q_z |S z / 1 s|^2 + r |u|^2 with S = diag(1 / v_scale, 1 / w_scale):
    a v_B error of ``v_scale`` costs as much as an omega_B error of ``w_scale``.
    The defaults were chosen (docs/control.md) so that the design's steps (0.05 m/s,
    0.5 rad/s) stay below |u| = 1 with no overshoot to speak of.

    Attributes:
        q_y: weight of the normalised velocity error S y [1].
        q_z: weight of the normalised integrated velocity error S z / 1 s [1].
        r: weight of the duty u [1].
        v_scale: the v_B error that counts as one unit [m/s].
        w_scale: the omega_B error that counts as one unit [rad/s].

    Raises:
        ControlError: a weight that is not a finite number > 0.
    """

    q_y: float = 10.0
    q_z: float = 10.0
    r: float = 1.0
    v_scale: float = 0.05
    w_scale: float = 0.5

    def __post_init__(self) -> None:
        for name in ("q_y", "q_z", "r", "v_scale", "w_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ControlError(f"controller weight {name} = {v!r} must be a finite number > 0")


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: (Ad, Bd) = (e^{A T}, int_0^T e^{A s} ds B) (Van Loan block).

    Args:
        A: (n, n) continuous system matrix.
        B: (n, m) continuous input matrix.
        T: the hold period [s].

    Returns:
        (Ad (n, n), Bd (n, m)).
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * T
    M[:n, n:] = B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: K (m, n) minimising sum x'Qx + u'Ru for x+ = A x + B u, u = -K x; and the Riccati P.

    Args:
        A: (n, n) discrete system matrix.
        B: (n, m) discrete input matrix.
        Q: (n, n) state weight.
        R: (m, m) input weight.

    Returns:
        (K (m, n), P (n, n)): the gain and the solution of the discrete algebraic Riccati equation.
    """
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


@dataclass(frozen=True)
class StepMetrics:
    """Step-response figures of one signal (rising from its start to the final value).

    Attributes:
        rise: 10 % -> 90 % time [s] (crossings interpolated linearly between samples).
        overshoot: (peak - final) / |final - start| [1], 0 if it never passes the final value.
        settling: the last time the signal is outside +-2 % of the step around the final value [s].
        peak: the extreme value reached [signal unit].
    """

    rise: float
    overshoot: float
    settling: float
    peak: float

    def as_dict(self) -> dict[str, float]:
        return {"rise": self.rise, "overshoot": self.overshoot, "settling": self.settling, "peak": self.peak}


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    k = int(np.argmax(y >= level))
    if y[k] < level:
        return math.nan
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]))


def step_metrics(t: np.ndarray, y: np.ndarray, final: float, start: float = 0.0, band: float = 0.02) -> StepMetrics:
    """Rise (10-90 %), overshoot and settling time (``band`` of the step) of ``y`` (n,) on times ``t`` (n,).

    Args:
        t: (n,) sample times [s].
        y: (n,) the signal.
        final: the value the step goes to [signal unit].
        start: the value it starts from [signal unit].
        band: the settling band, a fraction of the step (0.02: +-2 %).

    Returns:
        The step's figures; settling is NaN when the signal is still outside the band at the end,
        and rise is NaN when it never reaches 90 %.

    Raises:
        ControlError: ``final`` equals ``start`` (a zero step).
    """
    step = final - start
    if step == 0:
        raise ControlError("step_metrics: the step is zero")
    s = (np.asarray(y, float) - start) / step          # normalised: 0 -> 1
    rise = _crossing(t, s, 0.9) - _crossing(t, s, 0.1)
    over = max(0.0, float(np.max(s)) - 1.0)
    out = np.nonzero(np.abs(s - 1.0) > band)[0]
    if out.size == 0:
        settling = float(t[0])
    elif out[-1] == len(s) - 1:
        settling = math.nan                            # not settled by the end
    else:
        k = int(out[-1])                               # last sample outside; interpolate the band's crossing
        e0, e1 = abs(s[k] - 1.0), abs(s[k + 1] - 1.0)
        settling = float(t[k] + (e0 - band) / (e0 - e1) * (t[k + 1] - t[k]))
    peak = float(start + step * (1.0 + over)) if over > 0 else float(final)
    return StepMetrics(float(rise), over, settling, peak)


@dataclass(frozen=True)
class Margin:
    """Classical margins of a scalar discrete loop L(e^{j w T}).

    Attributes:
        gain_margin: the factor the loop gain may grow before instability (phase crossover
            nearest above 1; inf if none) [1].
        gain_margin_low: the factor it may shrink (a crossover below 1; 0 if none) [1].
        phase_margin: 180 deg + arg L at |L| = 1 (the smallest, over all crossings) [deg].
        w_gain, w_phase: the frequencies of those crossings [rad/s].
    """

    gain_margin: float
    gain_margin_low: float
    phase_margin: float
    w_gain: float | None
    w_phase: float | None

    def as_dict(self) -> dict:
        return {"gain_margin": self.gain_margin, "gain_margin_db": 20 * math.log10(self.gain_margin)
                if math.isfinite(self.gain_margin) else math.inf, "gain_margin_low": self.gain_margin_low,
                "phase_margin_deg": self.phase_margin, "w_phase_crossover": self.w_gain,
                "w_gain_crossover": self.w_phase}


def scalar_margins(L, T: float, n: int = 1500) -> Margin:
    """Gain and phase margins of a scalar discrete loop ``L(z)`` (callable on complex z) sampled at ``T``.

    Frequencies from 1e-4 rad/s to the Nyquist frequency pi/T, log-spaced; each crossing is refined
    by Brent's method on the imaginary part (phase crossover) or on |L| - 1 (gain crossover).

    Args:
        L: the loop transfer function, a callable of complex z returning a complex number.
        T: the sample period [s].
        n: the number of log-spaced frequencies scanned.

    Returns:
        The margins and their crossover frequencies (inf, 0 or None where there is no crossing).
    """
    w = np.concatenate([np.logspace(-4, math.log10(math.pi / T), n)[:-1], [math.pi / T]])
    Lw = np.array([L(np.exp(1j * x * T)) for x in w])
    gms_hi, gms_lo, pms = [], [], []
    wg = wp = None
    im = Lw.imag
    for k in range(len(w) - 1):
        a, b = im[k], im[k + 1]
        if a == 0 or a * b < 0:
            x = w[k] if a == 0 else brentq(lambda s: L(np.exp(1j * s * T)).imag, w[k], w[k + 1], xtol=1e-14)
            val = L(np.exp(1j * x * T))
            if val.real < 0:                        # a crossing of the negative real axis
                g = 1.0 / abs(val.real)
                (gms_hi if g > 1 else gms_lo).append((g, x))
    if im[-1] == 0 or abs(im[-1]) < 1e-12 * abs(Lw[-1]):
        val = Lw[-1]
        if val.real < 0:
            g = 1.0 / abs(val.real)
            (gms_hi if g > 1 else gms_lo).append((g, float(w[-1])))
    mag = np.abs(Lw) - 1.0
    for k in range(len(w) - 1):
        if mag[k] * mag[k + 1] < 0:
            x = brentq(lambda s: abs(L(np.exp(1j * s * T))) - 1.0, w[k], w[k + 1], xtol=1e-14)
            ph = math.degrees(np.angle(L(np.exp(1j * x * T))))
            pms.append((180.0 + ph if ph < 0 else 180.0 - ph, x))
    gm = min(gms_hi) if gms_hi else (math.inf, None)
    gl = max(gms_lo) if gms_lo else (0.0, None)
    pm = min(pms) if pms else (math.inf, None)
    wg = gm[1]
    wp = pm[1]
    return Margin(float(gm[0]), float(gl[0]), float(pm[0]), wg, wp)


@dataclass(frozen=True)
class Design:
    """The discrete velocity controller designed on (16)-(18), and its linear predictions.

    Attributes:
        params: the parameters it was designed on.
        T_s: sample period [s].
        weights: the LQR weights.
        A, B, C: the continuous reduced model (eq. 18).
        Ad, Bd: its exact ZOH discretisation at T_s.
        Aa, Ba: (6, 6), (6, 2) the discrete model augmented with the integrals z of the velocity errors.
        Q, R: (6, 6), (2, 2) the LQR's state and input weight matrices (from ``weights``).
        K: (2, 6) gains on the augmented state (x, z); K_x = K[:, :4], K_z = K[:, 4:].
        P: the Riccati solution of the augmented problem.
        G: (2, 2) DC gain y_ss = G u_ss.
    """

    params: Params
    T_s: float
    weights: Weights
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Aa: np.ndarray
    Ba: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    P: np.ndarray
    G: np.ndarray = field(repr=False)

    @property
    def K_x(self) -> np.ndarray:
        return self.K[:, :4]

    @property
    def K_z(self) -> np.ndarray:
        return self.K[:, 4:]

    def closed_loop(self) -> np.ndarray:
        """(6, 6) matrix of the sampled closed loop, augmented state (x, z), r = 0."""
        return self.Aa - self.Ba @ self.K

    def eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues (z-plane), sorted by magnitude, largest first."""
        ev = np.linalg.eigvals(self.closed_loop())
        return ev[np.argsort(-np.abs(ev))]

    def steady(self, r) -> tuple[np.ndarray, np.ndarray]:
        """(u_ss (2,), x_ss (4,)) of the model for the output r = (v_B, omega_B)."""
        u = np.linalg.solve(self.G, np.asarray(r, float))
        return u, np.linalg.solve(-self.A, self.B @ u)

    def loop_transfer(self, z: complex) -> np.ndarray:
        """Return ratio at the plant input, (2, 2): L(z) = (K_x - K_z T_s C / (z - 1)) (zI - Ad)^-1 Bd."""
        Pz = np.linalg.solve(z * np.eye(4) - self.Ad, self.Bd)
        return (self.K_x - self.K_z @ self.C * (self.T_s / (z - 1.0))) @ Pz

    def input_loop(self, i: int):
        """The scalar loop at input ``i`` (0: u_L, 1: u_P) broken, the other closed."""
        j = 1 - i

        def L(z):
            M = self.loop_transfer(z)
            return M[i, i] - M[i, j] * M[j, i] / (1.0 + M[j, j])

        return L

    def margins(self) -> dict[str, Margin]:
        """Loop-at-a-time margins at the plant input (u_L broken with u_P closed, and vice versa)."""
        return {name: scalar_margins(self.input_loop(i), self.T_s) for i, name in enumerate(("u_L", "u_P"))}

    def step_response(self, r, t_end: float, dt: float, feedforward: bool = False):
        """The linear closed loop's response to the step r = (v_B, omega_B) at t = 0 from rest.

        Returns (t (n+1,), y (n+1, 2), u (n+1, 2)) on the grid of ``dt`` (a divisor of T_s): the exact
        intersample response of the ZOH (no saturation).
        """
        sub = check_sample_period(self.T_s, dt)
        Ph, Gh = zoh(self.A, self.B, dt)
        # the flow over j = 0 .. sub-1 steps within a sample, stacked: one product per sample
        P = np.empty((sub, 4, 4))
        G = np.empty((sub, 4, 2))
        P[0], G[0] = np.eye(4), np.zeros((4, 2))
        for j in range(1, sub):
            P[j], G[j] = Ph @ P[j - 1], Ph @ G[j - 1] + Gh
        r = np.asarray(r, float)
        u_ss, x_ss = self.steady(r)
        n = int(round(t_end / dt))
        x, zi = np.zeros(4), np.zeros(2)
        X, U = np.empty((n + sub, 4)), np.empty((n + sub, 2))
        ff = (u_ss + self.K_x @ x_ss) if feedforward else np.zeros(2)
        for k in range(0, n + 1, sub):
            u = -self.K_x @ x - self.K_z @ zi + ff
            zi = zi + self.T_s * (r - self.C @ x)
            X[k:k + sub] = P @ x + G @ u
            U[k:k + sub] = u
            x = self.Ad @ x + self.Bd @ u
        return np.arange(n + 1) * dt, X[:n + 1] @ self.C.T, U[:n + 1]

    def predictions(self, v_step: float = 0.05, w_step: float = 0.5, t_end: float = 10.0, dt: float = 1e-3) -> dict:
        """What the linear model predicts, JSON-ready: eigenvalues, margins, step metrics, saturation limits."""
        ev = self.eigenvalues()
        out = {"T_s": self.T_s, "weights": self.weights.__dict__ | {},
               "eigenvalues_z": [[float(e.real), float(e.imag)] for e in ev],
               "spectral_radius": float(np.max(np.abs(ev))),
               "eigenvalues_s": [[float(c.real), float(c.imag)] for c in np.log(ev.astype(complex)) / self.T_s],
               "margins": {k: m.as_dict() for k, m in self.margins().items()},
               "margin_kind": "loop at a time at the plant input (one input broken, the other loop closed)",
               "steps": {}}
        for name, r, j in (("v_B", (v_step, 0.0), 0), ("omega_B", (0.0, w_step), 1)):
            t, Y, U = self.step_response(r, t_end, dt)
            m = step_metrics(t, Y[:, j], r[j])
            peak_u = float(np.max(np.abs(U)))
            out["steps"][name] = {"step": r[j], **m.as_dict(), "peak_u": peak_u,
                                  "largest_step_unsaturated": abs(r[j]) / peak_u,
                                  "cross_coupling_peak": float(np.max(np.abs(Y[:, 1 - j])))}
        return out


def design(p: Params, T_s: float | None = None, weights: Weights = Weights()) -> Design:
    """Design the velocity controller on the reduced model (16)-(18) of ``p`` at ``T_s`` (default p.T_s).

    Args:
        p: the parameters (the reduced model is built from them).
        T_s: the sample period [s]; None: ``p.T_s``.
        weights: the LQR weights.

    Returns:
        The design: the models, the augmented LQR gains and the DC gain.

    Raises:
        ControlError: a sample period that is not > 0.
    """
    T = p.T_s if T_s is None else float(T_s)
    check_sample_period(T, T)
    ss = reduced_state_space(p)
    A, B, C = ss.A, ss.B, ss.C
    Ad, Bd = zoh(A, B, T)
    Aa = np.block([[Ad, np.zeros((4, 2))], [-T * C, np.eye(2)]])
    Ba = np.vstack([Bd, np.zeros((2, 2))])
    S = np.diag([1.0 / weights.v_scale, 1.0 / weights.w_scale])
    Q = np.zeros((6, 6))
    Q[:4, :4] = weights.q_y * C.T @ S @ S @ C
    Q[4:, 4:] = weights.q_z * S @ S
    R = weights.r * np.eye(2)
    K, P = dlqr(Aa, Ba, Q, R)
    G = -C @ np.linalg.solve(A, B)
    return Design(p, T, weights, A, B, C, Ad, Bd, Aa, Ba, Q, R, K, P, G)


