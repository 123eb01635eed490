"""Bootstrap CIs and paired tests on synthetic data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_bringup.experiments.stats import (
    bootstrap_ci,
    paired_difference,
    sign_flip_p_value,
)


def test_bootstrap_ci_covers_the_true_mean_at_about_the_level() -> None:
    rng = np.random.default_rng(1)
    covered = 0
    trials = 200
    for _ in range(trials):
        sample = rng.normal(2.0, 1.0, 30)
        interval = bootstrap_ci(sample, rng, samples=2000)
        covered += interval.low <= 2.0 <= interval.high
    # percentile bootstrap at n = 30: close to 95 % (binomial sd ~ 1.5 %)
    assert 0.88 <= covered / trials <= 0.99


def test_bootstrap_ci_of_a_normal_mean_matches_the_t_interval() -> None:
    rng = np.random.default_rng(2)
    sample = rng.normal(0.0, 1.0, 400)
    interval = bootstrap_ci(sample, rng)
    half = 1.96 * np.std(sample, ddof=1) / math.sqrt(sample.size)
    assert interval.high - interval.low == pytest.approx(2 * half, rel=0.1)
    assert interval.mean == pytest.approx(float(np.mean(sample)))


def test_constant_and_empty_samples() -> None:
    rng = np.random.default_rng(0)
    constant = bootstrap_ci([0.3] * 8, rng)
    assert (constant.low, constant.high, constant.std) == (0.3, 0.3, 0.0)
    empty = bootstrap_ci([math.nan], rng)
    assert empty.n == 0 and math.isnan(empty.mean)
    with pytest.raises(ValueError, match="level"):
        bootstrap_ci([1.0, 2.0], rng, level=1.5)


def test_sign_flip_exact_p_values() -> None:
    rng = np.random.default_rng(0)
    # all five differences positive: only the observed pattern and its mirror are as extreme
    assert sign_flip_p_value([1.0, 2.0, 3.0, 4.0, 5.0], rng) == pytest.approx(2 / 32)
    # one negative of the smallest size: patterns with |sum| >= 13 of 1..5 (sum 15)
    assert sign_flip_p_value([-1.0, 2.0, 3.0, 4.0, 5.0], rng) == pytest.approx(4 / 32)
    assert sign_flip_p_value([0.0, 0.0, 0.0], rng) == 1.0


def test_paired_difference_known_answers() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(1.0, 0.5, 16)
    same = paired_difference(a, a, rng)
    assert same.difference.mean == 0.0 and same.p_value == 1.0 and same.sigmas == 0.0
    assert not same.significant
    shifted = paired_difference(a, a + 0.2 + rng.normal(0.0, 0.01, 16), rng)
    assert shifted.difference.mean == pytest.approx(0.2, abs=0.01)
    assert shifted.sigmas > 20 and shifted.p_value == pytest.approx(2 / 2**16)
    assert shifted.significant
    assert shifted.relative == pytest.approx(0.2 / abs(np.mean(a)), rel=0.05)
    # unpaired noise much larger than the shift: the pairing removes it
    b = a + 0.05 + rng.normal(0.0, 0.001, 16)
    assert paired_difference(a, b, rng).significant
    # a null effect: p is not small (pure noise differences)
    noise = paired_difference(a, a + rng.normal(0.0, 0.1, 16), rng)
    assert noise.p_value > 0.01


def test_paired_difference_large_n_uses_monte_carlo_and_drops_nan_pairs() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(0.0, 1.0, 40)
    b = a + 1.0
    b[3] = math.nan
    result = paired_difference(a, b, rng)
    assert result.n == 39
    assert result.p_value == pytest.approx(1 / 50_001)
    with pytest.raises(ValueError, match="length"):
        paired_difference([1.0, 2.0], [1.0], rng)
