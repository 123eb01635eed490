"""Misuse of the link model's API: a ConfigError naming the argument, never a silent result."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import EdcaParameters, bianchi_fixed_point, simulate_contention
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.phy import airtime
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi_nmpc_common.errors import ConfigError

CONFIG = LinkConfig.from_dict({"twt": {"enabled": False}})
AIR = airtime(CONFIG.phy)
BE = EdcaParameters(aifsn=3, cw_min=15, cw_max=1023, slot=9e-6, sifs=16e-6)


def contention(**changes: object) -> None:
    args: dict[str, object] = {
        "n_stations": 4,
        "edca": BE,
        "success_time": AIR.exchange,
        "failure_time": AIR.failed_exchange,
        "per": 0.1,
        "retry_limit": 7,
        "rng": np.random.default_rng(0),
        "n_rows": 8,
    }
    simulate_contention(**(args | changes))  # type: ignore[arg-type]


def model() -> LatencyModel:
    return LatencyModel(CONFIG, np.random.default_rng(1))


def scheduler_going_back() -> None:
    scheduler = LinkScheduler(CONFIG, np.random.default_rng(2))
    scheduler.transmit(1.0)
    scheduler.transmit(0.5)


CASES: list[tuple[str, Callable[[], object]]] = [
    ("n_packets", lambda: model().sample(-5)),
    ("n_packets", lambda: model().sample(2.5)),  # type: ignore[arg-type]
    ("arrival_times", lambda: model().sample(0, arrival_times=[0.1, math.nan])),
    ("arrival_times", lambda: model().sample(0, arrival_times=[-1.0])),
    ("arrival_time", lambda: LinkScheduler(CONFIG, np.random.default_rng(3)).transmit(math.nan)),
    ("arrival_time", lambda: LinkScheduler(CONFIG, np.random.default_rng(3)).transmit(math.inf)),
    ("arrival_time", scheduler_going_back),
    ("edca.cw_max", lambda: EdcaParameters(3, 31, 15, 9e-6, 16e-6)),
    ("n_stations", lambda: contention(n_stations=0)),
    ("per", lambda: contention(per=1.5)),
    ("retry_limit", lambda: contention(retry_limit=0)),
    ("n_rows", lambda: contention(n_rows=0)),
    ("n_stations", lambda: bianchi_fixed_point(0, [15, 31])),
    ("contention_windows", lambda: bianchi_fixed_point(4, [])),
]


@pytest.mark.parametrize(("field", "call"), CASES)
def test_misuse_names_the_argument(field: str, call: Callable[[], object]) -> None:
    with pytest.raises(ConfigError) as info:
        call()
    assert info.value.field == field


def test_equal_arrival_times_and_a_reset_clock_are_fine() -> None:
    scheduler = LinkScheduler(CONFIG, np.random.default_rng(4))
    scheduler.transmit(1.0)
    assert scheduler.transmit(1.0).delivered in (True, False)
    scheduler.reset()
    scheduler.transmit(0.0)
