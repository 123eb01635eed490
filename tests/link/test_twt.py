"""TWT wait: fixed phase for harmonic intervals, the closed-form law for non-harmonic ones."""

from __future__ import annotations

import numpy as np
from scipy import stats

from wifi6_link_emulator.config import TwtConfig
from wifi6_link_emulator.twt import twt_wait, twt_wait_cdf, twt_wait_scalar

H = 0.1
CONTROL = np.arange(2000) * H


def test_harmonic_intervals_have_a_fixed_phase() -> None:
    for interval in (0.05, 0.1):
        wait = twt_wait(CONTROL, TwtConfig(True, interval, 0.005, 0.0))
        assert np.all(wait.wait < 1e-9) and wait.at_window_start.all()
    # arrivals 26 ms after the tick with windows at 0: a constant wait of 74 ms
    late = twt_wait(CONTROL + 0.026, TwtConfig(True, 0.1, 0.005, 0.0))
    assert np.allclose(late.wait, 0.074) and np.ptp(late.wait) < 1e-9


def test_190_ms_drifts_over_the_10_ms_lattice() -> None:
    config = TwtConfig(True, 0.19, 0.005, 0.0)
    wait = twt_wait(CONTROL, config).wait
    # k * 100 ms mod 190 ms runs through j * 10 ms, j = 0..18, equally often
    offsets = np.arange(19) * 0.01
    expected = np.where(offsets < 0.005, 0.0, 0.19 - offsets)
    values, counts = np.unique(np.round(wait, 9), return_counts=True)
    assert np.allclose(np.sort(values), np.sort(np.round(expected, 9)))
    assert counts.max() - counts.min() <= 1
    assert wait.min() >= 0.0 and wait.max() <= 0.19 - 0.005 + 1e-9


def test_wait_law_for_uniform_phase_matches_closed_form() -> None:
    config = TwtConfig(True, 0.19, 0.005, 0.03)
    arrivals = np.random.default_rng(5).uniform(0.0, 500.0, 20000)
    wait = twt_wait(arrivals, config).wait
    assert abs(np.mean(wait == 0.0) - 0.005 / 0.19) < 0.005
    positive = wait[wait > 0]
    result = stats.kstest(positive, stats.uniform(loc=0.0, scale=0.185).cdf)
    assert result.pvalue > 0.001
    grid = np.linspace(0, 0.19, 50)
    empirical = np.searchsorted(np.sort(wait), grid, side="right") / wait.size
    assert np.max(np.abs(empirical - twt_wait_cdf(grid, config))) < 0.02


def test_inside_window_and_disabled() -> None:
    config = TwtConfig(True, 0.1, 0.01, 0.02)
    wait = twt_wait(np.array([0.021, 0.0305, 0.019]), config)
    assert np.allclose(wait.wait, [0.0, 0.0895, 0.001])
    assert list(wait.at_window_start) == [False, True, True]
    off = twt_wait(np.array([0.5]), TwtConfig(False, 0.1, 0.01, 0.0))
    assert off.wait[0] == 0.0 and not off.at_window_start[0]


def test_an_arrival_on_the_window_end_waits_whichever_way_it_rounds() -> None:
    """k h against SPs of 50-200 ms: ``100 k mod SP = 5`` ms is exactly the window's end
    (half-open: after it); as floats some compute a hair before 5 ms, some after."""
    k = np.arange(2000)
    arrival = k * 0.1
    rounded_in = 0
    for sp_ms in range(50, 201, 5):
        config = TwtConfig(wake_interval=sp_ms * 1e-3, wake_duration=0.005)
        on_end = (100 * k) % sp_ms == 5
        on_start = (100 * k) % sp_ms == 0
        interval = config.wake_interval
        offset = arrival - np.floor(arrival / interval) * interval
        rounded_in += int(np.sum(on_end & (offset < 0.005)))
        wait = twt_wait(arrival, config)
        assert np.all(wait.wait[on_end] > 0.0) and np.all(wait.since_start[on_end] == 0.0)
        assert np.all(wait.wait[on_start] == 0.0) and np.all(wait.since_start[on_start] == 0.0)
        for i in np.flatnonzero(on_end | on_start)[:20]:
            assert twt_wait_scalar(float(arrival[i]), config) == (
                float(wait.wait[i]),
                float(wait.since_start[i]),
            )
    assert rounded_in > 100  # the rounding this is about: inside 5 ms without the tolerance
