"""The lockstep of simulated time: event sequences in, decisions out (no ROS)."""

from __future__ import annotations

import dataclasses

import pytest

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    Finish,
    LogProgress,
    PublishClock,
    PublishOdometry,
    Start,
    Warn,
)
from unicycle_sim.lockstep import Lockstep, LockstepConfig, Wait
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.wire import NS

MS = NS // 1000
H = 100 * MS  # control period
ODOM = 20 * MS  # odometry period (50 Hz)
SEND = 2 * MS  # the controller's send offset


BASE = LockstepConfig(dt_ns=H, odom_period_ns=ODOM, timeout=2.0)


def _config(**changes: object) -> LockstepConfig:
    return dataclasses.replace(BASE, **changes)


def _published(actions: list[Action]) -> list[tuple[str, int]]:
    """The publications among ``actions``: ("odom" | "clock", time [ns])."""
    out = []
    for action in actions:
        if isinstance(action, PublishOdometry):
            out.append(("odom", action.time_ns))
        elif isinstance(action, PublishClock):
            out.append(("clock", action.time_ns))
    return out


def _status(lockstep: Lockstep, tick: int) -> None:
    lockstep.on_status(tick, tick * H + SEND)


def _started(**changes: object) -> tuple[Lockstep, list[Action]]:
    lockstep = Lockstep(_config(**changes))
    assert lockstep.step(0.0, ready=False) == []
    assert not lockstep.started
    return lockstep, lockstep.step(0.0, ready=True)


# -- configuration -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dt_ns", 0),
        ("odom_period_ns", -1),
        ("end_ns", 0),
        ("timeout", 0.0),
        ("handshake_period", float("nan")),
        ("handshake_timeout", -1.0),
        ("progress_every", 0),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"lockstep.{field}") as error:
        _config(**{field: value})
    assert isinstance(error.value, WifiNmpcError)


# -- odometry straight to the controller ---------------------------------------------------
def test_handshake_repeats_clock_and_odometry_of_zero_until_tick_0_is_answered() -> None:
    lockstep, actions = _started()
    assert actions == [Start(0), PublishOdometry(0), PublishClock(0)]
    assert lockstep.waiting == Wait("status", 0)
    assert lockstep.step(0.1) == []  # within the handshake period: nothing
    assert lockstep.step(0.2) == [PublishOdometry(0), PublishClock(0)]
    assert lockstep.step(0.3) == []
    _status(lockstep, 0)
    # answered: the clock moves to the command's send instant, and waits for its record
    assert lockstep.step(0.31) == [AdvanceTo(SEND), PublishClock(SEND)]
    assert lockstep.waiting == Wait("record", 1)


@pytest.mark.parametrize("clock_at_odometry", [False, True])
def test_one_control_period_send_record_delivery_odometry_tick(clock_at_odometry: bool) -> None:
    lockstep, _ = _started(clock_at_odometry=clock_at_odometry)
    # at an odometry instant alone nobody waits: /clock there only when asked for
    odom_20, odom_40, odom_60 = (
        [("odom", t), ("clock", t)] if clock_at_odometry else [("odom", t)]
        for t in (20 * MS, 40 * MS, 60 * MS)
    )
    _status(lockstep, 0)
    lockstep.step(0.0)  # send instant
    assert lockstep.step(0.01) == []  # no record yet: the clock stays
    assert lockstep.on_record(0, 0, 50 * MS) == []
    assert _published(lockstep.step(0.02)) == odom_20
    assert lockstep.due(0.02)  # no wait there: the next step follows at once
    assert _published(lockstep.step(0.03)) == odom_40
    # the delivery: the clock alone, then the Twist is waited for
    assert lockstep.step(0.04) == [AdvanceTo(50 * MS), PublishClock(50 * MS)]
    assert lockstep.waiting == Wait("delivery", 1)
    assert lockstep.step(0.05) == []
    lockstep.on_command()
    assert _published(lockstep.step(0.06)) == odom_60
    lockstep.step(0.07)
    # tick 1: odometry before the clock, then the status is waited for
    assert lockstep.step(0.08) == [AdvanceTo(H), PublishOdometry(H), PublishClock(H)]
    assert lockstep.waiting == Wait("status", 1)
    assert lockstep.now_ns == H


