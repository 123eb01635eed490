"""TWT advice relative to the control timeline, from the monitor's fit (pure).

The control loop ticks at ``t0 + k h`` and hands its command to the MAC
``send_offset`` later. A command goes out at once when it arrives inside a service
period, so the advice is

* interval: ``h``, the largest interval that divides h (every command meets the
  schedule at the same point, with the fewest wake-ups); a measured divisor of h is
  not kept: the control stream cannot tell the divisors apart (``aliased``);
* wake offset: the service period starts ``margin`` before the early sends (the 5th
  percentile of the send offsets after the tick), ``(P5 - margin) mod interval``
  after each tick;
* wake duration: long enough for the late sends too, ``P95 - P5 + 2 margin`` (at
  most half the interval; a command handed over after the service period waits a
  whole interval);
* shift: how far the measured schedule must move to get there (what a station asks
  for when it renegotiates the TWT agreement), in ``[0, interval)``.

Expected figures: ``current_*`` are the monitor's predictions for the next sends
under the measured schedule; ``advised_*`` assume every command goes out at once
(wait 0) with the residual delays ``d_i - wait(s_i)`` the monitor measured (its
fitted model). The link model's own figures at the
advised point come from ``wifi_nmpc_bringup.design`` (``--from-bag``).

All times [s].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.monitor import LatencyEstimate

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TwtAdvice:
    """TWT settings for the control timeline and what they are expected to give [s]."""

    measured_interval: float
    measured_offset: float
    interval: float
    wake_offset: float
    wake_time: float
    duration: float
    shift: float
    aligned_now: bool
    current_d_bar: float
    current_delta_p99: float
    advised_d_bar: float
    advised_delta_p99: float

    def to_dict(self) -> dict[str, float | bool]:
        """Plain mapping (JSON-ready)."""
        return asdict(self)

    def describe(self) -> str:
        """One line of text."""
        ms = 1e3
        return (
            f"TWT measured: interval {ms * self.measured_interval:.1f} ms, wake start "
            f"{ms * self.measured_offset:.1f} ms after the tick; advice: interval "
            f"{ms * self.interval:.1f} ms, wake offset {ms * self.wake_offset:.2f} ms after the "
            f"tick, duration {ms * self.duration:.2f} ms (shift the schedule by "
            f"{ms * self.shift:.1f} ms); expected d_bar "
            f"{ms * self.current_d_bar:.2f} -> {ms * self.advised_d_bar:.2f} ms, delta_P99 "
            f"{ms * self.current_delta_p99:.2f} -> {ms * self.advised_delta_p99:.2f} ms"
        )


def twt_advice(
    estimate: LatencyEstimate,
    control_period: float,
    send_offsets: FloatArray,
    margin: float,
    timeline_origin: float = 0.0,
    tolerance: float = 0.002,
) -> TwtAdvice | None:
    """The advice of the module docstring; None without a fitted schedule or sends.

    Args:
        estimate: the monitor's latest estimate (its clock is the observations').
        control_period: h [s].
        send_offsets: recent sends' times after a tick of the timeline, mod h [s].
        margin: the wake start leads the early sends by this [s].
        timeline_origin: a tick instant on the estimate's clock [s]; ``wake_time`` is
            the advised wake start after it.
        tolerance: ``aligned_now`` while the commands' predicted mean wait for the
            schedule is at most this [s] (then the advice need not be acted on).
    """
    interval = estimate.twt_interval
    offsets = np.asarray(send_offsets, dtype=float)
    if not math.isfinite(interval) or offsets.size == 0:
        return None
    # the offsets are circular (mod h): unwrap them around their circular mean first
    angles = (2.0 * math.pi / control_period) * offsets
    centre = math.atan2(float(np.sin(angles).mean()), float(np.cos(angles).mean()))
    centre *= control_period / (2.0 * math.pi)
    half = control_period / 2.0
    unwrapped = np.mod(offsets - centre + half, control_period) - half + centre
    early, late = (float(v) for v in np.percentile(unwrapped, [5.0, 95.0]))
    send_offset = early
    measured_offset = (estimate.twt_wake_start - timeline_origin) % interval
    advised_interval = control_period
    wake_offset = (send_offset - margin) % advised_interval
    duration = min(late - early + 2.0 * margin, advised_interval / 2.0)
    shift = (wake_offset - measured_offset) % advised_interval
    # the commands wait for the schedule now: their predicted delay exceeds the residual
    waits_now = estimate.predicted_d_bar - estimate.residual_mean > tolerance
    return TwtAdvice(
        measured_interval=interval,
        measured_offset=measured_offset,
        interval=advised_interval,
        wake_offset=wake_offset,
        wake_time=timeline_origin + wake_offset,
        duration=duration,
        shift=shift,
        aligned_now=not waits_now,
        current_d_bar=estimate.predicted_d_bar,
        current_delta_p99=estimate.predicted_delta_p99,
        advised_d_bar=estimate.residual_mean,
        advised_delta_p99=estimate.residual_delta_p99,
    )
