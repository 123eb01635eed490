"""Scalar per-packet draws: uniform blocks, inverted laws, the scalar TWT wait and contenders.

The scheduler's fast path must keep the laws of the vectorised sampler: the
TWT wait bit for bit, the discrete laws exactly (tested against their pmfs
and the numpy draws), and the same draws for the same generator.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy import stats

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.draws import (
    INVERSION_MAX_TRIALS,
    UniformBlocks,
    binomial_by_inversion,
    binomial_pmf,
    cdf_table,
    invert_cdf,
)
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.twt import twt_wait, twt_wait_scalar
from wifi_nmpc_common.rng import child_rng


def test_uniform_blocks_continue_the_generator_stream() -> None:
    blocks = UniformBlocks(np.random.default_rng(7), block=5)
    drawn = [blocks.next() for _ in range(12)]
    expected = np.random.default_rng(7).random(15)[:12]
    assert drawn == expected.tolist()
    with pytest.raises(ValueError):
        UniformBlocks(np.random.default_rng(0), block=0)


def test_binomial_pmf_matches_scipy() -> None:
    for n, p in [(0, 0.3), (7, 0.0), (7, 1.0), (7, 0.85), (31, 0.0022), (400, 0.5)]:
        assert np.allclose(binomial_pmf(n, p), stats.binom.pmf(np.arange(n + 1), n, p), atol=1e-13)


def test_cdf_inversion_gives_the_tabulated_law() -> None:
    cdf = cdf_table([0.2, 0.0, 0.5, 0.3])
    assert cdf[-1] == 1.0
    assert [invert_cdf(cdf, u) for u in (0.0, 0.1999, 0.2, 0.69, 0.7, 0.999999)] == [
        0,
        0,
        2,
        2,
        3,
        3,
    ]


@pytest.mark.parametrize(("n", "p"), [(7, 0.85), (31, 0.3), (12, 0.5), (40, 0.02)])
def test_binomial_by_inversion_has_the_binomial_law(n: int, p: float) -> None:
    u = np.random.default_rng(n).random(20000)
    draws = np.array([binomial_by_inversion(n, p, float(x)) for x in u])
    counts = np.bincount(draws, minlength=n + 1)
    expected = stats.binom.pmf(np.arange(n + 1), n, p) * u.size
    keep = expected > 5  # chi-square on the cells with enough mass
    chi2 = float(np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep]))
    assert stats.chi2.sf(chi2, int(keep.sum()) - 1) > 1e-3
    assert abs(draws.mean() - n * p) < 4 * math.sqrt(n * p * (1 - p) / u.size) + 1e-12


def test_binomial_by_inversion_edges() -> None:
    assert binomial_by_inversion(5, 0.0, 0.9) == 0
    assert binomial_by_inversion(5, 1.0, 0.1) == 5
    assert binomial_by_inversion(0, 0.4, 0.5) == 0
    assert binomial_by_inversion(INVERSION_MAX_TRIALS + 1, 0.4, 0.5) is None


def test_scalar_twt_wait_is_the_vectorised_one_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    times = np.concatenate(
        [
            rng.uniform(0.0, 100.0, 3000),
            np.arange(500) * 0.1 + 0.002,  # the control timeline
            np.arange(200) * 0.19,  # window starts (rounding)
            np.arange(200) * 0.19 - 1e-12,
        ]
    )
    for twt in (
        {"wake_interval": 0.19},
        {"wake_interval": 0.1, "wake_duration": 0.01, "phase": 0.003},
        {"enabled": False},
    ):
        config = LinkConfig.from_dict({"twt": twt}).twt
        vector = twt_wait(times, config)
        scalar = np.array([twt_wait_scalar(float(t), config) for t in times])
        assert np.array_equal(scalar[:, 0], vector.wait)
        assert np.array_equal(scalar[:, 1], vector.since_start)


def constant(value: float) -> Callable[[], float]:
    """A uniform source that always gives ``value`` (to feed known uniforms)."""

    def uniform() -> float:
        return value

    return uniform


def test_scalar_grid_table_choice_is_the_vectorised_one() -> None:
    config = LinkConfig.from_dict({"contention": {"n_stations": 32}})
    model = ContentionModel(config, np.random.default_rng(3))
    rng = np.random.default_rng(4)
    k = rng.integers(1, 120, 4000)
    pick = rng.random(4000)
    vector = model.tabulated_contenders(k, pick)
    scalar = [
        model.tabulated_contender(int(a), constant(float(b))) for a, b in zip(k, pick, strict=True)
    ]
    assert np.array_equal(vector, scalar)


def test_scheduler_same_generator_same_outcomes_bit_for_bit() -> None:
    config = LinkConfig.from_dict({"twt": {"wake_interval": 0.19}, "burst": {"model": "geometric"}})
    runs = []
    for _ in range(2):
        scheduler = LinkScheduler(config, child_rng(9, "sched"))
        runs.append([scheduler.transmit(0.1 * k + 0.002) for k in range(1500)])
    assert runs[0] == runs[1]
    other = LinkScheduler(config, child_rng(10, "sched"))
    assert [other.transmit(0.1 * k + 0.002) for k in range(1500)] != runs[0]
