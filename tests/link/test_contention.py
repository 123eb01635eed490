"""EDCA contention simulator against Bianchi's fixed point and simple closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import (
    ContentionModel,
    EdcaParameters,
    bianchi_fixed_point,
    simulate_contention,
)
from wifi6_link_emulator.phy import airtime

AIR = airtime(LinkConfig.from_dict({}).phy)
BE = EdcaParameters(aifsn=3, cw_min=15, cw_max=1023, slot=9e-6, sifs=16e-6)


def test_access_category_parameters() -> None:
    config = LinkConfig.from_dict({"contention": {"access_category": "BE"}})
    edca = EdcaParameters.from_config(config.contention, AIR)
    assert math.isclose(edca.aifs, 43e-6)
    assert list(edca.contention_windows(8)) == [15, 31, 63, 127, 255, 511, 1023, 1023]
    paper = EdcaParameters.from_config(LinkConfig.from_dict({}).contention, AIR)
    assert math.isclose(paper.aifs, 34e-6)  # DIFS
    assert list(paper.contention_windows(5)) == [16, 33, 67, 128, 128]


@pytest.mark.parametrize("n", [8, 32])
def test_saturated_collision_probability_matches_bianchi(n: int) -> None:
    rng = np.random.default_rng(2024 + n)
    run = simulate_contention(
        n,
        BE,
        AIR.exchange,
        AIR.failed_exchange,
        0.0,
        10_000,
        rng,
        n_rows=32,
        saturated=True,
        n_rounds=3000,
        warm_up_rounds=300,
    )
    _, p = bianchi_fixed_point(n, BE.contention_windows(7))
    assert run.n_attempts > 50_000
    assert abs(run.collision_probability - p) < 0.015, (run.collision_probability, p)


def test_bianchi_fixed_point_values() -> None:
    # Bianchi's chain: tau = 2(1-2p) / ((1-2p)(W+1) + pW(1-(2p)^m)), p = 1 - (1-tau)^(n-1)
    tau, p = bianchi_fixed_point(10, [31 * 2**i + 2**i - 1 for i in range(6)])
    w, m = 32, 5
    closed = 2 * (1 - 2 * p) / ((1 - 2 * p) * (w + 1) + p * w * (1 - (2 * p) ** m))
    assert math.isclose(tau, closed, rel_tol=1e-9)
    assert math.isclose(p, 1 - (1 - tau) ** 9, rel_tol=1e-9)
    assert bianchi_fixed_point(1, [15])[1] == 0.0


def test_single_station_backoff_is_uniform_over_cw_min() -> None:
    rng = np.random.default_rng(1)
    run = simulate_contention(1, BE, AIR.exchange, AIR.failed_exchange, 0.0, 7, rng, 20000)
    backoff_slots = (run.service - BE.aifs - AIR.exchange) / BE.slot
    assert run.collision_probability == 0.0 and not run.dropped.any()
    assert np.allclose(backoff_slots, np.round(backoff_slots), atol=1e-6)
    assert backoff_slots.min() > -1e-6 and backoff_slots.max() < 15 + 1e-6
    assert abs(backoff_slots.mean() - 7.5) < 0.1


def test_frame_errors_cause_retries_and_drops() -> None:
    rng = np.random.default_rng(3)
    run = simulate_contention(1, BE, AIR.exchange, AIR.failed_exchange, 0.5, 4, rng, 20000)
    # attempts ~ truncated geometric; a drop after 4 failures: 0.5^4
    assert abs(run.dropped.mean() - 0.5**4) < 0.01
    assert (run.attempts[run.dropped] == 4).all()
    delivered_mean = sum(j * 0.5**j for j in range(1, 5)) / (1 - 0.5**4)
    assert abs(run.attempts[~run.dropped].mean() - delivered_mean) < 0.03
    always = simulate_contention(1, BE, AIR.exchange, AIR.failed_exchange, 1.0, 7, rng, 100)
    assert always.dropped.all()


def test_more_contenders_wait_longer() -> None:
    model = ContentionModel(LinkConfig.from_dict({}), np.random.default_rng(4))
    means = [float(np.mean(model.table(k).service[~model.table(k).dropped])) for k in (1, 8, 32)]
    assert means[0] < means[1] < means[2]
    # all k stations start together: the mean is about half the k exchanges
    assert means[2] > 16 * AIR.exchange


def test_tables_do_not_depend_on_build_order() -> None:
    config = LinkConfig.from_dict({})
    first = ContentionModel(config, np.random.default_rng(12))
    second = ContentionModel(config, np.random.default_rng(12))
    a5 = first.table(5).service
    first.table(3)
    second.table(3)
    second.table(9)
    assert np.array_equal(second.table(5).service, a5)
    assert first.table(3).service.mean() < first.table(5).service.mean()


def test_general_fixed_point_matches_the_papers_custom_windows() -> None:
    # CW 16, 33, 67, 128 (no power-of-two windows): the general chain, not Bianchi's closed form
    paper = EdcaParameters(aifsn=2, cw_min=16, cw_max=128, slot=9e-6, sifs=16e-6)
    run = simulate_contention(
        8,
        paper,
        AIR.exchange,
        AIR.failed_exchange,
        0.0,
        10_000,
        np.random.default_rng(13),
        n_rows=32,
        saturated=True,
        n_rounds=3000,
        warm_up_rounds=300,
    )
    _, p = bianchi_fixed_point(8, paper.contention_windows(5))
    assert abs(run.collision_probability - p) < 0.015, (run.collision_probability, p)


def test_tabulated_contenders_keep_the_mean() -> None:
    model = ContentionModel(
        LinkConfig.from_dict({"contention": {"n_stations": 32}}), np.random.default_rng(15)
    )
    rng = np.random.default_rng(16)
    small = np.arange(1, 17)
    assert np.array_equal(model.tabulated_contenders(small, rng.random(16)), small)
    for k in (17, 21, 30, 59):
        picks = model.tabulated_contenders(np.full(40_000, k), rng.random(40_000))
        assert abs(picks.mean() - k) < 0.1
        assert np.unique(picks).size <= 2 and abs(picks - k).max() <= k / 6


@pytest.mark.parametrize(("k", "per", "retry_limit"), [(1, 0.3, 4), (8, 0.02, 7), (32, 0.1, 3)])
def test_attempt_clock_episodes_match_the_round_stepper(
    k: int, per: float, retry_limit: int
) -> None:
    # the fast episode simulator and the round-by-round reference: one process, other draws
    paper = EdcaParameters(aifsn=2, cw_min=16, cw_max=128, slot=9e-6, sifs=16e-6)
    runs = [
        simulate_contention(
            k,
            paper,
            AIR.exchange,
            AIR.failed_exchange,
            per,
            retry_limit,
            np.random.default_rng(21 + k),
            n_rows=math.ceil(40_000 / k),
            round_stepper=stepper,
        )
        for stepper in (False, True)
    ]
    clock, rounds = runs
    assert clock.service.size == rounds.service.size == math.ceil(40_000 / k) * k
    assert stats.ks_2samp(clock.service, rounds.service).pvalue > 0.01
    assert abs(clock.dropped.mean() - rounds.dropped.mean()) < 0.01
    assert abs(clock.attempts.mean() - rounds.attempts.mean()) < 0.02 * rounds.attempts.mean()
    assert abs(clock.collision_probability - rounds.collision_probability) < 0.01
    # a frame's service ends after its own attempts: at least AIFS + exchange each
    assert (clock.service >= clock.attempts * paper.aifs + AIR.exchange - 1e-12).all()


def test_attempt_clock_episode_of_two_stations_by_hand() -> None:
    # CW 1 (two backoff values): both stations draw, the process is small enough to check
    edca = EdcaParameters(aifsn=2, cw_min=1, cw_max=1, slot=9e-6, sifs=16e-6)
    run = simulate_contention(
        2, edca, 100e-6, 50e-6, 0.0, 255, np.random.default_rng(5), n_rows=20_000
    )
    assert not run.dropped.any()
    # a round: the two draws differ with probability 1/2 (then the one at 0 sends after
    # AIFS, the other, counted down at that AIFS boundary, right after the next AIFS);
    # equal draws collide and both redraw: geometric(1/2) rounds, 2 attempts on average
    assert abs(run.attempts.mean() - 2.0) < 0.03
    no_collision = run.service[run.attempts == 1]
    assert no_collision.min() == pytest.approx(edca.aifs + 100e-6)
    assert no_collision.max() == pytest.approx(2 * edca.aifs + 200e-6)
    assert np.unique(np.round(no_collision / 1e-7)).size == 2


def test_saturated_run_follows_long_frames_to_their_end() -> None:
    # 16 counted rounds per row; a frame that began in them is followed however long
    # it takes (before: cut at the last round, so no long service and few drops)
    run = simulate_contention(
        32,
        BE,
        AIR.exchange,
        AIR.failed_exchange,
        0.0,
        7,
        np.random.default_rng(9),
        n_rows=64,
        saturated=True,
        n_rounds=20,
        warm_up_rounds=4,
    )
    assert run.service.max() > 30 * AIR.exchange
    assert run.dropped.any()
