"""Link changes mid-run: the schedule's validation and the link that follows it."""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.schedule import LinkSchedule, ScheduledLink
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_nmpc_common.errors import ConfigError

SEED = 4
SENDS = np.arange(200) * 0.1 + 0.002  # [s]


def _delays(link: LinkScheduler | ScheduledLink) -> np.ndarray:
    return np.array([link.transmit(float(t)).delay for t in SENDS])


def test_without_changes_the_link_is_the_plain_scheduler_bit_for_bit() -> None:
    base = LinkConfig.from_dict({})
    tables = contention_tables(base, SEED)
    plain = LinkScheduler(base, rollout_link_rng(SEED, 3), tables)
    scheduled = ScheduledLink(LinkSchedule.from_list(base, None), SEED, 3, tables)
    assert np.array_equal(_delays(plain), _delays(scheduled), equal_nan=True)


def test_the_wake_interval_switches_at_the_given_time() -> None:
    base = LinkConfig.from_dict({})
    schedule = LinkSchedule.from_list(
        base, [{"at": 10.0, "link": {"twt": {"wake_interval": 0.19}}}]
    )
    assert schedule.config_at(9.99).twt.wake_interval == 0.1
    assert schedule.config_at(10.0).twt.wake_interval == 0.19
    delays = _delays(ScheduledLink(schedule, SEED, 0))
    before, after = delays[SENDS < 10.0], delays[SENDS >= 10.0]
    plain = _delays(LinkScheduler(base, rollout_link_rng(SEED, 0), contention_tables(base, SEED)))
    # before the change: exactly the base link's outcomes; after: S3's sawtooth
    assert np.array_equal(before, plain[SENDS < 10.0], equal_nan=True)
    assert np.nanmax(before) < 0.02 and np.nanmax(after) > 0.15
    assert 0.07 < np.nanmean(after) < 0.12


def test_more_stations_after_the_change_lengthen_the_contention() -> None:
    base = LinkConfig.from_dict({})  # the stations wake together at each service period
    schedule = LinkSchedule.from_list(
        base, [{"at": 10.0, "link": {"contention": {"n_stations": 32}}}]
    )
    delays = _delays(ScheduledLink(schedule, SEED, 0))
    assert schedule.configs[1].contention.n_stations == 32
    assert np.nanmean(delays[SENDS >= 10.0]) > 2.0 * np.nanmean(delays[SENDS < 10.0])


@pytest.mark.parametrize(
    ("entries", "field"),
    [
        ([{"at": 5.0, "link": {}}, {"at": 5.0, "link": {}}], "link_changes[1].at"),
        ([{"at": -1.0, "link": {}}], "link_changes[0].at"),
        ([{"at": 1.0}], "link_changes[0]"),
        ([{"at": 1.0, "link": {"twt": {"wake_interval": -0.1}}}], "link_changes[0].link.twt"),
        ({"at": 1.0}, "link_changes"),
    ],
)
def test_bad_changes_are_refused_naming_the_entry(entries: object, field: str) -> None:
    with pytest.raises(ConfigError) as caught:
        LinkSchedule.from_list(LinkConfig.from_dict({}), entries)  # type: ignore[arg-type]
    assert str(caught.value).startswith(field)
    assert "\n" not in str(caught.value)


def test_the_schedule_round_trips() -> None:
    base = LinkConfig.from_dict({})
    entries = [{"at": 10.0, "link": {"twt": {"wake_interval": 0.19}}}]
    schedule = LinkSchedule.from_list(base, entries)
    assert schedule.to_list() == entries
    assert LinkSchedule.from_list(base, schedule.to_list()) == schedule
