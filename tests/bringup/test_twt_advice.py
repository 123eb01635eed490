"""TWT advice: from the model's own delays to the model sweep's best point; the link follows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi6_link_emulator.schedule import LinkSchedule, ScheduledLink, follow_advice, hop_schedulers
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_mpc_controller.adaptation import DelayFigures
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_mpc_controller.online import OnlineMonitor
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.twt_advice import advise_from_commands, best_point, model_point, twt_sweep
from wifi_nmpc_common.monitor_wire import (
    MONITOR_STATUS_NAME,
    MonitorKey,
    monitor_advice,
    monitor_values,
)
from wifi_nmpc_common.wire import NS

SEND_OFFSET = 0.002  # [s] after each tick


def _model_run(phase: float, commands: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sends, arrivals, ticks) of S2's link with its wake schedule at ``phase`` [s]."""
    scenario = load_scenario("S2")
    link = scenario.link.updated({"twt": {"phase": phase}})
    scheduler = LinkScheduler(link, rollout_link_rng(2, 0), contention_tables(link, 2))
    ticks = np.arange(commands) * 0.1
    sends = ticks + SEND_OFFSET
    arrivals = np.array(
        [
            s + o.delay if o.delivered else math.nan
            for s, o in ((s, scheduler.transmit(s)) for s in sends)
        ]
    )
    return sends, arrivals, ticks


def test_advice_on_the_models_own_run_is_the_sweeps_best_point() -> None:
    scenario = load_scenario("S2").replace(
        link=load_scenario("S2").link.updated({"twt": {"phase": 0.04}})
    )
    sends, arrivals, ticks = _model_run(0.04)
    assert np.nanmean(arrivals - sends) > 0.03  # misaligned: the commands wait
    report = advise_from_commands(sends, arrivals, ticks, scenario, packets=600)
    assert report.advice is not None and report.advised is not None
    assert report.advice.measured_interval == pytest.approx(0.1)
    # the model's own sweep over intervals and wake offsets, at the run's send offsets
    link = scenario.link.updated({"twt": {"wake_duration": report.advice.duration}})
    sweep = twt_sweep(link, 0.1, np.full(8, SEND_OFFSET), [0.1, 0.19, 0.25], packets=600)
    best = best_point(sweep)
    assert report.advised.interval == pytest.approx(best.interval)
    assert report.advised.wake_offset == pytest.approx(best.wake_offset, abs=1e-9)
    assert report.advised.delta_p99 == pytest.approx(best.delta_p99)
    # and it is the aligned figure: the command goes out inside the service period
    assert best.d_bar < 0.002 and report.current is not None and report.current.d_bar > 0.03
    # the controller's own advice (no model) lands inside the service period too
    own = model_point(link, 0.1, np.full(8, SEND_OFFSET), 0.1, report.advice.wake_offset, 600, 1)
    assert own.d_bar < 0.002


def test_the_link_follows_the_advice_in_the_monitor_status() -> None:
    base = load_scenario("S2").link.updated({"twt": {"phase": 0.04}})
    (link,) = hop_schedulers(base, {"changes": []}, 2, 0, ["cmd"])
    assert isinstance(link, ScheduledLink)
    online = OnlineMonitor(
        MonitorConfig(enabled=True, source="oracle", advice_after=1.0), 0.1, DelayFigures(0, 0, 0)
    )
    origin_ns = 5 * NS  # the link's model timeline starts 5 s into the node clock
    applied = None
    for k in range(40):
        tick = 5.0 + 0.1 * k
        online.tick(tick)
        send = tick + SEND_OFFSET
        online.sent(k, send)
        outcome = link.transmit(send - 5.0)
        online.observe(k, send, send + outcome.delay if outcome.delivered else None)
        values = monitor_values(online.status_values())
        named = {MONITOR_STATUS_NAME: values}
        result = follow_advice(link, named, round(tick * NS), origin_ns, 0.002)
        applied = applied or result
    assert applied is not None
    interval, phase, duration = applied
    assert interval == pytest.approx(0.1)
    # the new wake start leads the send (2 ms after the tick) by the margin
    assert (SEND_OFFSET - phase) % 0.1 == pytest.approx(0.0015, abs=1e-6)
    assert duration >= 0.003 - 1e-9
    assert len(link.renegotiations) == 1  # the same advice again changes nothing
    late = [link.transmit(5.0 + 0.1 * k + SEND_OFFSET).delay for k in range(10)]
    assert max(late) < 0.005
    assert monitor_advice({MonitorKey.ADVICE_INTERVAL: "nan"}) is None


def test_without_changes_the_hops_are_the_plain_schedulers() -> None:
    base = load_scenario("S2").link
    cmd, odom = hop_schedulers(base, {}, 2, 0, ["cmd", "odom"])
    plain = LinkScheduler(base, rollout_link_rng(2, 0), contention_tables(base, 2))
    sends = np.arange(50) * 0.1 + 0.002
    assert [cmd.transmit(s).delay for s in sends] == [plain.transmit(s).delay for s in sends]
    assert isinstance(odom, LinkScheduler)
    assert hop_schedulers(base.updated({"enabled": False}), {}, 2, 0, ["cmd"]) == [None]
    schedule = LinkSchedule.from_list(base, None)
    assert not schedule.changes
