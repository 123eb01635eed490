"""The lockstep of simulated time: event sequences in, decisions out (no ROS)."""

from __future__ import annotations

import dataclasses

import pytest

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    AnnounceSend,
    Finish,
    LogProgress,
    PublishClock,
    PublishManifest,
    PublishObstacles,
    PublishOdometry,
    Start,
    Warn,
)
from unicycle_sim.lockstep import Lockstep
from unicycle_sim.lockstep_config import LockstepConfig, Wait
from wifi_nmpc_common.errors import ConfigError, WifiNmpcError
from wifi_nmpc_common.tick_manifest import TickManifest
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


def _manifest(
    tick: int, odom: int | None, obstacles: int | None = None, echoes: int = 0
) -> PublishManifest:
    """The manifest of tick ``tick``: what the controller must hold before it solves it."""
    return PublishManifest(TickManifest(tick * H, odom, obstacles, echoes))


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
    # the odometry and the clock of 0, then the manifest of tick 0: it must hold that odometry
    assert actions == [Start(0), PublishOdometry(0), PublishClock(0), _manifest(0, 0)]
    assert lockstep.waiting == Wait("status", 0)
    assert lockstep.step(0.1) == []  # within the handshake period: nothing
    assert lockstep.step(0.2) == [PublishOdometry(0), PublishClock(0), _manifest(0, 0)]
    assert lockstep.step(0.3) == []
    _status(lockstep, 0)
    # answered: the clock moves to the command's send instant (announced to the link: it
    # stamps command 0 with it), and waits for its record
    assert lockstep.step(0.31) == [AdvanceTo(SEND), AnnounceSend(0, 0, SEND), PublishClock(SEND)]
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
    lockstep.on_command(echoed=True)
    assert _published(lockstep.step(0.06)) == odom_60
    lockstep.step(0.07)
    # tick 1: odometry before the clock, the manifest (the odometry of the tick, the echo of
    # the command delivered), then the status is waited for
    tick_1 = [AdvanceTo(H), PublishOdometry(H), PublishClock(H), _manifest(1, H, echoes=1)]
    assert lockstep.step(0.08) == tick_1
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
def test_odometry_link_start_publishes_the_odometry_of_t0_once_and_repeats_the_clock() -> None:
    """The handshake: no repeat of the odometry through the link (it would draw again)."""
    lockstep, actions = _started(odom_through_link=True)
    # the clock first (the link stamps the arrival with it), then the odometry of t0
    assert actions == [Start(0), PublishClock(0), AnnounceSend(1, 0, 0), PublishOdometry(0)]
    # the manifest of tick 0 waits for the odometry's record (a delay of 0 would be seen)
    assert lockstep.waiting == Wait("flow_record", 1)
    assert lockstep.step(0.1) == []
    lockstep.on_record(1, 0, 90 * MS)
    assert lockstep.step(0.15) == [_manifest(0, None)]  # nothing delivered by t0
    assert lockstep.waiting == Wait("status", 0)
    assert lockstep.step(0.2) == [PublishClock(0), _manifest(0, None)]  # no odometry again
    # the controller skips tick 0 (no odometry arrived by t0): a status without send time
    lockstep.on_status(0, None)
    # nothing sent at tick 0: straight on to the odometry of 20 ms
    odometry = [AnnounceSend(1, 1, ODOM), PublishOdometry(ODOM)]  # its send instant first
    assert lockstep.step(0.3) == [AdvanceTo(ODOM), PublishClock(ODOM), *odometry]
    assert lockstep.waiting == Wait("flow_record", 2)


def _past_handshake(**changes: object) -> Lockstep:
    """Tick 0 skipped by the controller (the odometry of t0 delivered at 1 ms)."""
    lockstep, _ = _started(odom_through_link=True, **changes)
    lockstep.on_status(0, None)
    lockstep.on_record(1, 0, 1 * MS)
    assert lockstep.step(0.0) == [_manifest(0, None)]
    assert lockstep.step(0.0) == [AdvanceTo(1 * MS), PublishClock(1 * MS)]
    lockstep.on_odometry_delivered(0)
    return lockstep


