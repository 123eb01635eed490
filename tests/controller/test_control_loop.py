"""The controller node's tick logic: odometry, path and timer events in, commands out (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_mpc_controller.control_loop import (
    NO_ODOMETRY,
    ControllerNodeConfig,
    ControlLoop,
    Level,
    Log,
    PublishStatus,
    SendCommand,
    status_level,
)
from wifi_mpc_controller.controller import ControlResult
from wifi_mpc_controller.tick_gate import TickGate
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import NS, status_tick
from wifi_nmpc_common.world.moving import (
    MovingObstacle,
    ObstacleObservation,
    horizon_centres,
    observe,
)
from wifi_nmpc_common.world.reference import Lemniscate

MS = NS // 1000
H = 0.1


class _Controller:
    """Answers v = the state's x, omega = 0.1; remembers the states it was given."""

    def __init__(self, fallback: str = "") -> None:
        self.states: list[np.ndarray] = []
        self.stamps: list[tuple[float | None, float | None]] = []  # (now, measured_at) [s]
        self.moving: list[np.ndarray | None] = []  # the moving discs' predicted centres
        self.fallback = fallback
        self.resets = 0

    def reset(self) -> None:
        """Nothing to forget (counted: a stale tick drops the warm start)."""
        self.resets += 1

    def solve(  # type: ignore[no-untyped-def]
        self,
        state,
        reference_states,
        reference_inputs,
        u_prev,
        moving_centres=None,
        now=None,
        measured_at=None,
    ) -> ControlResult:
        assert reference_states.shape == (11, 3) and reference_inputs.shape == (10, 2)
        self.states.append(np.array(state))
        self.moving.append(moving_centres)
        self.stamps.append((now, measured_at))
        return ControlResult(
            u=np.array([float(state[0]), 0.1]),
            success=not self.fallback,
            status="ok",
            fallback=self.fallback,
            cost=1.0,
            solve_time=0.001,
            predicted_states=np.zeros((11, 3)),
            predicted_inputs=np.zeros((10, 2)),
            margins={"obstacle": 0.02},
        )


class _Clocks:
    def __init__(self) -> None:
        self.node_ns = 0
        self.wall = 0.0


def _loop(
    controller: _Controller,
    clocks: _Clocks,
    moving: ObstacleObservation | None = None,
    **settings: float,
) -> ControlLoop:
    return ControlLoop(
        controller,
        Lemniscate(),
        H,
        10,
        ControllerNodeConfig.from_dict(settings),
        clock=lambda: clocks.node_ns,
        wall=lambda: clocks.wall,
        moving=moving,
    )


def _state(x: float) -> np.ndarray:
    return np.array([x, 0.0, 0.0])


def test_tick_zero_at_t0_with_the_odometry_of_t0() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, max_odom_age=0.0)
    assert loop.on_odometry(0, _state(1.0), matched=True) == []  # no time origin yet
    actions = loop.on_path(0, matched=True)
    assert isinstance(actions[0], Log) and "t0 = 0.000 s" in actions[0].text
    status, command = actions[1], actions[2]
    assert isinstance(status, PublishStatus) and status.status.tick == 0
    assert status.level == Level.OK and status.status.margin_obstacle == 0.02
    assert command == SendCommand(1.0, 0.1)
    assert loop.ticks == 1


def test_no_tick_before_the_publishers_are_matched() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks)
    loop.on_path(0, matched=False)
    assert loop.on_odometry(0, _state(1.0), matched=False) == []
    assert loop.on_timer(matched=False) == []
    assert loop.ticks == 0
    actions = loop.on_odometry(0, _state(1.0), matched=True)
    assert [type(a) for a in actions] == [PublishStatus, SendCommand]


def test_a_tick_waits_for_its_odometry_and_never_uses_a_future_one() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, max_odom_age=0.0, odom_wait_timeout=0.05)
    loop.on_path(0, True)
    loop.on_odometry(0, _state(0.0), True)  # tick 0
    clocks.node_ns = 100 * MS
    assert loop.on_timer(True) == []  # odometry of t = 0.1 s not there yet: waits
    assert loop.on_odometry(120 * MS, _state(9.0), True) == []  # from the tick's future
    actions = loop.on_odometry(100 * MS, _state(2.0), True)
    assert actions[0].status.tick == 1 and actions[0].status.odom_ns == 100 * MS  # type: ignore[union-attr]
    assert controller.states[-1][0] == 2.0


