"""TWT wait: fixed phase for harmonic intervals, the closed-form law for non-harmonic ones."""

from __future__ import annotations

import numpy as np
from scipy import stats

from wifi6_link_emulator.config import TwtConfig
from wifi6_link_emulator.twt import twt_wait, twt_wait_cdf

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
