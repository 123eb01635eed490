"""Round-robin RU scheduler and UORA backoff on hand-built cases."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from wifi6_link_emulator.mu_scheduler import RoundRobinScheduler, UoraStation


def test_round_robin_serves_in_ring_order_and_wraps() -> None:
    rr = RoundRobinScheduler(12, 4)
    everyone = range(12)
    served = [rr.next_trigger(everyone) for _ in range(4)]
    assert [a.stations for a in served if a] == [
        (0, 1, 2, 3),
        (4, 5, 6, 7),
        (8, 9, 10, 11),
        (0, 1, 2, 3),
    ]
    assert all(a is not None and a.ru_tones == 52 for a in served)


def test_round_robin_pointer_moves_past_the_last_served() -> None:
    rr = RoundRobinScheduler(5, 3)
    assert rr.next_trigger(range(5)).stations == (0, 1, 2)  # type: ignore[union-attr]
    assert rr.pointer == 3
    assert rr.next_trigger(range(5)).stations == (3, 4, 0)  # type: ignore[union-attr]
    assert rr.next_trigger(range(5)).stations == (1, 2, 3)  # type: ignore[union-attr]


def test_round_robin_only_stations_with_data_and_failed_ones_come_back() -> None:
    rr = RoundRobinScheduler(10, 2)
    first = rr.next_trigger({9, 2, 5})
    assert first is not None
    assert (first.stations, first.ru_tones, first.ru_index) == ((2, 5), 106, (0, 1))
    # 5 delivered, 2 failed: the ring continues at 6 -> 9, then wraps to 2
    second = rr.next_trigger({2, 9})
    assert second is not None and second.stations == (9, 2)
    third = rr.next_trigger({7})
    assert third is not None and (third.stations, third.ru_tones) == ((7,), 242)
    assert rr.next_trigger(set()) is None


def test_ru_size_follows_the_number_served() -> None:
    for pending, tones in ((1, 242), (2, 106), (3, 52), (4, 52), (5, 26), (9, 26)):
        alloc = RoundRobinScheduler(20, 9).next_trigger(range(pending))
        assert alloc is not None and alloc.ru_tones == tones
    fixed = RoundRobinScheduler(20, 2, 106).next_trigger(range(20))
    assert fixed is not None and (fixed.stations, fixed.ru_tones) == ((0, 1), 106)
    with pytest.raises(ValueError):
        RoundRobinScheduler(20, 5, 52)


def test_round_robin_is_fair_under_random_backlogs() -> None:
    rng = np.random.default_rng(4)
    rr = RoundRobinScheduler(16, 9)
    served: Counter[int] = Counter()
    backlog = set(range(16))  # always backlogged
    for _ in range(1600):
        alloc = rr.next_trigger(backlog)
        assert alloc is not None and len(alloc.stations) == 9
        served.update(alloc.stations)
    counts = [served[s] for s in range(16)]
    assert max(counts) - min(counts) <= 1
    # stations that come and go: nobody waits more than one ring turn while it has data
    waiting: dict[int, int] = {}
    for _ in range(2000):
        with_data = {s for s in range(16) if rng.random() < 0.6} | set(waiting)
        alloc = rr.next_trigger(with_data)
        if alloc is None:
            continue
        for s in with_data:
            waiting[s] = waiting.get(s, 0) + 1
        for s in alloc.stations:
            waiting.pop(s, None)
        assert all(w <= 2 for w in waiting.values())  # 16 stations, 9 per Trigger


def _uniforms(values: list[float]) -> Callable[[], float]:
    it: Iterator[float] = iter(values)
    return lambda: next(it)


def test_uora_obo_counts_down_by_the_ra_rus() -> None:
    # OCW 7: OBO = floor(u (OCW + 1)); u = 0.99 -> 7
    station = UoraStation(7, 31, _uniforms([0.99, 0.5]))
    assert station.obo == 7
    assert station.on_trigger(4) is None  # 7 > 4: OBO -> 3
    assert station.obo == 3
    assert station.on_trigger(4) == 2  # 3 <= 4: OBO 0, RA-RU floor(0.5 x 4)
    assert station.obo == 0
    assert station.on_trigger(0) is None  # no eligible RA-RU: unchanged
    assert station.obo == 0


def test_uora_ocw_doubles_on_failure_and_resets_on_success() -> None:
    station = UoraStation(7, 31, _uniforms([0.0] + [0.999] * 6))
    assert (station.ocw, station.obo) == (7, 0)
    station.on_failure()
    assert (station.ocw, station.obo) == (15, 15)
    station.on_failure()
    assert (station.ocw, station.obo) == (31, 31)
    station.on_failure()
    assert (station.ocw, station.obo) == (31, 31)  # capped at OCWmax
    # OBO 31 with 9 RA-RUs: 22, 13, 4, then transmits
    assert [station.on_trigger(9) for _ in range(3)] == [None, None, None]
    assert station.obo == 4
    assert station.on_trigger(9) == 8
    station.on_success()
    assert (station.ocw, station.obo) == (7, 7)


def test_uora_initial_obo_is_uniform_on_zero_to_ocw_min() -> None:
    rng = np.random.default_rng(9)
    draws = Counter(UoraStation(7, 31, lambda: float(rng.random())).obo for _ in range(16000))
    assert set(draws) == set(range(8))
    assert all(abs(c / 16000 - 1 / 8) < 0.012 for c in draws.values())