def test_stale_odometry_brakes_after_the_wait_with_an_error() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, max_odom_age=0.0, odom_wait_timeout=0.05)
    loop.on_path(0, True)
    loop.on_odometry(0, _state(3.0), True)
    clocks.node_ns = 100 * MS
    assert loop.on_timer(True) == []
    clocks.wall = 0.01
    assert loop.on_wait_check() == []
    clocks.wall = 0.06
    actions = loop.on_wait_check()
    assert isinstance(actions[0], Log) and actions[0].warning
    assert "stale_odometry: 0.100 s old > max_odom_age 0 s" in actions[0].text
    status, command = actions[1], actions[2]
    assert isinstance(status, PublishStatus) and status.level == Level.ERROR
    assert status.status.fallback == "brake" and status.status.odom_ns == 0
    assert status.message.startswith("stale_odometry: ")
    assert isinstance(command, SendCommand) and (command.v, command.omega) == (0.0, 0.0)
    assert len(controller.states) == 1  # tick 0 only: the stale tick did not solve
    assert controller.resets == 1


def test_odometry_ahead_of_the_tick_is_used_after_the_wait_with_a_warning() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, max_odom_age=0.0, odom_wait_timeout=0.05)
    loop.on_path(100 * MS, True)  # t0 after the only odometry's stamp ... of the future
    loop.on_odometry(150 * MS, _state(1.0), True)
    clocks.node_ns = 100 * MS
    assert loop.on_timer(True) == []
    clocks.wall = 0.06
    actions = loop.on_wait_check()
    assert isinstance(actions[0], Log) and "50.0 ms ahead" in actions[0].text
    assert isinstance(actions[1], PublishStatus) and actions[1].level == Level.OK


def test_a_second_tick_while_one_waits_skips_the_first() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, max_odom_age=0.0, odom_wait_timeout=10.0)
    loop.on_path(0, True)
    loop.on_odometry(0, _state(0.0), True)
    clocks.node_ns = 100 * MS
    loop.on_timer(True)
    clocks.node_ns = 200 * MS
    actions = loop.on_timer(True)
    assert isinstance(actions[0], Log) and "0.100 s skipped" in actions[0].text


def test_send_offset_holds_the_command_until_the_clock_reaches_it() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, send_offset=0.002)
    loop.on_path(0, True)
    actions = loop.on_odometry(0, _state(3.0), True)
    assert [type(a) for a in actions] == [PublishStatus]
    assert actions[0].status.send_ns == 2 * MS  # type: ignore[union-attr]
    assert loop.waiting_commands == 1
    assert loop.on_clock(1 * MS, True) == []
    assert loop.on_clock(2 * MS, True) == [SendCommand(3.0, 0.1)]
    assert loop.waiting_commands == 0


def test_fallbacks_set_the_status_level() -> None:
    assert status_level("") == Level.OK
    assert status_level("shifted_plan") == Level.WARN
    assert status_level("brake") == Level.ERROR
    controller, clocks = _Controller(fallback="brake"), _Clocks()
    loop = _loop(controller, clocks)
    loop.on_path(0, True)
    actions = loop.on_odometry(0, _state(0.0), True)
    assert actions[0].level == Level.ERROR and actions[0].status.fallback == "brake"  # type: ignore[union-attr]


def test_node_settings_validate() -> None:
    with pytest.raises(ConfigError, match=r"controller\.send_offset.*\[0, 1\]"):
        ControllerNodeConfig.from_dict({"send_offset": 3.0}, "controller")
    with pytest.raises(ConfigError, match=r"odom_reliability.*one of"):
        ControllerNodeConfig.from_dict({"odom_reliability": "maybe"})