def test_odometry_link_clock_stops_at_a_delivery_until_the_plant_sees_it() -> None:
    """The flaky graph run: odometry delivered just before a tick reaches the controller first."""
    lockstep = _past_handshake()
    seqs = {20 * MS: 1, 40 * MS: 2, 60 * MS: 3, 80 * MS: 4}
    deliveries = {80 * MS: 99 * MS}  # odometry of 80 ms delivered at 99 ms, 1 ms before tick 1
    for stamp, seq in seqs.items():
        actions = lockstep.step(0.0)
        assert _published(actions) == [("clock", stamp), ("odom", stamp)]
        assert lockstep.waiting == Wait("flow_record", seq + 1)
        assert lockstep.step(0.0) == []  # the clock waits for the link's record
        lockstep.on_record(1, seq, deliveries.get(stamp))  # None: dropped
    assert lockstep.step(0.0) == [AdvanceTo(99 * MS), PublishClock(99 * MS)]
    assert lockstep.waiting == Wait("flow_delivery", 2)
    for wall in (0.1, 0.5, 1.9):
        assert lockstep.step(wall) == []  # not past the delivery before the plant sees it
    lockstep.on_odometry_delivered(80 * MS)
    odometry = [AnnounceSend(1, 5, H), PublishOdometry(H)]
    assert lockstep.step(1.95) == [AdvanceTo(H), PublishClock(H), *odometry]
    assert lockstep.waiting == Wait("flow_record", 6)  # the tick's odometry: its record
    lockstep.on_record(1, 5, 150 * MS)
    # tick 1 must hold the odometry of 80 ms, delivered 1 ms before it
    assert lockstep.step(1.96) == [_manifest(1, 80 * MS)]
    assert lockstep.waiting == Wait("status", 1)


def test_odometry_link_tick_waits_for_every_odometry_record_and_delivery() -> None:
    lockstep = _past_handshake(odom_period_ns=H)  # odometry only at the ticks
    lockstep.step(0.0)  # tick 1: clock, odometry
    _status(lockstep, 1)
    assert lockstep.step(0.0) == []  # status there, the odometry's record not
    lockstep.on_record(1, 1, 150 * MS)
    assert lockstep.step(0.0) == [_manifest(1, 0)]  # the odometry of t0 (delivered at 1 ms)
    actions = lockstep.step(0.0)
    send = [AdvanceTo(SEND + H), AnnounceSend(0, 0, SEND + H), PublishClock(SEND + H)]
    assert actions[:3] == send  # tick 1's send: the first command
    lockstep.on_record(0, 0, None)
    assert lockstep.step(0.0) == [AdvanceTo(150 * MS), PublishClock(150 * MS)]
    lockstep.on_odometry_delivered(H)
    assert _published(lockstep.step(0.0)) == [("clock", 2 * H), ("odom", 2 * H)]
    lockstep.on_record(1, 2, None)
    assert lockstep.step(0.0) == [_manifest(2, H)]


def test_odometry_link_a_delivery_at_the_tick_itself_is_seen_by_that_tick() -> None:
    """Zero delay (an ideal link): the odometry of tick k delivered at k h is in tick k's
    manifest, once the plant saw it (the batch loop's rule: arrival <= t_k)."""
    lockstep = _past_handshake(odom_period_ns=H)
    assert _published(lockstep.step(0.0)) == [("clock", H), ("odom", H)]
    lockstep.on_record(1, 1, H)  # delivered at the tick
    assert lockstep.step(0.0) == []  # no manifest before the plant sees it
    assert lockstep.waiting == Wait("flow_delivery", 2)
    assert lockstep.step(0.5) == []
    lockstep.on_odometry_delivered(H)
    assert lockstep.step(0.6) == [_manifest(1, H)]
    assert lockstep.waiting == Wait("status", 1)


