"""OFDMA episodes and samplers: hand-built cases, and the fast path against the event path."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.stats import ks_2samp

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.draws import UniformBlocks
from wifi6_link_emulator.model import COMPONENTS, LatencyModel
from wifi6_link_emulator.mu_scheduler import OfdmaAirtime
from wifi6_link_emulator.ofdma import (
    OfdmaLatencyModel,
    OfdmaSamples,
    OfdmaTables,
    simulate_scheduled,
    simulate_uora,
    window_deferral,
)
from wifi6_link_emulator.ofdma_events import OfdmaOutcome, scheduled_episode, uora_episode
from wifi6_link_emulator.scheduler import LinkScheduler

ACCESS = 50e-6  # a fixed channel-access delay of the AP for the hand-built cases [s]


def _config(**access: Any) -> LinkConfig:
    return LinkConfig.from_dict({"access": {"mode": "ofdma", **access}})


def test_ten_frames_need_two_triggers_without_errors() -> None:
    air = OfdmaAirtime(_config())
    nine, one = air.exchange(9), air.exchange(1)
    run = simulate_scheduled(10, air, np.array([ACCESS]), 0.0, 7, np.random.default_rng(1), 3)
    service = run.service.reshape(3, 10)
    np.testing.assert_allclose(service[:, :9], ACCESS + nine.delivery)
    second = ACCESS + nine.exchange + ACCESS + one.delivery
    np.testing.assert_allclose(service[:, 9], second)
    assert not run.dropped.any() and (run.attempts == 1).all()
    uniform = UniformBlocks(np.random.default_rng(2)).next
    for robot, expected in ((0, ACCESS + nine.delivery), (8, ACCESS + nine.delivery), (9, second)):
        episode = scheduled_episode(10, robot, air, [ACCESS], 0.0, 7, uniform)
        assert episode.service == pytest.approx(expected)
        assert episode.block_ack == pytest.approx(
            air.exchange(9 if robot < 9 else 1).response + air.sifs
        )


def test_triggers_wait_for_the_next_wake_window() -> None:
    # window 0.5 ms: the first Trigger (sent at 50 us) fits, the second (at 530.4 us) does not
    air = OfdmaAirtime(_config())
    nine, one = air.exchange(9), air.exchange(1)
    duration, interval = 0.0005, 0.1
    run = simulate_scheduled(10, air, np.array([ACCESS]), 0.0, 7, np.random.default_rng(1), 2)
    since = np.zeros(run.service.size)
    shift = window_deferral(run, since, duration, interval).reshape(2, 10)
    np.testing.assert_allclose(shift[:, :9], 0.0)
    np.testing.assert_allclose(shift[:, 9], interval - (ACCESS + nine.exchange))
    late = run.service.reshape(2, 10)[:, 9] + shift[:, 9]
    np.testing.assert_allclose(late, interval + ACCESS + one.delivery)
    uniform = UniformBlocks(np.random.default_rng(2)).next
    window = (duration, interval)
    episode = scheduled_episode(10, 9, air, [ACCESS], 0.0, 7, uniform, 0.0, window)
    assert episode.service == pytest.approx(interval + ACCESS + one.delivery)
    assert episode.deferral == pytest.approx(interval - (ACCESS + nine.exchange))
    # released 0.46 ms into the window: even the first Trigger (at 0.51 ms) waits, and the
    # second one waits for the window after that
    since = np.full(run.service.size, 0.00046)
    twice = window_deferral(run, since, duration, interval).reshape(2, 10)
    np.testing.assert_allclose(twice[:, :9], interval - 0.00046)
    np.testing.assert_allclose(twice[:, 9], 2 * interval - 0.00046 - (ACCESS + nine.exchange))
    episode = scheduled_episode(10, 0, air, [ACCESS], 0.0, 7, uniform, 0.00046, window)
    assert episode.service == pytest.approx(interval - 0.00046 + ACCESS + nine.delivery)


def test_every_attempt_failing_drops_at_the_retry_limit() -> None:
    air = OfdmaAirtime(_config())
    run = simulate_scheduled(3, air, np.array([ACCESS]), 1.0, 4, np.random.default_rng(1), 2)
    assert run.dropped.all() and (run.attempts == 4).all()
    # four Triggers of 3 users, the frames dropped at the end of the last one
    np.testing.assert_allclose(run.service, 4 * (ACCESS + air.exchange(3).exchange))
    uniform = UniformBlocks(np.random.default_rng(2)).next
    episode = scheduled_episode(3, 1, air, [ACCESS], 1.0, 4, uniform)
    assert episode.dropped and episode.attempts == 4
    assert episode.service == pytest.approx(4 * (ACCESS + air.exchange(3).exchange))


def test_lone_uora_station_sends_at_the_first_trigger() -> None:
    air = OfdmaAirtime(_config(uplink_access="uora"))
    run = simulate_uora(1, air, np.array([ACCESS]), 0.0, 7, 0.1, np.random.default_rng(1), 50)
    # OBO <= OCWmin 7 <= 9 RA-RUs: transmits on the first Trigger, alone
    np.testing.assert_allclose(run.service, ACCESS + air.random_access.delivery)
    uniform = UniformBlocks(np.random.default_rng(2)).next
    assert uora_episode(1, 0, air, [ACCESS], 0.0, 7, 0.1, uniform).service == pytest.approx(
        ACCESS + air.random_access.delivery
    )


@pytest.mark.parametrize(("triggers", "window"), [(1, math.inf), (8, 0.0002)])
def test_uora_leftovers_wait_for_the_next_round(triggers: int, window: float) -> None:
    # one RA-RU, one Trigger per round (by count, or the only one sent inside a 0.2 ms
    # wake window: the second would be sent at 280.8 us), two stations: one success a round
    air = OfdmaAirtime(_config(uplink_access="uora", max_users=1, uora_triggers=triggers))
    rng = np.random.default_rng(3)
    run = simulate_uora(2, air, np.array([ACCESS]), 0.0, 7, 0.1, rng, 400, window)
    delivered = run.service[~run.dropped]
    rounds = np.floor(delivered / 0.1)
    within = delivered - rounds * 0.1
    np.testing.assert_allclose(within, ACCESS + air.random_access.delivery, atol=1e-12)
    assert rounds.max() >= 1  # some frames collided and went again in a later round
    for row in np.floor(run.service.reshape(400, 2) / 0.1):
        assert row[0] != row[1]  # two successes never share the single RA-RU of a round


@pytest.mark.parametrize(
    ("access", "k"),
    [({}, 1), ({}, 6), ({}, 23), ({"direction": "downlink"}, 11), ({"uplink_access": "uora"}, 5)],
)
def test_vectorised_episodes_equal_the_stepped_ones(access: dict[str, Any], k: int) -> None:
    config = _config(**access)
    rng = np.random.default_rng(11)
    contention = ContentionModel(config, rng)
    tables = OfdmaTables(config, contention, rng)
    per = contention.per[0]
    assert 0.1 < per < 0.4  # frame errors matter here (the default working point)
    uora = access.get("uplink_access") == "uora"
    args = (tables.airtime, tables.access_delays, per, 7)
    rows = 20000
    if uora:
        run = simulate_uora(k, *args, 0.1, rng, rows)
    else:
        run = simulate_scheduled(k, *args, rng, rows)
    # the frames of one episode share its Triggers: one frame per episode, independent samples
    pick = np.arange(rows) * k + rng.integers(0, k, rows)
    service, dropped = run.service[pick], run.dropped[pick]
    uniform = UniformBlocks(np.random.default_rng(12)).next
    stepped = []
    for _ in range(6000):
        robot = min(int(uniform() * k), k - 1)
        a = (k, robot, tables.airtime, tables.access_delays.tolist(), per, 7)
        ep = uora_episode(*a, 0.1, uniform) if uora else scheduled_episode(*a, uniform)
        stepped.append(math.nan if ep.dropped else ep.service)
    event = np.array(stepped)
    fast, stepped_ok = service[~dropped], event[~np.isnan(event)]
    assert ks_2samp(fast, stepped_ok).pvalue > 1e-3
    se = math.hypot(
        fast.std() / math.sqrt(fast.size), stepped_ok.std() / math.sqrt(stepped_ok.size)
    )
    assert abs(fast.mean() - stepped_ok.mean()) < 4 * se
    assert np.mean(np.isnan(event)) == pytest.approx(dropped.mean(), abs=0.01)


@pytest.mark.parametrize(
    "link",
    [
        {"contention": {"n_stations": 8}},
        {"contention": {"n_stations": 16, "other_traffic": "poisson"}},
        {
            "contention": {"n_stations": 12},
            "twt": {"enabled": False},
            "access": {"direction": "downlink"},
        },
        {"contention": {"n_stations": 6}, "twt": {"wake_interval": 0.19}},
        {"contention": {"n_stations": 6}, "access": {"uplink_access": "uora"}},
        # 0.6 ms windows: one or two Triggers fit, the rest wait for the next windows
        {
            "contention": {"n_stations": 16},
            "twt": {"wake_duration": 0.0006},
            "traffic": {"compute_time": 0.0003},
        },
    ],
)
def test_fast_path_agrees_with_event_path(link: dict[str, Any]) -> None:
    data = {**link, "access": {"mode": "ofdma", **link.get("access", {})}}
    config = LinkConfig.from_dict(data)
    fast = OfdmaLatencyModel(config, np.random.default_rng(21), table_samples=65536)
    arrivals = config.traffic.compute_time + 0.1 * np.arange(4000)
    a = fast.sample_at(arrivals)
    # one channel model (its PER comes from random fading realisations) for both paths
    scheduler = LinkScheduler(config, np.random.default_rng(22), fast.contention)
    outcomes = [scheduler.transmit(t) for t in arrivals]
    b = np.array([o.delay for o in outcomes])
    da, db = a.delay[~a.dropped], b[~np.isnan(b)]
    # the same process: equal laws (KS), means within 4 standard errors, equal loss
    assert ks_2samp(da, db).pvalue > 1e-3
    se = math.hypot(da.std() / math.sqrt(da.size), db.std() / math.sqrt(db.size))
    assert abs(da.mean() - db.mean()) < 4 * se
    assert a.dropped.mean() == pytest.approx(np.isnan(b).mean(), abs=0.01)


def test_components_sum_and_the_block_ack_is_reported_apart() -> None:
    config = LinkConfig.from_dict(
        {
            "access": {"mode": "ofdma"},
            "contention": {"n_stations": 32},
            "twt": {"wake_interval": 0.19},
        }
    )
    samples = LatencyModel(config, np.random.default_rng(3)).sample(5000)
    assert isinstance(samples, OfdmaSamples)
    ok = ~samples.dropped
    total = sum(samples.components[name][ok] for name in COMPONENTS)
    np.testing.assert_allclose(total, samples.delay[ok], rtol=0, atol=1e-12)
    assert (samples.components["twt"][ok] > 0).mean() > 0.9  # 190 ms against h = 100 ms
    assert (samples.block_ack[ok] > 0).all()
    outcome = LinkScheduler(config, np.random.default_rng(4)).transmit(0.0)
    assert isinstance(outcome, OfdmaOutcome) and outcome.block_ack > 0
    assert sum(outcome.components.values()) == pytest.approx(outcome.delay)


def test_uora_without_twt_waits_for_the_trigger_rounds() -> None:
    config = LinkConfig.from_dict(
        {
            "access": {"mode": "ofdma", "uplink_access": "uora", "trigger_interval": 0.004},
            "twt": {"enabled": False},
            "contention": {"n_stations": 2},
            "traffic": {"compute_time": 0.001},
        }
    )
    samples = LatencyModel(config, np.random.default_rng(5)).sample(400)
    ok = ~samples.dropped
    # sent at 1 ms past a round start: 3 ms to the next round, then the random access
    assert (samples.components["backoff"][ok] >= 0.003 - 1e-9).all()
    assert np.median(samples.delay[ok]) < 0.0045


def test_geometric_burst_replays_the_episode_in_the_event_path() -> None:
    config = LinkConfig.from_dict(
        {
            "access": {"mode": "ofdma"},
            "burst": {"model": "geometric", "p": 0.02},
            "contention": {"other_traffic": "saturated"},
        }
    )
    scheduler = LinkScheduler(config, np.random.default_rng(6))
    delays = np.array([scheduler.transmit(0.1 * i).delay for i in range(300)])
    # bursts of mean 50 packets, k = n_stations always: nearly every packet repeats the last
    assert np.mean(delays[1:] == delays[:-1]) > 0.9
    free = LinkScheduler(config.updated({"burst": {"model": "none"}}), np.random.default_rng(6))
    others = np.array([free.transmit(0.1 * i).delay for i in range(300)])
    assert np.mean(others[1:] == others[:-1]) < 0.5
