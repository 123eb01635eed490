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
* change detection: each new delivery is compared with the prediction for its own
  send time; ``change_count`` consecutive deviations of one sign beyond
  ``change_threshold`` robust standard deviations (1.4826 MAD of the window's
  residuals, at least ``change_floor``) declare a change at the first of them, and
  the window restarts there. Loss-rate changes are not tested.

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
from wifi_mpc_controller.twt_estimate import TwtFit, candidate_intervals, fit_twt
from wifi_nmpc_common.errors import ConfigError

FloatArray = NDArray[np.float64]

PREDICTION_WINDOWS = 1.0
"""The TWT-structured prediction covers the next sends over this many windows."""

_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class _Sample:
    seq: int
    send: float
    delay: float  # NaN: lost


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


def order_statistic_bounds(
    sorted_values: FloatArray, quantile: float, confidence: float
) -> tuple[float, float]:
    """Distribution-free bounds of a quantile from sorted samples (normal approx. to ranks)."""
    n = sorted_values.size
    if n == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    spread = z * math.sqrt(n * quantile * (1.0 - quantile))
    # 1-based ranks j <= k with P(X_(j) <= x_q <= X_(k)) ~ confidence
    low_rank = math.floor(n * quantile - spread)
    high_rank = math.ceil(n * quantile + spread)
    low = float(sorted_values[low_rank - 1]) if low_rank >= 1 else -math.inf
    high = float(sorted_values[high_rank - 1]) if high_rank <= n else math.inf
    return low, high