def test_zero_delay_delivery_is_waited_for_at_once() -> None:
    lockstep, _ = _started()
    _status(lockstep, 0)
    lockstep.step(0.0)
    lockstep.on_record(0, 0, SEND)  # due now
    assert lockstep.step(0.01) == [AdvanceTo(SEND), PublishClock(SEND)]
    assert lockstep.waiting == Wait("delivery", 1)


def test_a_missing_answer_ends_with_a_warning_after_the_timeout() -> None:
    lockstep, _ = _started()
    _status(lockstep, 0)
    lockstep.step(10.0)  # send instant, waits for the record
    assert lockstep.step(11.9) == []
    actions = lockstep.step(12.0)
    assert isinstance(actions[0], Warn)
    assert "no ('record', 1) within 2 s at t = 0.002 s; going on" in actions[0].message
    assert _published(actions[1:]) == [("odom", 20 * MS)]
    assert lockstep.timeouts == 1  # counted: the plant fails such a run (exit 1)


def test_a_late_delivery_is_reported_and_not_waited_for() -> None:
    lockstep, _ = _started()
    _status(lockstep, 0)
    lockstep.step(0.0)
    (warning,) = lockstep.on_record(0, 0, 1 * MS)
    assert isinstance(warning, Warn) and "announced too late" in warning.message
    assert _published(lockstep.step(0.01)) == [("odom", 20 * MS)]


def test_deliveries_of_a_further_link_stop_the_clock_without_a_wait() -> None:
    lockstep, _ = _started()
    _status(lockstep, 0)
    lockstep.step(0.0)
    lockstep.on_record(0, 0, None)  # the command dropped
    lockstep.on_record(2, 0, 7 * MS)
    assert lockstep.step(0.01) == [AdvanceTo(7 * MS), PublishClock(7 * MS)]
    assert lockstep.waiting is None
    assert _published(lockstep.step(0.02)) == [("odom", 20 * MS)]


def test_the_run_ends_at_end_time_with_a_last_odometry_and_no_clock() -> None:
    lockstep, _ = _started(end_ns=H)
    _status(lockstep, 0)
    lockstep.step(0.0)
    lockstep.on_record(0, 0, None)
    for wall in (0.01, 0.02, 0.03, 0.04):
        lockstep.step(wall)
    assert lockstep.step(0.05) == [AdvanceTo(H), PublishOdometry(H), Finish()]
    assert lockstep.finished
    assert lockstep.step(0.06) == []


def test_progress_every_n_ticks() -> None:
    lockstep, _ = _started(odom_period_ns=H, progress_every=2)
    progress = []
    wall = 0.0
    for tick in range(5):
        _status(lockstep, tick)
        wall += 0.01
        lockstep.step(wall)  # send instant
        lockstep.on_record(0, tick, None)
        wall += 0.01
        actions = lockstep.step(wall)  # the next tick
        progress.append(LogProgress() in actions)
    assert progress == [False, True, False, True, False]  # ticks 2 and 4


# -- odometry over a second link (graph.link_odom) -----------------------------------------
def test_odometry_link_start_waits_for_the_record_then_the_delivery_and_tick_0() -> None:
    lockstep, actions = _started(odom_through_link=True)
    # the clock first (the link stamps the arrival with it), then the odometry of t0
    assert actions == [Start(0), PublishClock(0), PublishOdometry(0)]
    assert lockstep.step(0.01) == []  # no record of the odometry yet
    lockstep.on_record(1, 0, 1 * MS)
    assert lockstep.step(0.02) == [AdvanceTo(1 * MS), PublishClock(1 * MS)]
    assert lockstep.waiting == Wait("handshake", 0)
    _status(lockstep, 0)
    assert lockstep.step(0.03) == []  # the plant has not seen the delivered odometry yet
    lockstep.on_odometry_delivered(0)
    # tick 0's command leaves at its send time
    assert lockstep.step(0.04) == [AdvanceTo(SEND), PublishClock(SEND)]
    assert lockstep.waiting == Wait("record", 1)


