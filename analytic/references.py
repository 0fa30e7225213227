"""Reference motions of the closed-loop scenarios: what the controller is asked to do.

A reference answers ``at(t) -> (x_r, y_r, alpha_r, v_r, omega_r)`` [m, m, rad, m/s, rad/s]
for point B, continuous in pose and velocity (the paths accelerate on trapezoidal
profiles, so the commanded speeds never jump). A ``velocity`` reference only has
meaning in (v_r, omega_r): the inner loop follows it without the path follower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


__all__ = ["ReferenceError", "trapezoid", "VelocityStep", "Square", "Lemniscate"]


class ReferenceError(ValueError):
    """A reference that cannot be followed as defined (named, with the allowed range)."""


def trapezoid(distance: float, v_max: float, a_max: float):
    """A rest-to-rest trapezoidal profile over ``distance`` (>= 0): its duration and the profile.

    Triangular (never reaching ``v_max``) when the distance is too short to reach it.

    Args:
        distance: the length to cover [m] (or [rad] for a turn).
        v_max: the top rate [m/s] (or [rad/s]), > 0.
        a_max: the acceleration [m/s^2] (or [rad/s^2]), > 0.

    Returns:
        (duration [s], s): ``s(tau)`` gives (distance covered, rate) at time tau [s] from the start,
        held at the ends outside [0, duration].

    Raises:
        ReferenceError: ``v_max`` or ``a_max`` not > 0.
    """
    if not (v_max > 0 and a_max > 0):
        raise ReferenceError(f"trapezoid: v_max = {v_max!r} and a_max = {a_max!r} must be > 0")
    t_a = v_max / a_max
    if distance < v_max * t_a:                      # triangular: never reaches v_max
        t_a = math.sqrt(distance / a_max)
        v_max = a_max * t_a
    t_c = (distance - v_max * t_a) / v_max if v_max > 0 else 0.0
    T = 2 * t_a + t_c

    def s(tau):
        tau = min(max(tau, 0.0), T)
        if tau < t_a:
            return 0.5 * a_max * tau * tau, a_max * tau
        if tau < t_a + t_c:
            return 0.5 * v_max * t_a + v_max * (tau - t_a), v_max
        r = T - tau
        return distance - 0.5 * a_max * r * r, a_max * r

    return T, s


@dataclass(frozen=True)
class VelocityStep:
    """Steps of (v_B, omega_B) at t = 0 from rest (the inner loop's own experiment).

    Attributes:
        v: the step of v_B [m/s].
        omega: the step of omega_B [rad/s].
        velocity_only: True: a velocity reference only (no pose to follow).
    """

    v: float = 0.0
    omega: float = 0.0
    velocity_only: bool = True

    def at(self, t: float):
        return (0.0, 0.0, 0.0, self.v, self.omega)

    def duration(self) -> float:
        return 0.0


@dataclass(frozen=True)
class Square:
    """Sides of a square driven at ``v`` (trapezoidal, acceleration ``a``), turning on the spot at the corners.

    ``a`` = 0.01 m/s^2: the rotors' inertia J, seen at the wheel (J p_G^2 / r^2 = 6250 kg), takes
    u = 0.25 of each motor at that acceleration, on top of the u_ss = 0.59 of 0.08 m/s (16a-d).

    Corners (0, 0), (side, 0), (side, side), (0, side) counter-clockwise from (0, 0) heading +x;
    the turns are +pi/2 at up to ``w`` rad/s (angular acceleration ``w_dot``); the robot stops at
    (0, 0) after the fourth side (heading +y).

    Attributes:
        side: the square's side [m].
        v: the speed along a side [m/s].
        a: the acceleration along a side [m/s^2].
        w: the top turn rate at a corner [rad/s].
        w_dot: the angular acceleration of a turn [rad/s^2].
        velocity_only: False: the pose is followed.

    Raises:
        ReferenceError: a value that is not finite and > 0.
    """

    side: float = 1.0
    v: float = 0.08
    a: float = 0.01
    w: float = 0.5
    w_dot: float = 0.25
    velocity_only: bool = False

    def __post_init__(self) -> None:
        for name in ("side", "v", "a", "w", "w_dot"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ReferenceError(f"square: {name} = {val!r} must be > 0")
        T_s, s_s = trapezoid(self.side, self.v, self.a)
        T_t, s_t = trapezoid(0.5 * math.pi, self.w, self.w_dot)
        segs = []
        corners = [(0.0, 0.0), (self.side, 0.0), (self.side, self.side), (0.0, self.side)]
        t0 = 0.0
        for k in range(4):
            segs.append(("line", t0, T_s, s_s, corners[k], 0.5 * math.pi * k))
            t0 += T_s
            if k < 3:
                segs.append(("turn", t0, T_t, s_t, corners[(k + 1) % 4], 0.5 * math.pi * k))
                t0 += T_t
        object.__setattr__(self, "_segs", tuple(segs))
        object.__setattr__(self, "_T", t0)

    def duration(self) -> float:
        return self._T

    def at(self, t: float):
        segs = self._segs
        seg = segs[-1]
        for sg in segs:
            if t < sg[1] + sg[2]:
                seg = sg
                break
        kind, t0, T, prof, (cx, cy), a0 = seg
        s, ds = prof(t - t0)
        if kind == "line":
            return (cx + s * math.cos(a0), cy + s * math.sin(a0), a0, ds, 0.0)
        return (cx, cy, a0 + s, 0.0, ds)


@dataclass(frozen=True)
class Lemniscate:
    """Gerono's lemniscate x = A sin(phi), y = A sin(phi) cos(phi), once round from (0, 0).

    phi advances at ``omega_phi`` rad/s after a linear ramp of ``ramp`` s (and back to rest
    over the same ramp at the end), so the path starts and ends at rest. The peak speed,
    at the crossing, is sqrt(2) A omega_phi.

    Attributes:
        A: the lemniscate's half width [m].
        v_peak: the peak speed at the crossing [m/s]; it sets omega_phi = v_peak / (sqrt(2) A).
        ramp: the length of the start and end ramps of phi's rate [s].
        velocity_only: False: the pose is followed.

    Raises:
        ReferenceError: a value that is not finite and > 0.
    """

    A: float = 0.5
    v_peak: float = 0.08
    #: 8 s: 0.01 m/s^2 at B, what the square uses; over a 4 s ramp the designed loop saturated 2.3 s
    #: (free duty up to 1.35, paper model) and followed to 10.5 mm instead of 6.2 mm
    ramp: float = 8.0
    velocity_only: bool = False

    def __post_init__(self) -> None:
        for name in ("A", "v_peak", "ramp"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ReferenceError(f"lemniscate: {name} = {val!r} must be > 0")
        object.__setattr__(self, "_w", self.v_peak / (math.sqrt(2.0) * self.A))
        object.__setattr__(self, "_T", 2.0 * math.pi / self._w + self.ramp)

    def duration(self) -> float:
        return self._T

    def _phase(self, t: float):
        w, R, T = self._w, self.ramp, self._T
        t = min(max(t, 0.0), T)
        if t < R:
            return 0.5 * w * t * t / R, w * t / R, w / R
        if t < T - R:
            return 0.5 * w * R + w * (t - R), w, 0.0
        r = T - t
        return 2.0 * math.pi - 0.5 * w * r * r / R, w * r / R, -w / R

    def at(self, t: float):
        ph, dph, _ = self._phase(t)
        A = self.A
        s, c = math.sin(ph), math.cos(ph)
        x, y = A * s, A * s * c
        x1, y1 = A * c, A * (c * c - s * s)               # d/dphi
        x2, y2 = -A * s, -4.0 * A * s * c                  # d2/dphi2
        n2 = x1 * x1 + y1 * y1
        a = math.atan2(y1, x1)
        return (x, y, a, math.sqrt(n2) * dph, (x1 * y2 - y1 * x2) / n2 * dph)