def wilson_interval(successes: int, trials: int, confidence: float) -> tuple[float, float]:
    """Wilson score interval of a proportion [-]."""
    if trials == 0:
        return math.nan, math.nan
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    phat = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (phat + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(phat * (1 - phat) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def lag1_burst_p(seqs: NDArray[np.int64], values: FloatArray) -> float:
    """``1 - rho_1`` over consecutive sequence numbers, clipped to (0, 1]; NaN if < 3 pairs."""
    if seqs.size < 2:
        return math.nan
    order = np.argsort(seqs)
    s, v = seqs[order], values[order]
    pairs = np.flatnonzero(np.diff(s) == 1)
    if pairs.size < 3:
        return math.nan
    a, b = v[pairs], v[pairs + 1]
    sa, sb = float(a.std()), float(b.std())
    if sa == 0.0 or sb == 0.0:
        return math.nan
    rho = float(np.mean((a - a.mean()) * (b - b.mean()))) / (sa * sb)
    return float(min(1.0, max(1e-6, 1.0 - rho)))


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
        self._samples: deque[_Sample] = deque()
        self._fresh: list[_Sample] = []
        self._last_send = math.nan
        self._fit: TwtFit | None = None
        self._residual_median = 0.0
        self._residual_scale = config.change_floor
        self._run: list[_Sample] = []
        self._run_sign = 0
        self.changes = 0
        self.change_times: list[float] = []
        self._window_start = -math.inf
        self._refit_every = max(config.min_samples, round(config.window / self.dt / 2))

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
        self._fresh.append(_Sample(int(seq), send, max(0.0, float(arrival_time) - send)))

    def observe(self, seq: int, send_time: float, arrival_time: float | None) -> None:
        """One resolved command at once (oracle records, bags): ``None`` arrival = lost."""
        self._last_send = float(send_time)
        delay = math.nan if arrival_time is None else max(0.0, arrival_time - send_time)
        self._fresh.append(_Sample(int(seq), float(send_time), delay))

    def restart(self, time: float) -> None:
        """A known change at ``time`` [s] (e.g. a renegotiated schedule): the window restarts."""
        self._window_start = time
        self._samples = deque(s for s in self._samples if s.send >= time)
        self._fit = None
        self._residual_median = 0.0
        self._residual_scale = self.config.change_floor
        self._run = []

    # -- estimation ------------------------------------------------------------------
    def update(self, now: float) -> LatencyEstimate:
        """Resolve losses, test for a change, and estimate at ``now`` [s]."""
        timeout = self.config.loss_timeout
        for seq, send in list(self._pending.items()):
            if send + timeout < now:
                del self._pending[seq]
                self._fresh.append(_Sample(seq, send, math.nan))
        fresh, self._fresh = sorted(self._fresh, key=lambda s: s.seq), []
        since_fit = 0
        for sample in fresh:
            self._test_change(sample)
            self._samples.append(sample)
            since_fit += 1
            # many samples at once (a bag, the oracle): the test's prediction keeps up
            due = self.config.min_samples if self._fit is None else self._refit_every
            if since_fit >= due and sample is not fresh[-1]:
                self._trim(sample.send)
                self._refit()
                since_fit = 0
        self._trim(now)
        return self._estimate(now)

    def _trim(self, now: float) -> None:
        start = max(now - self.config.window, self._window_start)
        while self._samples and self._samples[0].send < start:
            self._samples.popleft()

    def _refit(self) -> tuple[TwtFit | None, FloatArray, FloatArray]:
        """Fit the schedule to the window; (fit, send times, residuals) of its deliveries."""
        delivered = [s for s in self._samples if math.isfinite(s.delay)]
        sends = np.array([s.send for s in delivered], dtype=float)
        delays = np.array([s.delay for s in delivered], dtype=float)
        fit = fit_twt(sends, delays, self._candidates, self.config.coherence, self.dt)
        self._fit = fit
        residuals = delays - (fit.wait(sends) if fit is not None else 0.0)
        if residuals.size:
            self._residual_median = float(np.median(residuals))
            mad = float(np.median(np.abs(residuals - self._residual_median)))
            self._residual_scale = max(self.config.change_floor, _MAD_TO_SIGMA * mad)
        return fit, sends, residuals

    def _predict(self, send: float) -> float:
        wait = float(self._fit.wait(np.array([send]))[0]) if self._fit is not None else 0.0
        return wait + self._residual_median

    def _test_change(self, sample: _Sample) -> None:
        delivered = sum(1 for s in self._samples if math.isfinite(s.delay))
        if math.isnan(sample.delay) or delivered < self.config.min_samples:
            return
        deviation = sample.delay - self._predict(sample.send)
        limit = self.config.change_threshold * self._residual_scale
        sign = (deviation > limit) - (deviation < -limit)
        if sign == 0 or (self._run and sign != self._run_sign):
            self._run = []
        if sign == 0:
            return
        self._run.append(sample)
        self._run_sign = sign
        if len(self._run) >= self.config.change_count:
            first = self._run[0]
            self.changes += 1
            self.change_times.append(first.send)
            self._window_start = first.send
            kept = [s for s in self._samples if s.send >= first.send]
            self._samples = deque(kept)
            self._fit = None
            self._residual_median = 0.0
            self._residual_scale = self.config.change_floor
            self._run = []

    def _estimate(self, now: float) -> LatencyEstimate:
        config = self.config
        samples = list(self._samples)
        delays = np.array([s.delay for s in samples], dtype=float)
        ok = np.isfinite(delays)
        d = delays[ok]
        seqs = np.array([s.seq for s in samples], dtype=np.int64)[ok]
        n, lost = int(d.size), int(np.count_nonzero(~ok))
        nan = math.nan
        loss_low, loss_high = wilson_interval(lost, n + lost, config.confidence)
        loss_rate = lost / (n + lost) if n + lost else nan
        if n == 0:
            empty: dict[str, Any] = {f.name: nan for f in fields(LatencyEstimate)}
            empty.update(time=now, source=config.source, valid=False, samples=0, lost=lost)
            empty.update(loss_rate=loss_rate, loss_low=loss_low, loss_high=loss_high)
            empty.update(twt_aliased=False, changes=self.changes, last_change=self._last_change())
            empty.update(change_pending=bool(self._run))
            return LatencyEstimate(**empty)
        mean = float(d.mean())
        z = NormalDist().inv_cdf(0.5 + config.confidence / 2.0)
        half = z * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else math.inf
        ordered = np.sort(d)
        p50, p99 = (float(v) for v in np.percentile(d, [50.0, 99.0]))
        p99_low, p99_high = order_statistic_bounds(ordered, 0.99, config.confidence)
        deviations = np.sort(np.abs(d - mean))
        delta = float(np.percentile(deviations, 99.0))
        delta_low, delta_high = order_statistic_bounds(deviations, 0.99, config.confidence)
        fit, _, residuals = self._refit()
        residual_mean = float(residuals.mean())
        residual_delta = float(np.percentile(np.abs(residuals - residual_mean), 99.0))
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
            change_pending=bool(self._run),
        )

    def _last_change(self) -> float:
        return self.change_times[-1] if self.change_times else math.nan

    def _predicted(
        self, fit: TwtFit, residuals: FloatArray, now: float
    ) -> tuple[float, float, float]:
        """(d_bar, P99, delta_P99) of the next sends under ``fit`` plus the residuals [s]."""
        last = self._last_send if math.isfinite(self._last_send) else now
        count = max(1, round(PREDICTION_WINDOWS * self.config.window / self.dt))
        future = last + self.dt * np.arange(1, count + 1, dtype=float)
        # each distinct wait once: repeating the residuals for equal waits would only
        # move numpy's interpolated percentiles towards the extremes
        waits = np.unique(np.round(fit.wait(future), 9))
        delays = (waits[:, None] + residuals[None, :]).ravel()
        mean = float(delays.mean())
        p99 = float(np.percentile(delays, 99.0))
        return mean, p99, float(np.percentile(np.abs(delays - mean), 99.0))
