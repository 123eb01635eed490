"""The TWT wake schedule as seen from the control loop: interval, phase, duration (pure).

Under Target Wake Time a command handed to the MAC outside a service period waits
for the next wake start; so the deliveries ``a_i = s_i + d_i`` (send time plus
delay) cluster at the wake starts ``phase + m * interval``, whatever the send
instants. :func:`fit_twt` takes the candidate interval whose phases
``2 pi a_i / T`` line up best (mean resultant length ``R(T)``, 1 = one point),
among the local maxima of ``R`` at or above ``coherence`` the largest interval
(every divisor ``T/m`` of the true interval lines the deliveries up as well, its
multiples do not), refined on a grid ten times finer. The phase is the earliest
delivery of the cluster (the wake start plus the shortest service time), the
duration half way from the latest send offset after the wake start that went out
at once to the next offset that waited (the window ends between the two).

What the control stream cannot tell: with sends every h and an interval that
divides h, every command sees the same point of the schedule; then the interval
is indistinguishable from its divisors and from a fixed delay (``aliased``). The
prediction for the same send timeline is right all the same.

All times [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

MIN_FIT_SAMPLES = 4
"""Fewest deliveries a fit is attempted on."""

_TIME_TOLERANCE = 1e-9  # [s] float rounding of the send offsets

REFINE_POINTS = 21
"""Points of the finer grid around the chosen candidate (one coarse step either side)."""


@dataclass(frozen=True)
class TwtFit:
    """A wake schedule that explains the deliveries.

    Attributes:
        interval: wake interval T [s].
        wake_start: a wake start near the latest delivery, on the observations' clock [s]
            (the phase of the schedule is ``wake_start mod T``).
        duration: commands sent up to this long after the wake start go out at once [s].
        coherence: mean resultant length of the deliveries modulo T, in [0, 1].
        aliased: T is a divisor h / m of the control period (chosen whenever that
            divisor lines the deliveries up to ``coherence`` as well): the interval
            cannot be told apart from its divisors (nor TWT from a fixed delay).
    """

    interval: float
    wake_start: float
    duration: float
    coherence: float
    aliased: bool

    def wait(self, send_times: FloatArray) -> FloatArray:
        """TWT wait of commands sent at ``send_times`` [s] under this schedule [s]."""
        offset = np.mod(np.asarray(send_times, dtype=float) - self.wake_start, self.interval)
        waits: FloatArray = np.where(offset <= self.duration, 0.0, self.interval - offset)
        return waits

    def next_wake(self, time: float) -> float:
        """The first wake start at or after ``time`` [s]."""
        periods = math.ceil((time - self.wake_start) / self.interval - 1e-12)
        return self.wake_start + periods * self.interval

    @property
    def phase(self) -> float:
        """The schedule's phase, ``wake_start mod interval`` [s]."""
        return self.wake_start % self.interval


def resultant_lengths(times: FloatArray, intervals: FloatArray) -> FloatArray:
    """``R(T) = |mean_i exp(2 pi i t_i / T)|`` for every candidate interval ``T`` [s]."""
    angles = (2.0 * math.pi) * np.outer(times, 1.0 / intervals)
    lengths: FloatArray = np.hypot(np.cos(angles).mean(axis=0), np.sin(angles).mean(axis=0))
    return lengths


class PhasorSums:
    """``sum_i exp(2 pi i a_i / T)`` over a changing set of arrivals, per candidate T.

    Adding or removing one arrival costs one phasor per candidate (instead of the
    whole window's); ``lengths`` is :func:`resultant_lengths` of the set. Rounding
    accumulates slowly; the monitor rebuilds the sums whenever its window restarts.
    Angles are taken from the first arrival ever added (the lengths do not depend on
    the origin; epoch clocks would cost digits).
    """

    def __init__(self, candidates: FloatArray) -> None:
        self._frequencies = (2.0 * math.pi) / np.asarray(candidates, dtype=float)
        self._sum = np.zeros(self._frequencies.size, dtype=complex)
        self._origin = math.nan
        self.count = 0

    def _phasors(self, arrivals: FloatArray) -> NDArray[np.complex128]:
        times = np.asarray(arrivals, dtype=float)
        if math.isnan(self._origin):
            self._origin = float(times[0])
        angles = np.outer(times - self._origin, self._frequencies)
        total: NDArray[np.complex128] = np.exp(1j * angles).sum(axis=0)
        return total

    def add(self, arrivals: FloatArray) -> None:
        """Arrivals [s] joining the set."""
        if len(arrivals):
            self._sum += self._phasors(arrivals)
            self.count += len(arrivals)

    def remove(self, arrivals: FloatArray) -> None:
        """Arrivals [s] leaving the set (each added before)."""
        if len(arrivals):
            self._sum -= self._phasors(arrivals)
            self.count -= len(arrivals)

    def reset(self, arrivals: FloatArray) -> None:
        """The set is exactly ``arrivals`` [s] (sums rebuilt)."""
        self._sum[:] = 0.0
        self.count = 0
        self.add(arrivals)

    def lengths(self) -> FloatArray:
        """Mean resultant length per candidate, in [0, 1] (zeros for an empty set)."""
        result: FloatArray = np.abs(self._sum) / max(1, self.count)
        return result


