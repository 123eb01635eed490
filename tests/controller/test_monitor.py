"""The online latency monitor on synthetic delay streams with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_mpc_controller.monitor import (
    LatencyMonitor,
    lag1_burst_p,
    order_statistic_bounds,
    wilson_interval,
)
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.twt_estimate import candidate_intervals, fit_twt
from wifi_nmpc_common.errors import ConfigError

H = 0.1  # control period [s]
SEND_OFFSET = 0.002  # [s]
DURATION = 0.005  # TWT service period [s]


def twt_delays(
    sends: np.ndarray, interval: float, phase: float, residual: np.ndarray
) -> np.ndarray:
    """Delay of commands sent at ``sends`` under a TWT schedule, plus ``residual`` [s]."""
    offset = np.mod(sends - phase, interval)
    wait = np.where(offset < DURATION, 0.0, interval - offset)
    return wait + residual


def burst_residuals(rng: np.random.Generator, n: int, p: float) -> np.ndarray:
    """Service times whose quantile is shared over Geometric(p) bursts: rho_1 = 1 - p."""
    quantiles = np.empty(n)
    u = rng.random()
    for k in range(n):
        if rng.random() < p:
            u = rng.random()
        quantiles[k] = u
    return 0.0003 - 0.001 * np.log1p(-quantiles)  # 0.3 ms + Exp(1 ms)


def feed(
    monitor: LatencyMonitor,
    sends: np.ndarray,
    delays: np.ndarray,
    lost: np.ndarray,
    start_seq: int = 0,
) -> list[tuple[float, int]]:
    """Run the monitor tick by tick (reports arrive by the next tick); (time, changes)."""
    history = []
    arrivals = sends + delays
    for k, send in enumerate(sends):
        tick = send - SEND_OFFSET
        for j in range(k):
            if not lost[j] and tick - H < arrivals[j] <= tick:
                monitor.received(start_seq + j, float(arrivals[j]))
        estimate = monitor.update(float(tick))
        history.append((float(tick), estimate.changes))
        monitor.sent(start_seq + k, float(send))
    return history


@pytest.mark.parametrize(
    ("interval", "phase"), [(0.19, 0.05), (0.25, 0.11), (0.07, 0.013), (0.1, 0.03)]
)
def test_interval_phase_loss_and_delta_converge(interval: float, phase: float) -> None:
    rng = np.random.default_rng(12)
    n = 200
    sends = np.arange(n) * H + SEND_OFFSET
    residual = 0.0003 + rng.exponential(0.001, n)
    delays = twt_delays(sends, interval, phase, residual)
    lost = rng.random(n) < 0.08
    config = MonitorConfig(enabled=True, window=8.0)
    monitor = LatencyMonitor(config, H)
    feed(monitor, sends, delays, lost)
    estimate = monitor.update(float(sends[-1]) + 1.0)
    assert estimate.valid and estimate.changes == 0
    assert estimate.twt_interval == pytest.approx(interval, abs=2e-4)
    # the wake start: the earliest delivery, a service time (>= 0.3 ms) after it
    error = (estimate.twt_wake_start - phase + interval / 2) % interval - interval / 2
    assert 0.0 <= error < 1.5e-3
    assert estimate.twt_aliased == (interval == 0.1)
    assert estimate.loss_low <= 0.08 <= estimate.loss_high
    # the prediction for the timeline against the truth of a long stream
    future = np.arange(n, n + 4000) * H + SEND_OFFSET
    truth = twt_delays(future, interval, phase, 0.0003 + rng.exponential(0.001, future.size))
    true_delta = float(np.percentile(np.abs(truth - truth.mean()), 99.0))
    if estimate.twt_aliased:
        # every command meets the schedule at one point: the prediction is the window's
        # figure, whose order-statistic bounds hold the truth (the tail of the residuals)
        assert estimate.predicted_delta_p99 == pytest.approx(estimate.delta_p99, abs=1e-9)
        assert estimate.delta_p99_low <= true_delta <= estimate.delta_p99_high
    else:  # the sawtooth dominates: within 10 %
        assert estimate.predicted_delta_p99 == pytest.approx(true_delta, rel=0.1)
    assert estimate.predicted_d_bar == pytest.approx(float(truth.mean()), rel=0.1, abs=5e-4)


def test_noise_alone_fits_no_schedule_and_detects_no_change() -> None:
    rng = np.random.default_rng(3)
    n = 300
    sends = np.arange(n) * H + SEND_OFFSET + rng.uniform(0.0, 0.05, n)  # jittered sends
    delays = 0.002 + rng.exponential(0.004, n)
    monitor = LatencyMonitor(MonitorConfig(enabled=True), H)
    history = feed(monitor, sends, delays, np.zeros(n, dtype=bool))
    assert history[-1][1] == 0
    estimate = monitor.update(float(sends[-1]) + 1.0)
    assert math.isnan(estimate.twt_interval)
    assert estimate.predicted_delta_p99 == estimate.delta_p99


@pytest.mark.parametrize("p", [0.128, 0.5])
def test_burst_parameter_from_the_lag_one_autocorrelation(p: float) -> None:
    rng = np.random.default_rng(7)
    n = 3000
    residual = burst_residuals(rng, n, p)
    estimate = lag1_burst_p(np.arange(n), residual)
    assert estimate == pytest.approx(p, abs=0.06)
    # the monitor removes the TWT sawtooth before it correlates
    sends = np.arange(n) * H + SEND_OFFSET
    delays = twt_delays(sends, 0.19, 0.05, residual)
    monitor = LatencyMonitor(MonitorConfig(enabled=True, window=100.0), H)
    for k in range(n):
        monitor.observe(k, float(sends[k]), float(sends[k] + delays[k]))
    assert monitor.update(float(sends[-1]) + 1.0).burst_p == pytest.approx(p, abs=0.08)


def test_change_from_100_to_190_ms_is_found_at_once_and_delta_follows() -> None:
    rng = np.random.default_rng(5)
    n = 200
    sends = np.arange(n) * H + SEND_OFFSET
    residual = 0.0003 + rng.exponential(0.0008, n)
    switch = 10.0
    before = twt_delays(sends, 0.1, 0.0, residual)
    after = twt_delays(sends, 0.19, 0.0, residual)
    delays = np.where(sends < switch, before, after)
    monitor = LatencyMonitor(MonitorConfig(enabled=True), H)
    arrivals = sends + delays
    detected_at = math.nan
    estimates = {}
    for k, send in enumerate(sends):
        tick = send - SEND_OFFSET
        for j in range(k):
            if tick - H < arrivals[j] <= tick:
                monitor.received(j, float(arrivals[j]))
        estimate = monitor.update(float(tick))
        estimates[round(tick, 1)] = estimate
        if estimate.changes and math.isnan(detected_at):
            detected_at = tick
        monitor.sent(k, float(send))
    assert monitor.changes == 1
    # the change is placed at the first command sent after the switch ...
    assert monitor.change_times[0] == pytest.approx(switch + SEND_OFFSET)
    # ... and declared once three of them are back (the longest wait is 190 ms)
    assert detected_at - switch <= 0.6
    future = np.arange(n, n + 4000) * H + SEND_OFFSET
    truth = twt_delays(future, 0.19, 0.0, 0.0003 + rng.exponential(0.0008, future.size))
    true_delta = float(np.percentile(np.abs(truth - truth.mean()), 99.0))
    late = estimates[round(switch + 2.0, 1)]
    assert late.valid and late.predicted_delta_p99 == pytest.approx(true_delta, rel=0.1)
    assert estimates[round(switch - 0.1, 1)].predicted_delta_p99 < 0.005


def test_order_statistic_and_wilson_bounds() -> None:
    values = np.sort(np.random.default_rng(1).exponential(1.0, 2000))
    low, high = order_statistic_bounds(values, 0.99, 0.95)
    assert low < math.log(100.0) < high
    assert order_statistic_bounds(values[:20], 0.99, 0.95)[1] == math.inf
    for n in (3, 20, 200):  # the bounds hold the point estimate
        sample = np.sort(values[:: 2000 // n][:n])
        low, high = order_statistic_bounds(sample, 0.99, 0.95)
        assert low <= float(np.percentile(sample, 99.0)) <= high
    low, high = wilson_interval(8, 100, 0.95)
    assert low < 0.08 < high and low >= 0.0 and high <= 1.0


def test_fit_needs_coherent_deliveries() -> None:
    rng = np.random.default_rng(2)
    sends = np.sort(rng.uniform(0.0, 5.0, 40))
    delays = rng.uniform(0.0, 0.05, 40)
    candidates = candidate_intervals(0.01, 0.5, 0.0005)
    assert fit_twt(sends, delays, candidates, 0.95, H) is None
    assert fit_twt(sends[:3], delays[:3], candidates, 0.95, H) is None


@pytest.mark.parametrize(
    ("changes", "field", "allowed"),
    [
        ({"window": 0}, "monitor.window", "(0, 600]"),
        ({"window": float("nan")}, "monitor.window", "finite"),
        ({"confidence": 1.0}, "monitor.confidence", "(0, 1)"),
        ({"interval_min": 0.2, "interval_max": 0.1}, "monitor.interval_max", "above"),
        ({"interval_step": 1e-9}, "monitor.interval_step", "100000"),
        ({"min_samples": 0}, "monitor.min_samples", "[3, 100000]"),
        ({"source": "bag"}, "monitor.source", "feedback"),
        ({"windows": 2.0}, "monitor", "windows"),
    ],
)
def test_bad_settings_give_one_line_errors(changes: dict, field: str, allowed: str) -> None:
    with pytest.raises(ConfigError) as caught:
        MonitorConfig.from_dict(changes)
    message = str(caught.value)
    assert message.startswith(field) and allowed in message and "\n" not in message


def test_config_round_trips_and_the_monitor_refuses_a_bad_period() -> None:
    config = MonitorConfig.from_dict({"enabled": True, "window": 3.0, "source": "oracle"})
    assert MonitorConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match="dt"):
        LatencyMonitor(config, float("nan"))
