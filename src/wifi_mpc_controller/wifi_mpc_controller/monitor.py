"""The online latency monitor: what the controller side can learn about its link (pure).

    monitor = LatencyMonitor(MonitorConfig(enabled=True), control_period=0.1)
    monitor.sent(seq, send_time)            # each command, as it leaves
    monitor.received(seq, arrival_time)     # the robot's report of each command it got
    estimate = monitor.update(now)          # once a tick

Observations: a command's send time (the controller's own clock) and, when the
robot side reports it, its arrival time (the robot's clock, assumed synchronised);
a command not reported ``loss_timeout`` after its send is lost. In the oracle mode
(``source: oracle``) the same calls are fed from the emulator's ``/wifi/latency``
records instead (:meth:`LatencyMonitor.observe`), and the estimates say so.

Per update, over the commands sent in the last ``window`` seconds (and not before
the last detected change):

* delay mean with a normal confidence interval, P50, P99 and
  ``delta_P99 = P99(|d - d_bar|)`` with distribution-free order-statistic bounds
  (binomial ranks; an upper bound beyond the largest sample is ``inf``), the loss
  rate with a Wilson interval;
* the TWT schedule (:mod:`wifi_mpc_controller.twt_estimate`) and, from it, the
  delays the control timeline will see: the fitted wait of each of the next sends
  plus the residuals ``d_i - wait(s_i)`` of the window (``predicted_*``; without a
  fit, the empirical figures);
* the burst parameter ``p = 1 - rho_1`` of those residuals over consecutive
  commands (lag-1 autocorrelation; the paper's Geometric(p), Assumption 1);
* change detection, two tests on each new delivery's residual against the fit
  (``d - wait(s)``):

  - outlier run (large jumps, e.g. a new TWT interval): ``change_count``
    consecutive deviations of one sign from the window's residual median beyond
    ``change_threshold`` robust standard deviations (1.4826 MAD, at least
    ``change_floor``);
  - exceedance (a shift of the distribution, however small against the floor,
    e.g. 8 -> 32 stations): of the last ``change_block`` residuals, the count
    beyond the confidence bounds of the reference's ``change_quantile`` and ``1 -
    change_quantile`` quantiles, its binomial tail against ``change_alpha``; no
    absolute floor (docs/controller.md, "Change detection": the reference, the
    rounding to ``change_resolution``, the burst correction, the freeze while a
    count is near the critical one).

  Either declares a change at the first deviating delivery, and the window
  restarts there. Loss-rate changes are not tested.

Cost (``scripts/bench_monitor.py``): the window is numpy arrays appended to and
trimmed by mask; quantiles are index arithmetic on sorted arrays; the TWT fit (a
grid of ~1000 candidate intervals, whose phasor sums
:class:`~wifi_mpc_controller.twt_estimate.PhasorSums` keeps as deliveries enter and
leave) runs only when due: once the window's deliveries grew by a quarter since the
last attempt (often after a change, rarely later), after a delivery the fit does not
explain (an outlier), and at most every ``fit_every`` seconds otherwise. Between fits
the residuals use the last fit.

All times [s].
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, fields
from statistics import NormalDist
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.monitor_stats import (
    binomial_critical_count,
    lag1_burst_p,
    order_statistic_bounds,
    sorted_quantile,
    wilson_interval,
)
from wifi_mpc_controller.twt_estimate import PhasorSums, TwtFit, candidate_intervals, fit_twt
from wifi_nmpc_common.errors import ConfigError

FloatArray = NDArray[np.float64]

__all__ = [
    "PREDICTION_WINDOWS",
    "LatencyEstimate",
    "LatencyMonitor",
    "lag1_burst_p",
    "order_statistic_bounds",
    "wilson_interval",
]

PREDICTION_WINDOWS = 1.0
"""The TWT-structured prediction covers the next sends over this many windows."""

FIT_GROWTH = 1.25
"""A fit is due when the window's deliveries grew by this factor since the last attempt."""

STALE_SHARE = 8
"""Besides ``fit_every``, a refit waits for 1/STALE_SHARE of the window to be new."""

