"""latency_statistics: DESIGN.md's d_bar and delta_P99 = P99(|d - d_bar|)."""

from __future__ import annotations

import math

import numpy as np

from wifi6_link_emulator.statistics import latency_statistics


def test_definitions_on_a_known_trace() -> None:
    d = np.arange(1, 101, dtype=float) * 1e-3  # 1..100 ms
    s = latency_statistics(d)
    assert math.isclose(s.mean, 50.5e-3)
    assert s.d_bar == s.mean
    assert math.isclose(s.p50, np.percentile(d, 50))
    assert math.isclose(s.p99, np.percentile(d, 99))
    assert math.isclose(s.delta_p99, np.percentile(np.abs(d - 50.5e-3), 99))
    assert s.max == 0.1 and s.loss_rate == 0.0 and s.n_packets == 100


def test_delta_p99_is_not_p99_minus_mean() -> None:
    # 97 % at 10 ms, 3 % at 0: P99 - mean = 0.3 ms but P99(|d - mean|) = 9.7 ms
    d = np.full(100, 10e-3)
    d[:3] = 0.0
    s = latency_statistics(d)
    assert math.isclose(s.p99 - s.mean, 0.3e-3, rel_tol=1e-6)
    assert math.isclose(s.delta_p99, 9.7e-3, rel_tol=1e-6)


def test_drops_are_excluded_and_counted() -> None:
    d = np.array([1e-3, np.nan, 3e-3, 5e-3])
    s = latency_statistics(d)
    assert s.loss_rate == 0.25 and s.n_delivered == 3
    assert math.isclose(s.mean, 3e-3)
    explicit = latency_statistics([1.0, 2.0, 3.0], [False, True, False])
    assert explicit.loss_rate == 1 / 3 and math.isclose(explicit.mean, 2.0)


def test_all_dropped_gives_nan() -> None:
    s = latency_statistics([np.nan, np.nan])
    assert s.loss_rate == 1.0 and math.isnan(s.mean) and math.isnan(s.delta_p99)
    assert set(s.to_dict()) >= {"mean", "p50", "p90", "p99", "p999", "max", "d_bar", "delta_p99"}
