"""LatencyModel: ideal link, resonance from timing, contention with station count, queueing."""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.model import LatencyModel, queue_delays
from wifi6_link_emulator.statistics import latency_statistics
from wifi_nmpc_common.rng import child_rng


def stats_at(interval: float, n: int = 8, packets: int = 2000, seed: int = 1) -> object:
    config = LinkConfig.from_dict(
        {"twt": {"wake_interval": interval}, "contention": {"n_stations": n}}
    )
    samples = LatencyModel(config, child_rng(seed, "test", n, interval)).sample(packets)
    return latency_statistics(samples.delay, samples.dropped)


def test_disabled_link_is_ideal() -> None:
    samples = LatencyModel(
        LinkConfig.from_dict({"enabled": False}), np.random.default_rng(0)
    ).sample(100)
    assert np.all(samples.delay == 0.0) and not samples.dropped.any()


def test_resonance_from_timing() -> None:
    aligned = [stats_at(sp) for sp in (0.05, 0.1)]
    drifting = stats_at(0.19)
    for s in aligned:
        assert s.delta_p99 < 5e-3  # type: ignore[attr-defined]
    assert 80e-3 < drifting.delta_p99 < 100e-3  # type: ignore[attr-defined]
    assert drifting.delta_p99 / aligned[1].delta_p99 >= 20  # type: ignore[attr-defined]


def test_32_stations_contend_longer_than_8() -> None:
    s8, s32 = stats_at(0.1, 8), stats_at(0.1, 32)
    assert s32.mean > 2 * s8.mean  # type: ignore[attr-defined]


def test_components_sum_to_delay_and_seed_reproduces() -> None:
    config = LinkConfig.from_dict({"twt": {"wake_interval": 0.19}})
    a = LatencyModel(config, child_rng(3, "x")).sample(3000)
    b = LatencyModel(config, child_rng(3, "x")).sample(3000)
    assert np.array_equal(a.delay, b.delay, equal_nan=True)
    total = sum(a.components.values())
    ok = ~a.dropped
    assert np.allclose(total[ok], a.delay[ok])
    assert np.all(a.components["phy"][ok] > 0) and np.all(a.components["backoff"][ok] >= 0)
    # d_TWT spreads over [0, SP - wake duration]
    twt = a.components["twt"][ok]
    assert twt.min() == 0.0 and 0.17 < twt.max() <= 0.185 + 1e-9


def test_given_arrival_times_are_used() -> None:
    config = LinkConfig.from_dict({"twt": {"wake_interval": 0.1, "wake_duration": 0.01}})
    model = LatencyModel(config, np.random.default_rng(4))
    late = model.sample(0, arrival_times=np.full(500, 0.05) + np.arange(500) * 0.1)
    assert np.allclose(late.components["twt"][~late.dropped], 0.05)
    unsorted = model.sample(0, arrival_times=[0.35, 0.05, 0.2])
    assert np.allclose(unsorted.components["twt"], [0.05, 0.05, 0.0])


def test_queue_delays_is_the_lindley_recursion() -> None:
    rng = np.random.default_rng(5)
    start = np.sort(rng.uniform(0, 1, 500))
    service = rng.exponential(0.004, 500)
    loop = np.zeros(500)
    free = -np.inf
    for i in range(500):
        begin = max(start[i], free)
        loop[i] = begin - start[i]
        free = begin + service[i]
    assert np.allclose(queue_delays(start, service), loop)


def test_shared_contention_model_must_match() -> None:
    config = LinkConfig.from_dict({})
    tables = ContentionModel(config, np.random.default_rng(6))
    LatencyModel(config.updated({"twt": {"wake_interval": 0.19}}), np.random.default_rng(7), tables)
    with pytest.raises(ValueError, match="another"):
        LatencyModel(
            config.updated({"contention": {"n_stations": 32}}), np.random.default_rng(8), tables
        )


def test_saturated_and_poisson_traffic_and_bursts_run() -> None:
    for contention in ({"other_traffic": "saturated"}, {"other_traffic": "poisson"}):
        config = LinkConfig.from_dict({"contention": contention, "twt": {"enabled": False}})
        s = LatencyModel(config, np.random.default_rng(9)).sample(2000)
        assert np.nanmin(s.delay) > 0
    burst = LinkConfig.from_dict({"twt": {"enabled": False}, "burst": {"model": "geometric"}})
    s = LatencyModel(burst, np.random.default_rng(10)).sample(20000)
    backoff = s.components["backoff"]
    ok = ~np.isnan(backoff)
    assert np.corrcoef(backoff[ok][:-1], backoff[ok][1:])[0, 1] > 0.5
    ge = LinkConfig.from_dict(
        {"twt": {"enabled": False}, "burst": {"model": "gilbert_elliott", "bad_snr_drop_db": 15}}
    )
    s_ge = LatencyModel(ge, np.random.default_rng(11)).sample(20000)
    plain = LatencyModel(ge.updated({"burst": {"model": "none"}}), np.random.default_rng(11))
    assert np.nanmean(s_ge.attempts) > np.nanmean(plain.sample(20000).attempts)