PENDING_MARGIN = 2
"""An exceedance count this close to the critical one marks a change as pending."""

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class LatencyEstimate:
    """The monitor's figures at one instant (times [s]; NaN where undefined).

    ``*_low``/``*_high`` are the bounds at the configured confidence.
    ``change_pending``: deviations from the prediction have begun that may become a
    change (the adaptation waits). ``predicted_*`` are the figures for the control
    timeline's next sends under the fitted TWT schedule (the empirical ones when no
    schedule fits); ``residual_*`` those of the delays less their fitted TWT wait
    (what a command sent inside the service period would see).
    """

    time: float
    source: str
    valid: bool
    samples: int
    lost: int
    d_bar: float
    d_bar_low: float
    d_bar_high: float
    p50: float
    p99: float
    p99_low: float
    p99_high: float
    delta_p99: float
    delta_p99_low: float
    delta_p99_high: float
    loss_rate: float
    loss_low: float
    loss_high: float
    burst_p: float
    twt_interval: float
    twt_phase: float
    twt_wake_start: float
    twt_duration: float
    twt_aliased: bool
    predicted_d_bar: float
    predicted_p99: float
    predicted_delta_p99: float
    residual_mean: float
    residual_delta_p99: float
    changes: int
    last_change: float
    change_pending: bool

    def to_dict(self) -> dict[str, float | int | bool | str]:
        """Plain mapping (JSON-ready apart from NaN/inf)."""
        return asdict(self)


