"""Retuning the wireless-aware controller's link timing from the latency monitor (pure).

    retuner = WirelessRetuner(controller)           # variant wireless_aware
    adapter = TimingAdapter(config, retuner.current_timing())
    timing = adapter.step(now, estimate, next_sends)   # None: nothing to change
    if timing is not None and retuner.retune_timing(timing):
        adapter.adopted(timing)

The wireless-aware controller predicts each plan's effect time from the TWT
schedule and the mean service time in ``controller.timing``
(:mod:`wifi_mpc_controller.timing`), and sizes its residual tube from the spread of
the service time (``service_spread``, the ``residual`` rule of
:mod:`wifi_mpc_controller.margins`). The monitor measures all three: the fitted
schedule (``twt_interval``, ``twt_wake_start``, ``twt_duration``), and the delays
less their fitted TWT wait (``residual_mean``, ``residual_delta_p99``: the error the
effect-time prediction is left with under that schedule). :class:`TimingAdapter`
follows them with

* the schedule: adopted as fitted (a schedule has no meaningful intermediate values)
  when, on the control timeline's next sends, its release times differ from those of
  the schedule in use by more than ``hysteresis_abs`` (the hysteresis: a refit that
  predicts the same releases changes nothing); the anchor ``phase`` is the fitted wake
  start near the latest delivery, so an error of the interval does not accumulate
  from t = 0;
* the service figures: as :class:`~wifi_mpc_controller.adaptation.LatencyAdapter`
  does the delay figures: a band of ``hysteresis`` (relative) + ``hysteresis_abs``,
  rises of at most ``rate_up``, falls of at most ``rate_down`` seconds per second;
* only valid estimates with a fitted schedule move anything, none while a change may
  be under way (``change_pending``).

:class:`WirelessRetuner` applies a timing with ``Controller.retune(config,
reset=False)`` (same solver; the plans in flight keep playing). A schedule whose
worst wait needs a longer reference lead than the controller was built with
(``controller.reference_lead_min``) is refused and counted (``refused``): the
controller keeps the schedule it had.

All times [s].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.adaptation import ControllerRetuner, DelayFigures, LatencyRetunable
from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.monitor import LatencyEstimate
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.timing import LinkTiming
from wifi_nmpc_common.errors import ConfigError

FloatArray = NDArray[np.float64]

WAKE_DURATION_FLOOR = 1e-6
"""Least wake duration adopted [s]: a fitted duration of 0 (one send offset went out at
once) keeps that offset inside the window despite float rounding."""


@runtime_checkable
class TimingRetunable(Protocol):
    """What the timing adaptation needs of a controller."""

    def current_timing(self) -> LinkTiming:
        """The timing figures in use."""

    def retune_timing(self, timing: LinkTiming) -> bool:
        """Use ``timing`` from the next solve on; False: refused (the old one stays)."""


class WirelessRetuner:
    """:class:`TimingRetunable` and ``LatencyRetunable`` for the wireless-aware controller.

    Raises:
        ConfigError: the controller is not ``variant: wireless_aware``.
    """

    def __init__(self, controller: Controller) -> None:
        config = controller.config
        if config.variant != "wireless_aware":
            raise ConfigError(
                "monitor.adapt",
                f"WirelessRetuner needs controller.variant 'wireless_aware', got "
                f"{config.variant!r}",
            )
        self.controller = controller
        self.lead = config.reference_lead
        self._figures = DelayFigures(config.nominal_delay, config.delta_p99, config.tau_max)
        self.retunes = 0
        self.refused = 0

    def current(self) -> DelayFigures:
        """The delay figures last given [s] (the controller config's at first)."""
        return self._figures

    def retune_latency(self, figures: DelayFigures) -> None:
        """Keep ``figures`` (reported as ``used_*``): this controller's delay model is its
        timing (:meth:`retune_timing`); its ``nominal_delay`` is part of the built OCP."""
        self._figures = figures

    def current_timing(self) -> LinkTiming:
        """The controller's ``timing``."""
        return self.controller.config.timing

    def retune_timing(self, timing: LinkTiming) -> bool:
        """Retune to ``timing`` unless it needs another reference lead (then False)."""
        config = self.controller.config.with_timing(timing)
        if config.reference_lead != self.lead:
            self.refused += 1
            return False
        self.controller.retune(config, reset=False)
        self.retunes += 1
        return True


def retuner_for(controller: Controller) -> LatencyRetunable:
    """The controller's retuner: :class:`WirelessRetuner` for ``wireless_aware``, else
    :class:`~wifi_mpc_controller.adaptation.ControllerRetuner` (which refuses
    ``delay_compensated``: ConfigError)."""
    if controller.config.variant == "wireless_aware":
        return WirelessRetuner(controller)
    return ControllerRetuner(controller)


def _toward(current: float, target: float, up: float, down: float) -> float:
    if target > current:
        return min(target, current + up)
    return max(target, current - down)


def release_times(timing: LinkTiming, sends: FloatArray) -> FloatArray:
    """``W(s)`` of every send time [s] under ``timing``."""
    return np.array([timing.release_time(float(s)) for s in sends], dtype=float)


class TimingAdapter:
    """Hysteresis and rate limits between the monitor and a wireless-aware controller."""

    def __init__(self, config: MonitorConfig, initial: LinkTiming) -> None:
        self.config = config
        self.timing = initial
        self._last_time = math.nan

    def _within_band(self, current: float, target: float) -> bool:
        band = self.config.hysteresis * max(abs(current), abs(target)) + self.config.hysteresis_abs
        return abs(target - current) <= band

    def fitted_schedule(self, estimate: LatencyEstimate) -> LinkTiming | None:
        """The timing in use with the monitor's fitted schedule (None: no usable fit)."""
        interval, start = estimate.twt_interval, estimate.twt_wake_start
        if not (math.isfinite(interval) and interval > 0.0 and math.isfinite(start)):
            return None
        duration = estimate.twt_duration if math.isfinite(estimate.twt_duration) else 0.0
        duration = min(max(duration, WAKE_DURATION_FLOOR), 0.5 * interval)
        return dataclasses.replace(
            self.timing,
            wake_interval=float(interval),
            wake_duration=float(duration),
            phase=max(0.0, float(start)),
        )

    def step(self, now: float, estimate: LatencyEstimate, sends: FloatArray) -> LinkTiming | None:
        """The timing to use from ``now`` [s] on, or None when it stays.

        Args:
            now: the tick [s].
            estimate: the monitor's estimate at ``now``.
            sends: the control timeline's next send times [s] (the hysteresis compares
                the schedules' release times there).
        """
        elapsed = 0.0 if math.isnan(self._last_time) else max(0.0, now - self._last_time)
        self._last_time = now
        if not self.config.adapt or not estimate.valid or estimate.change_pending:
            return None
        fitted = self.fitted_schedule(estimate)
        if fitted is None:
            return None
        updated = self.timing
        if sends.size:
            moved = np.abs(release_times(fitted, sends) - release_times(self.timing, sends))
            if float(moved.max()) > self.config.hysteresis_abs:
                updated = fitted
        targets = (estimate.residual_mean, estimate.residual_delta_p99)
        current = (self.timing.service_mean, self.timing.service_spread)
        pairs = list(zip(current, targets, strict=True))
        finite = all(math.isfinite(t) and t >= 0.0 for t in targets)
        if finite and not all(self._within_band(c, t) for c, t in pairs):
            up, down = self.config.rate_up * elapsed, self.config.rate_down * elapsed
            mean, spread = (_toward(c, t, up, down) for c, t in pairs)
            updated = dataclasses.replace(updated, service_mean=mean, service_spread=spread)
        if updated == self.timing:
            return None
        return updated

    def adopted(self, timing: LinkTiming) -> None:
        """The controller took ``timing`` (call after a successful retune)."""
        self.timing = timing
