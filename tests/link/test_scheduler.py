"""LinkScheduler: real arrival times, state between calls, agreement with the sampler."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.statistics import latency_statistics
from wifi_nmpc_common.rng import child_rng


def test_disabled_link_is_ideal() -> None:
    out = LinkScheduler(
        LinkConfig.from_dict({"enabled": False}), np.random.default_rng(0)
    ).transmit(1.23)
    assert out.delivered and out.delay == 0.0


def test_twt_wait_comes_from_the_arrival_time() -> None:
    config = LinkConfig.from_dict({"twt": {"wake_interval": 0.1, "wake_duration": 0.01}})
    scheduler = LinkScheduler(config, np.random.default_rng(1))
    out = scheduler.transmit(0.03)  # doze: waits for the window at 0.1
    assert math.isclose(out.components["twt"], 0.07)
    assert out.delivered and out.delay >= 0.07 + out.components["phy"]
    inside = scheduler.transmit(1.005)
    assert inside.components["twt"] == 0.0


def test_a_packet_queues_behind_the_previous_one() -> None:
    config = LinkConfig.from_dict({"twt": {"enabled": False}, "contention": {"n_stations": 1}})
    scheduler = LinkScheduler(config, np.random.default_rng(2))
    first = scheduler.transmit(0.0)
    second = scheduler.transmit(1e-6)
    assert second.components["queue"] > 0
    assert math.isclose(second.components["queue"], scheduler_start_gap(first, 1e-6), rel_tol=1e-9)
    scheduler.reset()
    assert scheduler.transmit(0.0).components["queue"] == 0.0


def scheduler_start_gap(first: object, arrival: float) -> float:
    # the first frame occupies the MAC up to the end of its ACK, but not for the
    # receiver's AGC settling
    comps = first.components  # type: ignore[attr-defined]
    return comps["twt"] + comps["backoff"] + comps["phy"] + first.ack - arrival  # type: ignore[attr-defined]


def test_a_frame_queued_in_the_doze_goes_out_in_the_same_window() -> None:
    config = LinkConfig.from_dict({"twt": {"wake_interval": 0.19, "wake_duration": 0.005}})
    scheduler = LinkScheduler(config, np.random.default_rng(3))
    first = scheduler.transmit(0.2)  # waits for the window at 0.38
    second = scheduler.transmit(0.3)  # also waits for 0.38, then behind the first
    assert math.isclose(first.components["twt"], 0.18)
    assert math.isclose(second.components["twt"], 0.08)
    assert second.components["queue"] > 0
    assert second.delay < 0.1  # not pushed to the window after


SHARED_CASES = [
    {"twt": {"wake_interval": 0.19}},
    {"twt": {"wake_interval": 0.2}, "contention": {"other_traffic": "poisson"}},
    {
        "twt": {"wake_interval": 0.1, "agreement": "individual", "wake_offsets": 4},
        "contention": {"n_stations": 32},
        "traffic": {"compute_time": 0.002},
    },
    {
        "twt": {"enabled": False},
        "contention": {
            "access_category": "BE",
            "other_load_mbps": 2.0,
            "other_frame_bytes": [1036],
        },
    },
    {
        "twt": {"enabled": False},
        "contention": {"n_stations": 32, "other_traffic": "saturated"},
    },
]


@pytest.mark.parametrize("link", SHARED_CASES)
def test_matches_the_sampler_statistically(link: dict[str, object]) -> None:
    """The event-driven path and the vectorised sampler: the same law (two-sample KS)."""
    config = LinkConfig.from_dict(link)
    n = 3000
    scheduler = LinkScheduler(config, child_rng(4, "sched"))
    period, offset = config.traffic.control_period, config.traffic.compute_time
    outcomes = [scheduler.transmit(k * period + offset) for k in range(n)]
    delays = np.array([o.delay for o in outcomes])
    samples = LatencyModel(config, child_rng(4, "model")).sample(n)
    ok_s, ok_m = ~np.isnan(delays), ~samples.dropped
    assert stats.ks_2samp(delays[ok_s], samples.delay[ok_m]).pvalue > 1e-3
    s_sched = latency_statistics(delays)
    s_model = latency_statistics(samples.delay, samples.dropped)
    assert abs(s_sched.loss_rate - s_model.loss_rate) < 0.01 + 0.2 * s_model.loss_rate


def test_burst_state_carries_across_calls() -> None:
    config = LinkConfig.from_dict(
        {"twt": {"enabled": False}, "burst": {"model": "geometric", "p": 0.1}}
    )
    scheduler = LinkScheduler(config, np.random.default_rng(5))
    backoff = np.array([scheduler.transmit(0.1 * k).components["backoff"] for k in range(4000)])
    ok = ~np.isnan(backoff)
    assert np.corrcoef(backoff[ok][:-1], backoff[ok][1:])[0, 1] > 0.6
    iid = LinkScheduler(config.updated({"burst": {"model": "none"}}), np.random.default_rng(5))
    plain = np.array([iid.transmit(0.1 * k).components["backoff"] for k in range(4000)])
    assert abs(np.corrcoef(plain[:-1], plain[1:])[0, 1]) < 0.1