def _past_handshake(**changes: object) -> Lockstep:
    lockstep, _ = _started(odom_through_link=True, **changes)
    lockstep.on_record(1, 0, 1 * MS)
    lockstep.step(0.0)
    _status(lockstep, 0)
    lockstep.on_odometry_delivered(0)
    lockstep.step(0.0)  # send instant
    lockstep.on_record(0, 0, None)
    return lockstep


def test_odometry_link_clock_stops_at_a_delivery_until_the_plant_sees_it() -> None:
    """The flaky graph run: odometry delivered just before a tick reaches the controller first."""
    lockstep = _past_handshake()
    seqs = {20 * MS: 1, 40 * MS: 2, 60 * MS: 3, 80 * MS: 4}
    deliveries = {80 * MS: 99 * MS}  # odometry of 80 ms delivered at 99 ms, 1 ms before tick 1
    for stamp, seq in seqs.items():
        actions = lockstep.step(0.0)
        assert _published(actions) == [("clock", stamp), ("odom", stamp)]
        assert lockstep.waiting == Wait("odom_record", seq + 1)
        assert lockstep.step(0.0) == []  # the clock waits for the link's record
        lockstep.on_record(1, seq, deliveries.get(stamp))  # None: dropped
    assert lockstep.step(0.0) == [AdvanceTo(99 * MS), PublishClock(99 * MS)]
    assert lockstep.waiting == Wait("odom_delivery", 2)
    for wall in (0.1, 0.5, 1.9):
        assert lockstep.step(wall) == []  # not past the delivery before the plant sees it
    lockstep.on_odometry_delivered(80 * MS)
    assert lockstep.step(1.95) == [AdvanceTo(H), PublishClock(H), PublishOdometry(H)]
    assert lockstep.waiting == Wait("status", 1)


def test_odometry_link_tick_waits_for_every_odometry_record_and_delivery() -> None:
    lockstep = _past_handshake(odom_period_ns=H)  # odometry only at the ticks
    lockstep.step(0.0)  # tick 1: clock, odometry
    _status(lockstep, 1)
    assert lockstep.step(0.0) == []  # status there, the odometry's record not
    lockstep.on_record(1, 1, 150 * MS)
    actions = lockstep.step(0.0)
    assert actions[:2] == [AdvanceTo(SEND + H), PublishClock(SEND + H)]  # tick 1's send
    lockstep.on_record(0, 1, None)
    assert lockstep.step(0.0) == [AdvanceTo(150 * MS), PublishClock(150 * MS)]
    lockstep.on_odometry_delivered(H)
    assert _published(lockstep.step(0.0)) == [("clock", 2 * H), ("odom", 2 * H)]


def test_odometry_link_a_dropped_odometry_is_not_waited_for() -> None:
    lockstep = _past_handshake()
    lockstep.step(0.0)  # odometry of 20 ms
    lockstep.on_record(1, 1, None)
    assert _published(lockstep.step(0.0)) == [("clock", 40 * MS), ("odom", 40 * MS)]


def test_odometry_link_odometry_delivered_before_it_is_due_counts() -> None:
    lockstep = _past_handshake()
    lockstep.step(0.0)  # odometry of 20 ms
    lockstep.on_odometry_delivered(20 * MS)  # seen before its record (zero delay)
    lockstep.on_record(1, 1, 20 * MS)
    assert lockstep.step(0.0) == [AdvanceTo(20 * MS), PublishClock(20 * MS)]
    assert _published(lockstep.step(0.0)) == [("clock", 40 * MS), ("odom", 40 * MS)]


