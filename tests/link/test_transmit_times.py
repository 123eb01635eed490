"""LinkScheduler.transmit_times: a whole flow at once, bit for bit the per-packet calls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.schedule import LinkSchedule, ScheduledLink
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng

BURSTS = {
    "gilbert_elliott": {
        "model": "gilbert_elliott",
        "p_good_to_bad": 0.2,
        "p_bad_to_good": 0.3,
        "bad_snr_drop_db": 10.0,
    },
    "geometric": {"model": "geometric", "p": 0.3},
}


def _link(burst: str, twt: bool) -> LinkConfig:
    return LinkConfig.from_dict(
        {
            "contention": {"n_stations": 3},
            "twt": {"enabled": twt, "wake_interval": 0.05, "wake_duration": 0.01},
            "burst": BURSTS[burst],
            "channel": {"snr_db": 16.0},
        }
    )


def _arrivals(seed: int) -> list[float]:
    # bursts of packets inside and outside the windows, equal times included
    gaps = np.random.default_rng(seed).exponential(0.004, 400)
    gaps[::7] = 0.0
    return np.cumsum(gaps).tolist()


@pytest.mark.parametrize("burst", sorted(BURSTS))
@pytest.mark.parametrize("twt", [True, False])
def test_a_flow_at_once_is_the_packets_one_by_one(burst: str, twt: bool) -> None:
    config = _link(burst, twt)
    tables = contention_tables(config, 4)
    one = LinkScheduler(config, child_rng(4, "one"), tables)
    many = LinkScheduler(config, child_rng(4, "one"), tables)
    arrivals = _arrivals(5)
    outcomes = [one.transmit(t) for t in arrivals[:250]]
    delays, delivered = many.transmit_times(arrivals[:250])
    assert delivered == [o.delivered for o in outcomes]
    assert not all(delivered) and any(delivered)  # losses and deliveries both tested
    expected = [o.delay for o in outcomes]
    assert np.array_equal(np.array(delays), np.array(expected), equal_nan=True)
    # the state continues: the next packets are the same too
    rest = [one.transmit(t) for t in arrivals[250:]]
    more = many.transmit_times(arrivals[250:])
    assert np.array_equal(np.array(more[0]), [o.delay for o in rest], equal_nan=True)
    assert one.busy_until == many.busy_until


def test_a_scheduled_link_splits_the_flow_at_its_changes() -> None:
    base = _link("gilbert_elliott", True)
    schedule = LinkSchedule.from_list(base, [{"at": 0.6, "link": {"twt": {"enabled": False}}}])
    one, many = (ScheduledLink(schedule, 6, 0, contention_tables(base, 6)) for _ in range(2))
    arrivals = _arrivals(7)
    outcomes = [one.transmit(t) for t in arrivals]
    delays, delivered = many.transmit_times(arrivals)
    assert delivered == [o.delivered for o in outcomes]
    assert np.array_equal(np.array(delays), [o.delay for o in outcomes], equal_nan=True)


def test_a_bad_arrival_is_refused_before_any_packet_is_sent() -> None:
    config = _link("gilbert_elliott", True)
    scheduler = LinkScheduler(config, child_rng(8, "bad"), contention_tables(config, 8))
    with pytest.raises(ConfigError, match="arrival_time"):
        scheduler.transmit_times([0.1, 0.05])
    with pytest.raises(ConfigError, match="arrival_time"):
        scheduler.transmit_times([0.1, math.inf])
    assert scheduler.busy_until == -math.inf