# -- moving discs (obstacles/state) -----------------------------------------------------------
DISC = MovingObstacle.from_dict({"radius": 0.1, "start": [1.0, -0.5], "velocity": [0.0, 0.3]})


def test_moving_discs_are_predicted_over_the_horizon_as_the_batch_loop_does() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, observe([DISC], 0.0), max_obstacle_age=0.0)
    loop.on_path(0, True)
    loop.on_odometry(0, _state(0.0), True)  # tick 0: the discs' state known at t0
    offsets = H * np.arange(1, 11)
    assert np.array_equal(
        controller.moving[0],
        horizon_centres(np.array([[1.0, -0.5]]), np.array([[0.0, 0.3]]), 0.0, offsets),
    )
    # tick 1 waits for the discs' state of its own instant (max_obstacle_age 0) ...
    clocks.node_ns = 100 * MS
    loop.on_odometry(100 * MS, _state(1.0), True)
    assert loop.on_timer(True) == []
    seen = observe([DISC], 0.1)
    actions = loop.on_obstacles(100 * MS, seen.centres, seen.velocities)
    assert [type(a) for a in actions] == [PublishStatus, SendCommand]
    expected = horizon_centres(seen.centres, seen.velocities, 0.0, offsets)
    assert np.array_equal(controller.moving[1], expected)


def test_an_old_disc_state_is_predicted_from_its_stamp() -> None:
    """Over the perception link: the newest state delivered, predicted from its stamp."""
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, observe([DISC], 0.0), max_obstacle_age=10.0)
    loop.on_path(0, True)
    loop.on_odometry(0, _state(0.0), True)
    later = observe([DISC], 0.1)
    loop.on_obstacles(100 * MS, later.centres, later.velocities)
    loop.on_obstacles(0, later.centres + 5.0, later.velocities)  # older than held: ignored
    clocks.node_ns = 300 * MS
    loop.on_odometry(300 * MS, _state(1.0), True)
    loop.on_timer(True)
    lead = 0.2
    expected = horizon_centres(later.centres, later.velocities, lead, H * np.arange(1, 11))
    assert np.allclose(controller.moving[-1], expected, atol=1e-15)


def test_a_disc_state_of_the_wrong_size_is_ignored_with_a_warning() -> None:
    loop = _loop(_Controller(), _Clocks(), observe([DISC], 0.0))
    actions = loop.on_obstacles(0, np.zeros((2, 2)), np.zeros((2, 2)))
    assert (
        isinstance(actions[0], Log) and actions[0].warning and "2 discs ignored" in actions[0].text
    )


# -- the batch loop's rule in simulated time with odometry over the link -----------------------
def test_skip_without_odometry_reports_tick_0_at_t0_and_never_solves_it_late() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks, skip_without_odometry=True, max_odom_age=10.0)
    actions = loop.on_path(0, True)
    status = actions[-1]
    assert isinstance(status, PublishStatus) and status.status.fallback == NO_ODOMETRY
    assert status.status.send_ns is None and status.level == Level.WARN
    values = status.status.to_values()
    assert status_tick(values) == (0, None)  # no send time: the lockstep waits for no record
    # the odometry of t0 delivered later does not make a tick 0
    clocks.node_ns = 90 * MS
    assert loop.on_odometry(0, _state(1.0), True) == []
    assert loop.on_clock(90 * MS, True) == []
    clocks.node_ns = 100 * MS
    actions = loop.on_timer(True)
    assert [type(a) for a in actions] == [PublishStatus, SendCommand]
    assert actions[0].status.tick == 1  # type: ignore[union-attr]
    assert len(controller.states) == 1 and controller.states[0][0] == 1.0


def test_without_skip_a_tick_before_any_odometry_is_silent() -> None:
    loop = _loop(_Controller(), _Clocks())
    loop.on_path(0, True)
    assert loop.on_timer(True) == []


