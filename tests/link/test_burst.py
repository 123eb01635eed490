"""Burst models and the estimator of p from the lag-1 autocorrelation."""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.burst import (
    GeometricBurst,
    GilbertElliott,
    estimate_burst_p,
    lag1_autocorrelation,
)


@pytest.mark.parametrize("p", [0.128, 0.5])
def test_estimator_recovers_p_of_a_generated_trace(p: float) -> None:
    u = GeometricBurst(p, np.random.default_rng(7)).sample(50_000)
    delays = 1e-3 + 90e-3 * u**3  # any monotone map of the quantile keeps the law
    assert abs(estimate_burst_p(delays) - p) < 0.03


def test_geometric_keeps_the_marginal_and_burst_lengths() -> None:
    u = GeometricBurst(0.2, np.random.default_rng(8)).sample(100_000)
    assert abs(u.mean() - 0.5) < 0.02
    changes = np.count_nonzero(np.diff(u) != 0)
    assert abs(u.size / (changes + 1) - 1 / 0.2) < 0.3  # mean burst length 1/p


def test_step_continues_the_same_process() -> None:
    burst = GeometricBurst(0.1, np.random.default_rng(9))
    trace = np.array([burst.step() for _ in range(30_000)])
    assert abs(estimate_burst_p(trace) - 0.1) < 0.03
    iid = np.random.default_rng(10).random(30_000)
    assert abs(lag1_autocorrelation(iid)) < 0.03 and estimate_burst_p(iid) > 0.95


def test_gilbert_elliott_stationary_share_and_sojourns() -> None:
    ge = GilbertElliott(0.02, 0.128, np.random.default_rng(11))
    states = ge.sample(200_000)
    assert abs(states.mean() - 0.02 / 0.148) < 0.02
    bad_runs = np.diff(np.flatnonzero(np.diff(np.r_[0, states, 0]) != 0))[::2]
    assert abs(bad_runs.mean() - 1 / 0.128) < 0.6
    stepped = np.array([ge.step() for _ in range(100_000)])
    assert abs(stepped.mean() - 0.02 / 0.148) < 0.03