def test_odometry_link_ticks_before_the_first_status_are_not_waited_for() -> None:
    lockstep, _ = _started(odom_through_link=True, odom_period_ns=H)
    lockstep.on_record(1, 0, 150 * MS)  # the odometry of t0 takes longer than h
    # tick 1 comes first; the controller has no odometry and skips it
    assert _published(lockstep.step(0.0)) == [("clock", H), ("odom", H)]
    assert lockstep.waiting == Wait("odom_record", 2)
    lockstep.on_record(1, 1, 160 * MS)
    assert lockstep.step(0.0) == [AdvanceTo(150 * MS), PublishClock(150 * MS)]
    assert lockstep.waiting == Wait("handshake", 0)


def test_odometry_link_handshake_publishes_the_odometry_of_t0_again() -> None:
    """The first delivery was lost to the controller: the odometry of t0 goes again."""
    lockstep, _ = _started(odom_through_link=True)
    lockstep.on_record(1, 0, 1 * MS)
    lockstep.step(10.0)
    lockstep.on_odometry_delivered(0)
    assert lockstep.step(10.1) == []
    # no status within the handshake period: the odometry of t0 again, at 1 ms, no clock
    assert lockstep.step(10.2) == [PublishOdometry(0)]
    assert lockstep.waiting == Wait("odom_record", 2)
    lockstep.on_record(1, 1, 1_500_000)
    assert lockstep.step(10.3) == [AdvanceTo(1_500_000), PublishClock(1_500_000)]
    assert lockstep.waiting == Wait("handshake", 0)
    lockstep.on_odometry_delivered(0)
    _status(lockstep, 0)
    assert lockstep.step(10.4) == [AdvanceTo(SEND), PublishClock(SEND)]


def test_odometry_link_handshake_repeats_back_off() -> None:
    lockstep, _ = _started(odom_through_link=True, handshake_period=0.25)
    repeats = []
    wall = 0.0
    for seq in range(4):
        lockstep.on_record(1, seq, None)  # every odometry of t0 dropped
        assert lockstep.step(wall) == []  # the record is in: hold the clock
        while not lockstep.step(wall):
            wall += 0.125
        repeats.append(wall)
    # 0.25 s after the first, then 0.5 s, 1 s, 2 s after the one before
    assert repeats == [0.25, 0.75, 1.75, 3.75]
    assert lockstep.now_ns == 0


def test_odometry_link_dropped_odometry_of_t0_holds_the_clock_and_goes_again() -> None:
    lockstep, _ = _started(odom_through_link=True)
    lockstep.on_record(1, 0, None)  # the link dropped it
    assert lockstep.step(0.0) == []  # the clock holds at 0
    assert lockstep.waiting == Wait("handshake", 0)
    assert lockstep.now_ns == 0
    assert lockstep.step(0.2) == [PublishOdometry(0)]


def test_odometry_link_handshake_gives_up_after_its_timeout() -> None:
    lockstep, _ = _started(odom_through_link=True, handshake_timeout=1.0)
    wall = 0.0
    seq = 0
    while True:
        if lockstep.waiting == Wait("odom_record", seq + 1):
            lockstep.on_record(1, seq, None)
            seq += 1
        wall += 0.1
        actions = lockstep.step(wall)
        if any(isinstance(a, Warn) for a in actions):
            break
        assert wall < 2.0
    assert "no ('handshake', 0) within 1 s" in str(actions[0])
    assert 0.9 <= wall <= 1.1
    # the run goes on without tick 0: the odometry of 20 ms
    assert _published(actions[1:]) == [("clock", 20 * MS), ("odom", 20 * MS)]


def test_without_odometry_link_its_deliveries_are_not_waited_for() -> None:
    lockstep, _ = _started()
    lockstep.on_odometry_delivered(0)  # ignored
    _status(lockstep, 0)
    lockstep.step(0.0)
    lockstep.on_record(0, 0, None)
    lockstep.on_record(1, 0, 5 * MS)  # link 1 is just a further link here
    assert lockstep.step(0.0) == [AdvanceTo(5 * MS), PublishClock(5 * MS)]
    assert lockstep.waiting is None
