"""Control inputs u_L(t), u_P(t) (dimensionless duty; motor x gets u_x * U_0 volts).

Every input answers ``u(t)`` for scalar or array ``t`` [s] and tells where it is
discontinuous (``breakpoints``), so that the solvers can restart there: the
exact zero-order-hold path needs the input constant between breakpoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


__all__ = ["InputError", "Constant", "PulseTrain", "Samples", "Function", "Input", "as_input", "segments", "PRBS_TAPS", "prbs_bits", "prbs"]


class InputError(ValueError):
    """An input definition is invalid."""


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise InputError(f"{name} = {value!r} is not finite")


@dataclass(frozen=True)
class Constant:
    """u(t) = value for all t.

    Attributes:
        value: the duty (dimensionless; the motor gets value * U_0 volts); must be finite.
    """

    value: float

    def __post_init__(self) -> None:
        _check_finite("Constant.value", self.value)

    def __call__(self, t):
        return np.full(np.shape(t), float(self.value)) if np.ndim(t) else float(self.value)

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        return np.empty(0)

    @property
    def piecewise_constant(self) -> bool:
        return True


@dataclass(frozen=True)
class PulseTrain:
    """Rectangular pulses: ``high`` for the first ``duty*period`` of each period, else ``low``.

    ``phase`` [s] shifts the train: the first rising edge is at t = phase (mod period).
    The paper's Fig. 10 uses amplitude 0.3 (3 V) with period 20 s and 0.4 with 40 s,
    50 % duty, high from t = 0.

    Attributes:
        amplitude: the ``high`` duty of each pulse (dimensionless).
        period: the pulses' period [s], > 0.
        duty: the fraction of each period at ``amplitude``, in [0, 1].
        phase: the shift of the train [s]: the first rising edge is at t = phase (mod period).
        low: the duty between pulses (dimensionless).
    """

    amplitude: float
    period: float
    duty: float = 0.5
    phase: float = 0.0
    low: float = 0.0

    def __post_init__(self) -> None:
        for n in ("amplitude", "period", "duty", "phase", "low"):
            _check_finite(f"PulseTrain.{n}", getattr(self, n))
        if not self.period > 0:
            raise InputError(f"PulseTrain.period = {self.period!r} s must be > 0 s")
        if not 0.0 <= self.duty <= 1.0:
            raise InputError(f"PulseTrain.duty = {self.duty!r} must be in [0, 1]")

    def __call__(self, t):
        tau = np.mod(np.asarray(t, dtype=float) - self.phase, self.period)
        # A tiny tolerance so that a sample exactly on an edge (up to roundoff of
        # t = k*dt) belongs to the segment that starts there.
        tol = 1e-12 * self.period
        on = tau < self.duty * self.period - tol
        on |= tau > self.period - tol
        out = np.where(on, self.amplitude, self.low)
        return out if np.ndim(t) else float(out)

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        edges = []
        k0 = math.floor((t0 - self.phase) / self.period) - 1
        k = k0
        while True:
            start = self.phase + k * self.period
            if start > t1:
                break
            for e in (start, start + self.duty * self.period):
                if t0 < e < t1:
                    edges.append(e)
            k += 1
        return np.unique(np.asarray(edges, dtype=float))

    @property
    def piecewise_constant(self) -> bool:
        return True


@dataclass(frozen=True)
class Samples:
    """Piecewise-constant samples: u(t) = values[k] for times[k] <= t < times[k+1].

    Before ``times[0]`` the input is ``values[0]``; after the last time it holds.
    Args:
        times: (n,) strictly increasing [s].
        values: (n,) duty values.
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float).reshape(-1)
        v = np.asarray(self.values, dtype=float).reshape(-1)
        if t.shape != v.shape or t.size == 0:
            raise InputError(f"Samples: times {t.shape} and values {v.shape} must have the same non-zero length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise InputError("Samples: times and values must be finite")
        if np.any(np.diff(t) <= 0):
            raise InputError("Samples: times must be strictly increasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    def __call__(self, t):
        idx = np.searchsorted(self.times, np.asarray(t, dtype=float) + 1e-12, side="right") - 1
        out = self.values[np.clip(idx, 0, self.values.size - 1)]
        return out if np.ndim(t) else float(out)

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        tt = self.times[1:][np.diff(self.values) != 0]
        return tt[(tt > t0) & (tt < t1)]

    @property
    def piecewise_constant(self) -> bool:
        return True


@dataclass(frozen=True)
class Function:
    """Any callable u(t); treated as continuous (solved with an adaptive ODE solver).

    Attributes:
        fn: ``u(t)``: a time [s] to a duty (dimensionless), called with one float at a time.
        breaks: times [s] where ``fn`` is discontinuous, so the solvers restart there (default: none).
    """

    fn: Callable[[float], float]
    breaks: tuple[float, ...] = field(default=())

    def __call__(self, t):
        if np.ndim(t):
            return np.array([float(self.fn(float(x))) for x in np.asarray(t).ravel()]).reshape(np.shape(t))
        return float(self.fn(float(t)))

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        b = np.asarray(self.breaks, dtype=float)
        return b[(b > t0) & (b < t1)]

    @property
    def piecewise_constant(self) -> bool:
        return False


Input = Constant | PulseTrain | Samples | Function


def as_input(u) -> Input:
    """Numbers become :class:`Constant`, callables :class:`Function`.

    Args:
        u: a number (a constant duty), an input object (returned as it is) or a callable of time [s].

    Returns:
        The input.

    Raises:
        InputError: anything else (a bool included).
    """
    if isinstance(u, (Constant, PulseTrain, Samples, Function)):
        return u
    if isinstance(u, (int, float)) and not isinstance(u, bool):
        return Constant(float(u))
    if callable(u):
        return Function(u)
    raise InputError(f"cannot use {u!r} as an input: give a number, an input object or a callable")


def segments(inputs: tuple[Input, Input], t0: float, t1: float) -> np.ndarray:
    """Sorted times t0 < b_1 < ... < t1 between which both inputs are smooth.

    Args:
        inputs: (u_L, u_P).
        t0: the interval's start [s].
        t1: its end [s].

    Returns:
        The unique times [s], t0 and t1 included, with both inputs' breakpoints between.
    """
    b = np.concatenate([inputs[0].breakpoints(t0, t1), inputs[1].breakpoints(t0, t1)])
    return np.unique(np.concatenate([[t0], b, [t1]]))


#: Feedback taps of a maximal-length Fibonacci shift register by order (x^n + x^a + ... + 1): period 2^n - 1.
PRBS_TAPS: dict[int, tuple[int, ...]] = {5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5),
                                         10: (10, 7), 11: (11, 9)}


def prbs_bits(order: int, seed: int = 1) -> np.ndarray:
    """One period (2^order - 1,) of the maximal-length binary sequence of :data:`PRBS_TAPS` [order], as 0/1.

    Args:
        order: register length, a key of :data:`PRBS_TAPS`.
        seed: the register's start state, 1 .. 2^order - 1 (another seed is the same sequence shifted).

    Returns:
        (2^order - 1,) the bits, as floats 0.0 / 1.0.

    Raises:
        InputError: an unknown order or a seed out of range.
    """
    if order not in PRBS_TAPS:
        raise InputError(f"prbs order = {order!r}: allowed {', '.join(map(str, PRBS_TAPS))}")
    if not (isinstance(seed, int) and 1 <= seed < 2**order):
        raise InputError(f"prbs seed = {seed!r}: the register's start state, allowed 1 .. {2**order - 1}")
    state, out = seed, []
    for _ in range(2**order - 1):
        out.append(state & 1)
        fb = 0
        for tap in PRBS_TAPS[order]:
            fb ^= (state >> (order - tap)) & 1
        state = (state >> 1) | (fb << (order - 1))
    return np.asarray(out, dtype=float)


def prbs(order: int, bit_time: float, low: float, high: float, seed: int = 1) -> Samples:
    """A pseudo-random binary input: one period of :func:`prbs_bits`, each bit held ``bit_time`` [s].

    A 0 bit gives ``low``, a 1 bit ``high`` (duty); it holds its last bit after the period,
    (2^order - 1) * bit_time.

    Args:
        order: register length, a key of :data:`PRBS_TAPS`.
        bit_time: how long each bit is held [s], > 0.
        low: the duty of a 0 bit [1].
        high: the duty of a 1 bit [1].
        seed: the register's start state, 1 .. 2^order - 1.

    Returns:
        The input as samples: one per bit, starting at t = 0.

    Raises:
        InputError: a bit time that is not > 0, a non-finite value, an unknown order or a bad seed.
    """
    _check_finite("prbs bit_time", bit_time)
    if not bit_time > 0:
        raise InputError(f"prbs bit_time = {bit_time!r} s must be > 0 s")
    for n, v in (("low", low), ("high", high)):
        _check_finite(f"prbs {n}", v)
    bits = prbs_bits(order, seed)
    return Samples(np.arange(bits.size) * float(bit_time), np.where(bits > 0, float(high), float(low)))