def test_manifest_counts_the_echoes_published_before_it() -> None:
    lockstep, _ = _started(odom_period_ns=H)
    _status(lockstep, 0)
    lockstep.step(0.0)  # the send of command 0
    lockstep.on_record(0, 0, 50 * MS)
    assert lockstep.step(0.0) == [AdvanceTo(50 * MS), PublishClock(50 * MS)]
    lockstep.on_command(echoed=True)  # applied, its echo published
    assert lockstep.step(0.0)[-1] == _manifest(1, H, echoes=1)
    _status(lockstep, 1)
    lockstep.step(0.0)
    lockstep.on_record(0, 1, 150 * MS)
    lockstep.step(0.0)
    lockstep.on_command()  # rejected: no echo
    assert lockstep.step(0.0)[-1] == _manifest(2, 2 * H, echoes=1)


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


def test_odometry_link_every_tick_waits_for_its_status_skipped_ones_too() -> None:
    """Before any odometry arrives the controller skips ticks; it still answers each."""
    lockstep, _ = _started(odom_through_link=True, odom_period_ns=H)
    lockstep.on_status(0, None)
    lockstep.on_record(1, 0, 150 * MS)  # the odometry of t0 takes longer than h
    assert lockstep.step(0.0) == [_manifest(0, None)]
    assert _published(lockstep.step(0.0)) == [("clock", H), ("odom", H)]
    lockstep.on_record(1, 1, 160 * MS)
    assert lockstep.step(0.0) == [_manifest(1, None)]  # still none delivered
    assert lockstep.waiting == Wait("status", 1)
    assert lockstep.step(0.0) == []  # no status of tick 1 yet
    lockstep.on_status(1, None)  # skipped: nothing is sent, no record to wait for
    assert lockstep.step(0.0) == [AdvanceTo(150 * MS), PublishClock(150 * MS)]
    assert lockstep.waiting == Wait("flow_delivery", 1)


def test_odometry_link_handshake_gives_up_after_its_timeout() -> None:
    lockstep, _ = _started(odom_through_link=True, handshake_timeout=1.0)
    lockstep.on_record(1, 0, None)
    assert lockstep.step(0.0) == [_manifest(0, None)]
    wall = 0.0
    while True:
        wall += 0.1
        actions = lockstep.step(wall)
        if any(isinstance(a, Warn) for a in actions):
            break
        assert wall < 2.0
    assert any("no ('status', 0) within 1 s" in str(a) for a in actions)
    assert 0.9 <= wall <= 1.1
    # the run goes on: the odometry of 20 ms
    assert ("odom", 20 * MS) in _published(actions)


# -- the moving discs' state (world.moving_obstacles) ---------------------------------------
def test_moving_discs_state_goes_out_once_at_the_start_and_after_each_ticks_clock() -> None:
    lockstep, actions = _started(odom_period_ns=H, moving_obstacles=True)
    start = [Start(0), PublishOdometry(0), PublishClock(0), PublishObstacles(0)]
    assert actions == [*start, _manifest(0, 0, 0)]  # the tick's own odometry and discs' state
    assert PublishObstacles(0) not in lockstep.step(0.2)  # not repeated by the handshake
    _status(lockstep, 0)
    lockstep.step(0.3)  # send instant
    lockstep.on_record(0, 0, None)
    assert lockstep.step(0.3) == [
        AdvanceTo(H),
        PublishOdometry(H),
        PublishClock(H),
        PublishObstacles(H),
        _manifest(1, H, H),
    ]