# -- simulated time: each tick waits for the lockstep's manifest (tick_gate) ------------------
def _gated(controller: _Controller, clocks: _Clocks, echoes: bool = False) -> ControlLoop:
    loop = ControlLoop(
        controller,
        Lemniscate(),
        H,
        10,
        ControllerNodeConfig.from_dict(
            {"max_odom_age": 10.0, "skip_without_odometry": True, "manifest_timeout": 0.5}
        ),
        clock=lambda: clocks.node_ns,
        wall=lambda: clocks.wall,
        reports=None,
        gate=TickGate(echoes),
    )
    loop.on_path(0, matched=True)  # tick 0 asked for at t0
    return loop


def test_a_tick_solves_only_once_its_manifest_and_what_it_names_are_held() -> None:
    """The race of the graph: the odometry the plant saw delivered is still on its way to
    the controller when the tick fires. The manifest names it; the tick waits for it."""
    controller, clocks = _Controller(), _Clocks()
    loop = _gated(controller, clocks)
    loop.on_odometry(0, _state(1.0), matched=True)
    # tick 0 at t0 must hold the odometry of 0 (delivered at 0); no manifest yet: no solve
    assert controller.states == []
    actions = loop.on_manifest(TickManifest(0, 0, None, 0))
    assert [type(a) for a in actions] == [PublishStatus, SendCommand]
    clocks.node_ns = 100 * MS
    # tick 1: the manifest names the odometry of 80 ms, which has not reached us yet
    assert loop.on_manifest(TickManifest(100 * MS, 80 * MS, None, 0)) == []
    assert loop.on_timer(matched=True) == []
    assert loop.on_odometry(60 * MS, _state(2.0), matched=True) == []  # older: still waiting
    actions = loop.on_odometry(80 * MS, _state(3.0), matched=True)  # the reception re-tries
    assert [type(a) for a in actions] == [PublishStatus, SendCommand]
    assert [s[0] for s in controller.states] == [1.0, 3.0]  # solved on the named odometry


def test_a_tick_before_any_delivery_is_skipped_only_once_its_manifest_says_so() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _gated(controller, clocks)
    assert loop.on_wait_check() == []  # the manifest of tick 0 is not in: no skip yet
    (status,) = loop.on_manifest(TickManifest(0, None, None, 0))
    assert isinstance(status, PublishStatus) and status.status.fallback == NO_ODOMETRY


def test_a_tick_waits_for_the_echoes_its_manifest_counts() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _gated(controller, clocks, echoes=True)
    loop.on_odometry(0, _state(1.0), matched=True)
    assert loop.on_manifest(TickManifest(0, 0, None, 2)) == []
    assert loop.on_echo(0.1, 0.0, 0) == []
    assert [type(a) for a in loop.on_echo(0.2, 0.0, 0)] == [PublishStatus, SendCommand]


def test_a_missing_manifest_falls_back_after_its_timeout_naming_what_was_missing() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _gated(controller, clocks)
    loop.on_odometry(0, _state(1.0), matched=True)
    clocks.wall = 0.4
    assert loop.on_wait_check() == []  # within manifest_timeout: still waiting
    clocks.wall = 0.5
    warning, status, command = loop.on_wait_check()
    assert isinstance(warning, Log) and warning.warning
    assert "tick 0.000 s: missing the manifest of tick 0.000 s after 0.5 s" in warning.text
    assert isinstance(status, PublishStatus) and isinstance(command, SendCommand)
    # a manifest that names a message never received: the warning names it
    clocks.node_ns, clocks.wall = 100 * MS, 1.0
    loop.on_manifest(TickManifest(100 * MS, 80 * MS, None, 0))
    assert loop.on_timer(matched=True) == []
    clocks.wall = 1.6
    warning, *_ = loop.on_wait_check()
    assert isinstance(warning, Log)
    assert "odometry stamped 0.080 s (newest held: 0.000 s)" in warning.text
    assert loop.on_wait_check() == []  # decided: logged once


def test_without_a_gate_a_manifest_is_ignored_and_echoes_retry_nothing() -> None:
    controller, clocks = _Controller(), _Clocks()
    loop = _loop(controller, clocks)
    assert loop.on_manifest(TickManifest(0, 0, None, 0)) == []
    assert loop.on_echo(0.1, 0.0, 0) == []