def candidate_intervals(low: float, high: float, step: float) -> FloatArray:
    """The grid ``low, low + step, ..., high`` of candidate wake intervals [s]."""
    count = math.floor((high - low) / step + 1e-9) + 1
    grid: FloatArray = low + step * np.arange(count, dtype=float)
    return grid


def fit_twt(
    send_times: FloatArray,
    delays: FloatArray,
    candidates: FloatArray,
    coherence: float,
    control_period: float,
    lengths: FloatArray | None = None,
) -> TwtFit | None:
    """The wake schedule of delivered commands (see the module docstring); None if none fits.

    Args:
        send_times: (n,) when each delivered command was sent [s].
        delays: (n,) its delay [s] (finite).
        candidates: increasing candidate intervals [s] (:func:`candidate_intervals`).
        coherence: least mean resultant length of a fit, in (0, 1).
        control_period: h [s] (for ``aliased``).
        lengths: ``resultant_lengths`` of the arrivals ``send_times + delays`` over
            ``candidates`` when the caller keeps them (the monitor sums the phasors
            incrementally, :class:`PhasorSums`); None: computed here.
    """
    sends = np.asarray(send_times, dtype=float)
    arrivals = sends + np.asarray(delays, dtype=float)
    if arrivals.size < MIN_FIT_SAMPLES:
        return None
    # relative to the latest delivery: the wake start found is the one near it, where an
    # error of the interval has moved it least
    origin = float(arrivals.max())
    relative = arrivals - origin
    if lengths is None:
        lengths = resultant_lengths(relative, candidates)
    padded = np.concatenate([[-1.0], lengths, [-1.0]])
    peaks = np.flatnonzero(
        (lengths >= coherence) & (lengths >= padded[:-2]) & (lengths >= padded[2:])
    )
    if peaks.size == 0:
        return None
    index = int(peaks[-1])
    step = float(candidates[1] - candidates[0]) if candidates.size > 1 else 0.0
    centre = float(candidates[index])
    fine = centre + np.linspace(-step, step, REFINE_POINTS) if step > 0.0 else np.array([centre])
    fine = fine[fine > 0.0]
    fine_lengths = resultant_lengths(relative, fine)
    best = int(np.argmax(fine_lengths))
    interval = float(fine[best])
    if 0 < best < fine.size - 1:  # the parabola through the peak and its neighbours
        left, mid, right = (float(v) for v in fine_lengths[best - 1 : best + 2])
        curvature = left - 2.0 * mid + right
        if curvature < 0.0:
            interval += 0.5 * (left - right) / curvature * float(fine[1] - fine[0])
    # a divisor h / m of the control period that lines the deliveries up as well is
    # preferred: the control stream repeats every h, so nothing tells them apart
    divisor = control_period / max(1, round(control_period / interval))
    aliased = bool(resultant_lengths(relative, np.array([divisor]))[0] >= coherence)
    if aliased:
        interval = divisor
    angles = (2.0 * math.pi / interval) * relative
    mean_angle = math.atan2(float(np.sin(angles).mean()), float(np.cos(angles).mean()))
    centre_time = mean_angle * interval / (2.0 * math.pi)
    offsets = np.mod(relative - centre_time + interval / 2.0, interval) - interval / 2.0
    wake_start = origin + centre_time + float(offsets.min())
    # commands that went out at once (delay well below the wait they would have had):
    # the schedule's duration covers their send offsets; one sent a hair before the
    # estimated wake start (the earliest delivery lags it by a service time) moves it back
    send_offsets = np.mod(sends - wake_start + interval / 2.0, interval) - interval / 2.0
    waits_if_dozing = np.mod(-send_offsets, interval)
    immediate = np.asarray(delays) < waits_if_dozing / 2.0
    duration = 0.0
    if np.any(immediate):
        earliest = float(send_offsets[immediate].min())
        if earliest < 0.0:
            wake_start += earliest
        latest = float(send_offsets[immediate].max())
        # the window ends between the latest offset that went at once and the next one
        # that waited: half way (an offset seen only at once is not put at the edge)
        waited = send_offsets[~immediate]
        beyond = waited[waited > latest]
        end = 0.5 * (latest + float(beyond.min())) if beyond.size else latest
        duration = end - min(earliest, 0.0) + _TIME_TOLERANCE
    coherence_at = float(resultant_lengths(relative, np.array([interval]))[0])
    return TwtFit(interval, wake_start, duration, coherence_at, bool(aliased))
