"""Target Wake Time schedule: wake windows of ``wake_duration`` every ``wake_interval``.

Window m covers ``[phase + m * interval, phase + m * interval + duration)``. A
packet that arrives inside a window is sent at once; one that arrives in the
doze part waits for the next window start, where every station of the shared
schedule wakes and contends together. All times [s].

Both edges of a window are taken with :data:`WINDOW_EDGE_TOLERANCE`: the
times are decimal figures held as binary floats, so an arrival that is exactly
on an edge in exact arithmetic (``k h`` with ``h`` = 0.1 s against windows
of 0.005 s every 0.105 s lands on the window end every 21st packet) computes a
hair before or after it. At the start such an arrival counts as at the start;
at the end it counts as after the window (the window is half-open), whichever
side the rounding put it on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.config import TwtConfig

WINDOW_EDGE_TOLERANCE = 1e-9
"""Arrivals within this of a window edge count as on it (float rounding; module doc) [s]."""


@dataclass(frozen=True)
class TwtWait:
    """Result of :func:`twt_wait` for an array of arrival times."""

    wait: NDArray[np.float64]
    """Time until the packet may be sent [s] (0 inside a window)."""
    at_window_start: NDArray[np.bool_]
    """True where the packet is released at a window start (it waited, or arrived there)."""
    window_start: NDArray[np.float64]
    """Start of the wake window in which the packet is sent [s]."""
    since_start: NDArray[np.float64]
    """Time from that window start to the packet's release [s] (0 if it waited; inf without TWT)."""


def twt_wait(arrival_times: ArrayLike, config: TwtConfig) -> TwtWait:
    """TWT wait of packets arriving at ``arrival_times`` [s] (vectorised)."""
    t = np.asarray(arrival_times, dtype=np.float64)
    if not config.enabled or config.wake_duration >= config.wake_interval:
        zeros = np.zeros_like(t)
        return TwtWait(zeros, np.zeros(t.shape, dtype=bool), t.copy(), np.full(t.shape, np.inf))
    interval = config.wake_interval
    rel = t - config.phase
    index = np.floor(rel / interval)
    offset = rel - index * interval
    # rounding: an arrival a hair before the next start belongs to that start
    wrap = offset > interval - WINDOW_EDGE_TOLERANCE
    index = np.where(wrap, index + 1.0, index)
    offset = np.where(wrap, 0.0, offset)
    # on the window's end (within the tolerance): after it, as in exact arithmetic
    inside = offset < config.wake_duration - WINDOW_EDGE_TOLERANCE
    start = config.phase + index * interval
    wait = np.where(inside, 0.0, interval - offset)
    window_start = np.where(inside, start, start + interval)
    at_start = ~inside | (offset <= WINDOW_EDGE_TOLERANCE)
    since = np.where(at_start, 0.0, offset)
    return TwtWait(wait, at_start, window_start, since)


def twt_wait_scalar(arrival_time: float, config: TwtConfig) -> tuple[float, float]:
    """``(wait, since_start)`` [s] of one packet: :func:`twt_wait` on a Python float.

    The same floating-point operations as the vectorised form, so the same
    results bit for bit (the scheduler's per-packet path).
    """
    if not config.enabled or config.wake_duration >= config.wake_interval:
        return 0.0, math.inf
    interval = config.wake_interval
    rel = arrival_time - config.phase
    if not math.isfinite(rel):  # as the vectorised form does with it
        wait = twt_wait(np.array([arrival_time]), config)
        return float(wait.wait[0]), float(wait.since_start[0])
    index = float(math.floor(rel / interval))
    offset = rel - index * interval
    # rounding: an arrival a hair before the next start belongs to that start
    if offset > interval - WINDOW_EDGE_TOLERANCE:
        offset = 0.0
    if offset < config.wake_duration - WINDOW_EDGE_TOLERANCE:
        return 0.0, (0.0 if offset <= WINDOW_EDGE_TOLERANCE else offset)
    return interval - offset, 0.0


def twt_wait_cdf(wait: ArrayLike, config: TwtConfig) -> NDArray[np.float64]:
    """Closed-form CDF of the TWT wait [s] for an arrival phase uniform over the interval.

    This is the law of a non-harmonic interval: P(W = 0) = duration / interval
    and W is uniform on (0, interval - duration] otherwise.
    """
    w = np.asarray(wait, dtype=np.float64)
    interval, duration = config.wake_interval, config.wake_duration
    cdf = (duration + np.clip(w, 0.0, interval - duration)) / interval
    return np.where(w < 0.0, 0.0, cdf)