class LatencyMonitor:
    """Sliding-window latency estimates from the control loop's own observations.

    Args:
        config: the monitor section.
        control_period: h [s], the spacing of the sends (for the prediction).

    Raises:
        ConfigError: ``control_period`` is not a positive finite number.
    """

    def __init__(self, config: MonitorConfig, control_period: float) -> None:
        if not (math.isfinite(control_period) and control_period > 0.0):
            raise ConfigError("dt", f"must be in (0, inf), got {control_period}")
        self.config = config
        self.dt = float(control_period)
        self._candidates = candidate_intervals(
            config.interval_min, config.interval_max, config.interval_step
        )
        self._pending: dict[int, float] = {}
        self._fresh: list[tuple[int, float, float]] = []
        self._seq = np.empty(0, dtype=np.int64)
        self._send = np.empty(0)
        self._delay = np.empty(0)  # NaN: lost
        self._delivered = 0
        self._phasors = PhasorSums(self._candidates)  # of the window's arrivals
        self._last_send = math.nan
        self._critical = binomial_critical_count(
            config.change_block, 1.0 - config.change_quantile, config.change_alpha
        )
        self.changes = 0
        self.change_times: list[float] = []
        self.fits = 0
        """TWT fits attempted (the expensive step; see the module docstring)."""
        self._window_start = -math.inf
        # the exceedance block never takes more than half the reference's commands
        self._block_capacity = max(
            config.change_block, round(config.change_reference / self.dt / 2)
        )
        self._forget_fit()

    def _forget_fit(self) -> None:
        """No fit, no reference, no deviations under way (start, change, restart)."""
        self._fit: TwtFit | None = None
        self._fit_time = -math.inf
        self._fit_count = 0
        self._since_fit = 0  # deliveries appended since the last fit
        self._misfit = False  # the latest delivery was an outlier under the fit
        self._residual_median = 0.0
        self._residual_scale = self.config.change_floor
        self._bounds = (-math.inf, math.inf)
        # the exceedance test's reference: (seq, send, residual) of the deliveries tested
        # since the last change, each against the fit in force when it came
        self._reference: deque[tuple[int, float, float]] = deque()
        self._run: list[float] = []  # send times of the outliers under way
        self._run_sign = 0
        self._block: deque[tuple[int, float]] = deque(maxlen=self._block_capacity)
        self._independence = 1.0  # effective independent samples per delivery
        self._block_length = self.config.change_block

    @property
    def last_send(self) -> float:
        """The latest send time seen [s] (NaN: none yet)."""
        return self._last_send

    # -- observations ----------------------------------------------------------------
    def sent(self, seq: int, send_time: float) -> None:
        """Command ``seq`` left at ``send_time`` [s]."""
        self._pending[int(seq)] = float(send_time)
        self._last_send = float(send_time)

    def received(self, seq: int, arrival_time: float) -> None:
        """The robot reports command ``seq`` arrived at ``arrival_time`` [s]; unknown seqs pass."""
        send = self._pending.pop(int(seq), None)
        if send is None or not math.isfinite(arrival_time):
            return
        self._fresh.append((int(seq), send, max(0.0, float(arrival_time) - send)))

    def observe(self, seq: int, send_time: float, arrival_time: float | None) -> None:
        """One resolved command at once (oracle records, bags): ``None`` arrival = lost."""
        self._last_send = float(send_time)
        delay = math.nan if arrival_time is None else max(0.0, arrival_time - send_time)
        self._fresh.append((int(seq), float(send_time), delay))

    def restart(self, time: float) -> None:
        """A known change at ``time`` [s] (e.g. a renegotiated schedule): the window restarts."""
        self._window_start = time
        self._keep(self._send >= time)
        self._forget_fit()

    # -- the window ------------------------------------------------------------------
    def _keep(self, mask: NDArray[np.bool_]) -> None:
        ok = np.isfinite(self._delay)
        leaving = ok & ~mask
        if np.count_nonzero(leaving) <= np.count_nonzero(ok & mask):
            self._phasors.remove(self._send[leaving] + self._delay[leaving])
        else:  # most of the window goes (a change): rebuild from what stays
            self._phasors.reset(self._send[ok & mask] + self._delay[ok & mask])
        self._seq, self._send, self._delay = self._seq[mask], self._send[mask], self._delay[mask]
        self._delivered = int(np.count_nonzero(np.isfinite(self._delay)))

    def _append(self, seq: int, send: float, delay: float) -> None:
        self._seq = np.append(self._seq, seq)
        self._send = np.append(self._send, send)
        self._delay = np.append(self._delay, delay)
        if math.isfinite(delay):
            self._delivered += 1
            self._since_fit += 1
            self._phasors.add(np.array([send + delay]))

    def _trim(self, now: float) -> None:
        start = max(now - self.config.window, self._window_start)
        if self._send.size and float(self._send.min()) < start:
            self._keep(self._send >= start)

    # -- estimation ------------------------------------------------------------------
    def update(self, now: float) -> LatencyEstimate:
        """Resolve losses, test for a change, and estimate at ``now`` [s]."""
        timeout = self.config.loss_timeout
        for seq, send in list(self._pending.items()):
            if send + timeout < now:
                del self._pending[seq]
                self._fresh.append((seq, send, math.nan))
        fresh, self._fresh = sorted(self._fresh), []
        for seq, send, delay in fresh:
            self._test_change(seq, send, delay)
            self._append(seq, send, delay)
            # many samples at once (a bag, the oracle): the fit keeps up as they come
            self._trim(send)
            self._refit_if_due(send)
        self._trim(now)
        self._refit_if_due(now)
        return self._estimate(now)

    def _refit_if_due(self, now: float) -> None:
        grown = self._delivered >= max(self._fit_count + 1, FIT_GROWTH * self._fit_count)
        # at most every fit_every, and once an eighth of the window is new (a long window
        # read at once from a bag or the oracle does not refit every few samples)
        stale = now - self._fit_time >= self.config.fit_every and self._since_fit >= max(
            1, self._fit_count // STALE_SHARE
        )
        if grown or stale or self._misfit:
            self._refit(now)

    def _delivered_arrays(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        ok = np.isfinite(self._delay)
        return self._seq[ok], self._send[ok], self._delay[ok]

    def _waits(self, sends: FloatArray) -> FloatArray:
        if self._fit is None:
            return np.zeros_like(sends)
        return self._fit.wait(sends)

    def _refit(self, now: float) -> None:
        """Fit the schedule to the window; the change tests' reference from its residuals."""
        _, sends, delays = self._delivered_arrays()
        self.fits += 1
        self._fit_time, self._fit_count, self._since_fit = now, int(delays.size), 0
        self._misfit = False
        lengths = self._phasors.lengths() if self._phasors.count == delays.size else None
        self._fit = fit_twt(
            sends, delays, self._candidates, self.config.coherence, self.dt, lengths
        )
        residuals = delays - self._waits(sends)
        if residuals.size == 0:
            return
        self._residual_median = float(np.median(residuals))
        mad = float(np.median(np.abs(residuals - self._residual_median)))
        self._residual_scale = max(self.config.change_floor, _MAD_TO_SIGMA * mad)
        self._update_reference(now)

    def _update_reference(self, now: float) -> None:
        """The exceedance test's bounds and block from the reference (module docstring)."""
        start = max(now - self.config.change_reference, self._window_start)
        while self._reference and self._reference[0][1] < start:
            self._reference.popleft()
        if self._exceedance_pending():  # a shift under way would enter the reference
            return
        if not self._reference:
            self._bounds = (-math.inf, math.inf)
            return
        seqs = np.fromiter((r[0] for r in self._reference), dtype=np.int64)
        residuals = np.fromiter((r[2] for r in self._reference), dtype=float)
        # bursts (lag-1 correlation rho = 1 - p): a residual carries p / (2 - p) of an
        # independent one (AR(1)); the block spans change_block independent ones. p from
        # the residuals before the latest block (a shift under way would correlate them);
        # a correlation within the noise of an independent sample's (2 / sqrt(n)) is none
        older = max(0, residuals.size - self._block_length)
        burst = lag1_burst_p(seqs[:older], residuals[:older])
        significant = not math.isnan(burst) and 1.0 - burst > 2.0 / math.sqrt(max(1, older))
        self._independence = burst / (2.0 - burst) if significant else 1.0
        self._block_length = min(
            self._block_capacity, math.ceil(self.config.change_block / self._independence)
        )
        reference = np.sort(residuals[: max(0, residuals.size - self._block_length)])
        q, confidence = self.config.change_quantile, self.config.confidence
        self._bounds = (
            order_statistic_bounds(reference, 1.0 - q, confidence)[0],
            order_statistic_bounds(reference, q, confidence)[1],
        )
        if reference.size == 0:
            self._bounds = (-math.inf, math.inf)

    def _test_change(self, seq: int, send: float, delay: float) -> None:
        if math.isnan(delay) or self._delivered < self.config.min_samples:
            return
        residual = delay - float(self._waits(np.array([send]))[0])
        # to the clocks' resolution: float noise of the stamps is no deviation
        resolution = self.config.change_resolution
        if resolution > 0.0:
            residual = round(residual / resolution) * resolution
        # outlier run
        deviation = residual - self._residual_median
        limit = self.config.change_threshold * self._residual_scale
        sign = (deviation > limit) - (deviation < -limit)
        self._misfit = sign != 0
        if sign == 0 or (self._run and sign != self._run_sign):
            self._run = []
        if sign != 0:
            self._run.append(send)
            self._run_sign = sign
            if len(self._run) >= self.config.change_count:
                self._declare(self._run[0])
                return
        # exceedance count against the reference's quantile bounds
        low, high = self._bounds
        self._block.append(((residual > high) - (residual < low), send))
        if self._fit_count >= self.config.min_samples:  # a model of the link is in force
            self._reference.append((seq, send, residual))
        latest = list(self._block)[-self._block_length :]
        for side in (1, -1):
            flagged = [s for flag, s in latest if flag == side]
            if len(flagged) * self._independence >= self._critical:
                self._declare(flagged[0])
                return

    def _declare(self, first: float) -> None:
        """A change whose first deviating delivery was sent at ``first`` [s]."""
        self.changes += 1
        self.change_times.append(first)
        self._window_start = first
        self._keep(self._send >= first)
        self._forget_fit()

    def _pending_change(self) -> bool:
        return bool(self._run) or self._exceedance_pending()

    def _exceedance_pending(self) -> bool:
        near = max(1, self._critical - PENDING_MARGIN)
        latest = list(self._block)[-self._block_length :]
        return any(
            sum(1 for flag, _ in latest if flag == side) * self._independence >= near
            for side in (1, -1)
        )

    def _last_change(self) -> float:
        return self.change_times[-1] if self.change_times else math.nan

    def _estimate(self, now: float) -> LatencyEstimate:
        config = self.config
        seqs, sends, d = self._delivered_arrays()
        n, lost = int(d.size), int(self._delay.size - d.size)
        nan = math.nan
        loss_low, loss_high = wilson_interval(lost, n + lost, config.confidence)
        loss_rate = lost / (n + lost) if n + lost else nan
        pending = self._pending_change()
        if n == 0:
            empty: dict[str, Any] = {f.name: nan for f in fields(LatencyEstimate)}
            empty.update(time=now, source=config.source, valid=False, samples=0, lost=lost)
            empty.update(loss_rate=loss_rate, loss_low=loss_low, loss_high=loss_high)
            empty.update(twt_aliased=False, changes=self.changes, last_change=self._last_change())
            empty.update(change_pending=pending)
            return LatencyEstimate(**empty)
        mean = float(d.mean())
        z = NormalDist().inv_cdf(0.5 + config.confidence / 2.0)
        half = z * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else math.inf
        ordered = np.sort(d)
        p50, p99 = sorted_quantile(ordered, 0.5), sorted_quantile(ordered, 0.99)
        p99_low, p99_high = order_statistic_bounds(ordered, 0.99, config.confidence)
        deviations = np.sort(np.abs(d - mean))
        delta = sorted_quantile(deviations, 0.99)
        delta_low, delta_high = order_statistic_bounds(deviations, 0.99, config.confidence)
        fit = self._fit
        residuals = d - self._waits(sends)
        residual_mean = float(residuals.mean())
        residual_delta = sorted_quantile(np.sort(np.abs(residuals - residual_mean)), 0.99)
        predicted = (mean, p99, delta)
        if fit is not None:
            predicted = self._predicted(fit, residuals, now)
        return LatencyEstimate(
            time=now,
            source=config.source,
            valid=n >= config.min_samples,
            samples=n,
            lost=lost,
            d_bar=mean,
            d_bar_low=mean - half,
            d_bar_high=mean + half,
            p50=p50,
            p99=p99,
            p99_low=p99_low,
            p99_high=p99_high,
            delta_p99=delta,
            delta_p99_low=delta_low,
            delta_p99_high=delta_high,
            loss_rate=loss_rate,
            loss_low=loss_low,
            loss_high=loss_high,
            burst_p=lag1_burst_p(seqs, residuals),
            twt_interval=fit.interval if fit is not None else nan,
            twt_phase=fit.phase if fit is not None else nan,
            twt_wake_start=fit.wake_start if fit is not None else nan,
            twt_duration=fit.duration if fit is not None else nan,
            twt_aliased=fit.aliased if fit is not None else False,
            predicted_d_bar=predicted[0],
            predicted_p99=predicted[1],
            predicted_delta_p99=predicted[2],
            residual_mean=residual_mean,
            residual_delta_p99=residual_delta,
            changes=self.changes,
            last_change=self._last_change(),
            change_pending=pending,
        )

    def _predicted(
        self, fit: TwtFit, residuals: FloatArray, now: float
    ) -> tuple[float, float, float]:
        """(d_bar, P99, delta_P99) of the next sends under ``fit`` plus the residuals [s]."""
        last = self._last_send if math.isfinite(self._last_send) else now
        count = max(1, round(PREDICTION_WINDOWS * self.config.window / self.dt))
        future = last + self.dt * np.arange(1, count + 1, dtype=float)
        # each distinct wait once: repeating the residuals for equal waits would only
        # move the interpolated percentiles towards the extremes
        waits = np.unique(np.round(fit.wait(future), 9))
        delays = np.sort((waits[:, None] + residuals[None, :]).ravel())
        mean = float(delays.mean())
        p99 = sorted_quantile(delays, 0.99)
        return mean, p99, sorted_quantile(np.sort(np.abs(delays - mean)), 0.99)