def test_perception_link_waits_for_the_states_record_and_its_delivery() -> None:
    lockstep, actions = _started(odom_period_ns=H, moving_obstacles=True, obstacles_link=1)
    start = [Start(0), PublishOdometry(0), PublishClock(0), AnnounceSend(1, 0, 0)]
    assert actions == [*start, PublishObstacles(0)]
    _status(lockstep, 0)
    assert lockstep.step(0.0) == []  # tick 0 answered, the state's record not in
    lockstep.on_record(1, 0, 40 * MS)
    assert lockstep.step(0.0) == [_manifest(0, 0, None)]  # no state delivered by t0
    assert lockstep.step(0.0) == [AdvanceTo(SEND), AnnounceSend(0, 0, SEND), PublishClock(SEND)]
    lockstep.on_record(0, 0, None)
    assert lockstep.step(0.0) == [AdvanceTo(40 * MS), PublishClock(40 * MS)]
    assert lockstep.waiting == Wait("flow_delivery", 1)
    assert lockstep.step(0.1) == []  # until the plant sees the delivered state
    lockstep.on_delivered(1, 0)
    assert lockstep.step(0.2)[-1] == PublishObstacles(H)
    lockstep.on_record(1, 1, None)
    assert lockstep.step(0.3) == [_manifest(1, H, 0)]  # the state of t0, delivered at 40 ms


def test_without_odometry_link_its_deliveries_are_not_waited_for() -> None:
    lockstep, _ = _started()
    lockstep.on_odometry_delivered(0)  # ignored
    _status(lockstep, 0)
    lockstep.step(0.0)
    lockstep.on_record(0, 0, None)
    lockstep.on_record(1, 0, 5 * MS)  # link 1 is just a further link here
    assert lockstep.step(0.0) == [AdvanceTo(5 * MS), PublishClock(5 * MS)]
    assert lockstep.waiting is None


def test_every_command_and_flow_message_is_announced_with_its_number_and_instant() -> None:
    """The link stamps packet n of a link at the instant announced for n (send_instants)."""
    lockstep, actions = _started(odom_period_ns=H, odom_through_link=True)
    announced = [a for a in actions if isinstance(a, AnnounceSend)]
    for tick in range(3):
        lockstep.on_record(1, tick, None)  # the odometry of the tick: dropped
        _status(lockstep, tick)
        assert lockstep.step(0.0) == [_manifest(tick, None)]
        actions = lockstep.step(0.0)
        lockstep.on_record(0, tick, None)  # the command: dropped
        actions += lockstep.step(0.0)
        announced += [a for a in actions if isinstance(a, AnnounceSend)]
    commands = [(a.count, a.time_ns) for a in announced if a.link_index == 0]
    odometry = [(a.count, a.time_ns) for a in announced if a.link_index == 1]
    assert commands == [(k, k * H + SEND) for k in range(3)]
    assert odometry == [(k, k * H) for k in range(4)]


def test_a_status_after_its_timeout_announces_its_command_at_once_keeping_the_numbering() -> None:
    """A late status (its wait timed out): the command is announced when the status comes,
    so packet n at the link still pairs with announcement n (no cascade of timeouts)."""
    lockstep, _ = _started()
    _status(lockstep, 0)
    lockstep.step(0.0)  # send of command 0
    lockstep.on_record(0, 0, None)
    while lockstep.waiting != Wait("status", 1):  # the odometry instants, then tick 1
        lockstep.step(0.0)
    actions = lockstep.step(2.5)  # no status of tick 1 within the timeout: going on
    assert any(isinstance(a, Warn) for a in actions)
    now = lockstep.now_ns
    _status(lockstep, 1)  # late: the controller sends command 1 now
    assert lockstep.due(2.6)
    late = [a for a in lockstep.step(2.6) if isinstance(a, AnnounceSend)]
    assert late == [AnnounceSend(0, 1, now)]
    lockstep.on_record(0, 1, None)
    while lockstep.waiting != Wait("status", 2):
        lockstep.step(2.7)
    _status(lockstep, 2)
    assert AnnounceSend(0, 2, 2 * H + SEND) in lockstep.step(2.8)  # command 2 is number 2
