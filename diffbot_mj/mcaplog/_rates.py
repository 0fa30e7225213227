"""How often a run log writes each kind of message, and which samples those are: the rates (:class:`Rates`), put on
the run's sample grid (:func:`on_sample_grid`), and the samples each kind takes as a run streams in
(:class:`SampleClock`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


__all__ = ["Rates", "on_sample_grid", "SampleClock"]


@dataclass(frozen=True)
class Rates:
    """How often each kind of message is written, in simulated time.

    Attributes:
        plot_hz: numeric channels; None: every sample given to the logger.
        tf_hz: /tf (and so the 3D motion; Foxglove interpolates between transforms); None:
            every sample. 50 Hz: at 100 Hz /tf was 1.6 of fig10's 15 MB (zstd).
        trace_hz: trace samples and /scene/traces_tail updates.
        trace_full_period_s: period of the complete /scene/traces republication (after a
            seek, Foxglove shows the last complete trace plus the last tail). Measured on
            run-all's three logs: 2 s 23.9 MB, 5 s 22.3, 10 s 22.2, 20 s 23.0, 40 s 24.8 (a
            complete trace grows with the run, a tail with the period).
    """

    plot_hz: float | None = 200.0
    tf_hz: float | None = 50.0
    trace_hz: float = 10.0
    trace_full_period_s: float = 10.0


def _period_ns(hz: float | None) -> int | None:
    if hz is None:
        return None
    if not hz > 0:
        raise ValueError(f"rate {hz!r} Hz: must be > 0 (or None for every sample)")
    return max(1, int(round(1e9 / hz)))


def on_sample_grid(rates: Rates, dt: float | None) -> Rates:
    """``rates`` with the plot and /tf rates on the run's sample grid.

    Each period a whole number of samples (the most samples within the period, at least one: the rule of the CSV's
    default stride), so that the messages of a channel are evenly spaced. At dt = 2 ms a 5 ms plot period picked
    samples 6 and 4 ms apart in turn, and a log read back (``diffbot identify``) was not uniform. Unchanged without
    ``dt``, or where a period is already a whole number of samples (200 Hz and 50 Hz at dt = 1 ms).

    Args:
        rates: the log's rates.
        dt: the run's sample step [s]; None (or not a finite number > 0): ``rates`` unchanged.

    Returns:
        The rates.
    """
    if dt is None or not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        return rates

    def snap(hz: float | None) -> float | None:
        if hz is None:
            return None
        k = max(1, int(math.floor(1.0 / (hz * dt) + 1e-9)))
        on_grid = 1.0 / (k * dt)
        return hz if abs(on_grid - hz) <= 1e-9 * hz else on_grid

    return replace(rates, plot_hz=snap(rates.plot_hz), tf_hz=snap(rates.tf_hz))


def _ticks(t_ns: np.ndarray, period: int | None, last_tick: int) -> tuple[np.ndarray, int]:
    """Rows that are the first at or after a multiple of ``period`` (all rows if None)."""
    if period is None:
        return np.ones(len(t_ns), dtype=bool), last_tick
    tick = t_ns // period
    prev = np.concatenate([[last_tick], tick[:-1]])
    return tick != prev, int(tick[-1])


class SampleClock:
    """Which samples each kind of message takes: the first at or after each multiple of its period, counted
    across calls (however the samples are batched).

    Args:
        rates: the run's rates, already on its sample grid (:func:`on_sample_grid`).
        dt: the run's sample step [s]; None: unknown.

    Attributes:
        full_period_ns: period of the complete /scene/traces republication [ns].

    Raises:
        ValueError: a rate that is not > 0.
    """

    def __init__(self, rates: Rates, dt: float | None) -> None:
        self._p_plot = _period_ns(rates.plot_hz)
        self._p_tf = _period_ns(rates.tf_hz)
        self._p_trace = _period_ns(rates.trace_hz)
        self.full_period_ns = max(1, int(round(rates.trace_full_period_s * 1e9)))
        # ticks counted from half a sample on: a sample a nanosecond early (simulated time summed step by step)
        # stays in its period
        self._half_ns = 0 if dt is None or not dt > 0 else int(round(dt * 1e9 / 2))
        self._tick = {"plot": -1, "tf": -1, "trace": -1}

    def select(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples that the numeric channels, /tf and the traces take.

        Args:
            t_ns: (n,) int64 log times [ns], not decreasing, after those of earlier calls.

        Returns:
            ``(plot, tf, trace)``: three (n,) bool masks.
        """
        t_tick = t_ns + self._half_ns
        plot_sel, self._tick["plot"] = _ticks(t_tick, self._p_plot, self._tick["plot"])
        tf_sel, self._tick["tf"] = _ticks(t_tick, self._p_tf, self._tick["tf"])
        tr_sel, self._tick["trace"] = _ticks(t_tick, self._p_trace, self._tick["trace"])
        return plot_sel, tf_sel, tr_sel
