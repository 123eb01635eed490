"""Change detection on delay streams of the link model: 8 -> 32 stations, and none.

The streams are S2switch's link (8 STAs, TWT 100 ms = h, aligned: the delays are
contention and service alone) sampled on the control timeline, fed to the monitor
tick by tick as the robot's reports come back. The 8 -> 32 STA switch moves the
delays from d_bar 0.23 ms to 4.1 ms (delta_P99 1.2 -> 6 ms), below the outlier
test's 2 ms floor; the exceedance test finds it. Measured on this model
(docs/controller.md, "Change detection"): declared 1.1-1.3 s after the switch in 12
of 12 draws; in one hour of each stationary stream (8 STAs, 32 STAs,
8 STAs with Geometric bursts): 0, 1 and 1 false alarms, at most one per hour.
"""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.model import LatencyModel
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.monitor import LatencyMonitor
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_common.rng import child_rng

H = 0.1
SEND_OFFSET = 0.002
DETECTION_DELAY = 1.5
"""Largest time from the switch to the declaration allowed here [s] (measured 1.1-1.3)."""


def link_delays(changes: dict, count: int, seed: int, tag: str) -> np.ndarray:
    """``count`` delays [s] (NaN: lost) of S2switch's link with ``changes``, one per tick."""
    link: LinkConfig = load_scenario("S2switch").link.updated(changes)
    model = LatencyModel(link, child_rng(seed, "monitor-test", tag), contention_tables(link, seed))
    sends = np.arange(count) * H + SEND_OFFSET
    samples = model.sample(count, arrival_times=sends)
    return np.where(samples.dropped, np.nan, samples.delay)


def declarations(delays: np.ndarray) -> tuple[LatencyMonitor, list[float]]:
    """Feed the stream tick by tick; the monitor and the ticks at which it declared [s]."""
    monitor = LatencyMonitor(MonitorConfig(enabled=True), H)
    sends = np.arange(delays.size) * H + SEND_OFFSET
    arrivals = sends + delays
    order = np.argsort(np.where(np.isnan(arrivals), np.inf, arrivals))
    reported, declared = 0, []
    for k, send in enumerate(sends):
        tick = float(send - SEND_OFFSET)
        while reported < order.size and arrivals[order[reported]] <= tick:
            monitor.received(int(order[reported]), float(arrivals[order[reported]]))
            reported += 1
        if monitor.update(tick).changes > len(declared):
            declared.append(tick)
        monitor.sent(k, float(send))
    return monitor, declared


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_eight_to_thirty_two_stations_is_declared_within_the_stated_delay(seed: int) -> None:
    switch = 15.0
    before = link_delays({}, 150, seed, "before")
    after = link_delays({"contention": {"n_stations": 32}}, 100, seed, "after")
    monitor, declared = declarations(np.concatenate([before, after]))
    assert monitor.changes == 1 and len(declared) == 1
    # placed at the first exceedance of the count: the switch, or within the block
    # before it (an 8-STA delay above the bound)
    block = MonitorConfig().change_block * H
    assert switch - block <= monitor.change_times[0] <= declared[0]
    assert 0.0 < declared[0] - switch <= DETECTION_DELAY
    # the window then holds the new link alone (sends of the last 4 s, the last one
    # not reported yet)
    late = monitor.update(switch + 9.9)
    assert late.d_bar == pytest.approx(float(np.nanmean(after[-41:-1])), rel=1e-9)


@pytest.mark.parametrize(
    ("changes", "minutes"),
    [({}, 5), ({"burst": {"model": "geometric"}}, 5)],
    ids=["8sta", "8sta-geometric-bursts"],
)
def test_a_stationary_stream_raises_no_false_alarm(changes: dict, minutes: int) -> None:
    monitor, _ = declarations(link_delays(changes, round(minutes * 60 / H), 12, "stationary"))
    assert monitor.changes == 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "changes",
    [{}, {"contention": {"n_stations": 32}}, {"burst": {"model": "geometric"}}],
    ids=["8sta", "32sta", "8sta-geometric-bursts"],
)
def test_an_hour_of_a_stationary_stream_raises_at_most_one_false_alarm(changes: dict) -> None:
    """The stated rate: at most one false alarm per hour (measured: 0, 1 and 1)."""
    monitor, _ = declarations(link_delays(changes, round(3600 / H), 5, "hour"))
    assert monitor.changes <= 1
