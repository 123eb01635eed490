"""The plant node's logic: Twists, real-time ticks and lockstep actions (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.actions import (
    AdvanceTo,
    Finish,
    LogProgress,
    PublishClock,
    PublishObstacles,
    PublishOdometry,
    ReportCommand,
    Start,
    Warn,
)
from unicycle_sim.lockstep import Lockstep
from unicycle_sim.lockstep_config import Wait
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from unicycle_sim.plant_driver import (
    PlantDriver,
    reference_poses,
    twist_problem,
)
from unicycle_sim.plant_settings import PlantNodeConfig
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.wire import NS
from wifi_nmpc_common.world.world import World, WorldConfig

MS = NS // 1000


def _driver(lockstep: Lockstep | None = None, **settings: object) -> PlantDriver:
    plant = UnicyclePlant(PlantConfig(), np.zeros(3), child_rng(0, "test", "plant"))
    return PlantDriver(plant, PlantNodeConfig.from_dict(settings), lockstep)


def test_twist_problem_names_what_is_wrong() -> None:
    assert twist_problem((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, 2.0) == ""
    assert "non-finite" in twist_problem((0.5, 0.0, 0.0), (0.0, 0.0, math.nan), 1.0, 2.0)
    assert "non-planar" in twist_problem((0.5, 0.1, 0.0), (0.0, 0.0, 0.0), 1.0, 2.0)
    assert "max_linear_speed" in twist_problem((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, 2.0)
    assert "max_angular_speed" in twist_problem((0.0, 0.0, 0.0), (0.0, 0.0, -3.0), 1.0, 2.0)


def test_real_time_starts_when_ready_advances_and_finishes() -> None:
    driver = _driver(end_time=0.05)
    assert driver.on_realtime_tick(1 * NS, lambda: False) == []
    assert not driver.started
    assert driver.on_realtime_tick(1 * NS, lambda: True) == [Start(1 * NS), PublishOdometry(NS)]
    assert driver.t0_ns == NS and driver.plant_time(NS + 20 * MS) == pytest.approx(0.02)
    # an applied command is echoed (the latency monitor's feedback), stamped on arrival
    echo = driver.on_command((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), NS + 10 * MS)
    assert echo == [ReportCommand(NS + 10 * MS, 0.5, 0.0)]
    actions = driver.on_realtime_tick(NS + 60 * MS, lambda: True)
    assert actions == [PublishOdometry(NS + 60 * MS), Finish()]
    assert driver.plant.time == pytest.approx(0.06)
    assert driver.plant.state[0] == pytest.approx(0.5 * 0.05)
    assert driver.on_realtime_tick(NS + 80 * MS, lambda: True) == [PublishOdometry(NS + 80 * MS)]
    assert "1 commands applied" in driver.finish_line()


def test_progress_every_two_seconds_of_plant_time() -> None:
    driver = _driver()
    driver.on_realtime_tick(0, lambda: True)
    assert LogProgress() not in driver.on_realtime_tick(1 * NS, lambda: True)
    assert LogProgress() in driver.on_realtime_tick(2 * NS, lambda: True)
    assert driver.progress_line().startswith("progress: t = 2.0 s")


def test_commands_before_the_start_and_rejected_ones_do_not_move_the_robot() -> None:
    driver = _driver()
    assert driver.on_command((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), 0) == []
    assert driver.commands == 0
    driver.on_realtime_tick(0, lambda: True)
    actions = driver.on_command((9.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0)
    assert isinstance(actions[0], Warn) and "max_linear_speed" in actions[0].message
    assert driver.rejected == 1 and driver.commands == 0


def test_lockstep_actions_move_the_plant_and_the_rest_reach_the_node() -> None:
    settings = PlantNodeConfig.from_dict({"publish_clock": True, "end_time": 1.0})
    driver = _driver(Lockstep(settings.lockstep_config(100 * MS)), publish_clock=True)
    actions = driver.on_lockstep_timer(0.0, lambda: True)
    assert Start(0) in actions and PublishClock(0) in actions
    assert not any(isinstance(a, AdvanceTo) for a in actions)
    assert driver.started and driver.lockstep is not None and driver.lockstep.started


def test_reference_poses_cover_one_lap_from_t0() -> None:
    world = World()
    poses = reference_poses(world, 100 * MS, 5 * NS)
    period = world.config.reference.period
    assert len(poses) == math.floor(period / 0.1 + 1e-6) + 1
    assert poses[0][0] == 5 * NS and poses[1][0] == 5 * NS + 100 * MS
    start = world.reference.state(0.0)
    assert poses[0][1:] == pytest.approx(tuple(start))


def test_required_subscribers_are_topic_node_pairs() -> None:
    config = PlantNodeConfig.from_dict({"required_subscribers": ["/odom=controller"]})
    assert config.required_pairs() == [("/odom", "controller")]
    with pytest.raises(ConfigError, match=r"plant\.required_subscribers.*topic=node"):
        PlantNodeConfig.from_dict({"required_subscribers": ["/odom"]}, "plant")


def test_lockstep_timeouts_fail_the_run() -> None:
    settings = PlantNodeConfig.from_dict({"publish_clock": True}, "plant")
    lockstep = Lockstep(settings.lockstep_config(100 * MS))
    driver = _driver(lockstep, publish_clock=True)
    assert driver.run_failure() is None
    lockstep.timeouts = 3
    assert driver.run_failure() == "run failed: 3 lockstep timeouts"
    assert _driver().run_failure() is None  # real time: no lockstep


def test_ready_to_start_needs_every_part_of_the_graph() -> None:
    driver = _driver(
        required_subscribers=["odom=controller", "odom=recorder", "wifi/plan_tx=recorder"],
        command_kind="plan",
    )
    # the plant's own endpoints: publishers (matched subscriptions), subscriptions
    # (matched publishers); the graph: who subscribes where
    reach: dict[str, int] = {"odom": 2}
    hear: dict[str, int] = {"plan": 1}
    nodes = {("odom", "controller"), ("odom", "recorder"), ("wifi/plan_tx", "recorder")}

    def ready() -> bool:
        return driver.ready_to_start(
            reach.get,
            lambda topic: hear.get(topic, 0),
            lambda topic, node: int((topic, node) in nodes),
        )

    assert ready()
    reach["odom"] = 1
    assert not ready()  # both required nodes subscribe, but one is not matched yet
    reach["odom"] = 2
    nodes.discard(("odom", "recorder"))
    assert not ready()  # the recorder has not subscribed
    nodes.add(("odom", "recorder"))
    hear.pop("plan")
    hear["cmd_vel"] = 1
    assert not ready()  # a publisher heard, but not on this command kind's topic
    hear["plan"] = 1
    assert ready()  # plan_tx: not the plant's topic, so only the graph counts there


def test_ready_to_start_counts_every_subscription_of_a_required_node() -> None:
    """A node on simulated time has two /clock subscriptions: the publisher must match both."""
    driver = _driver(required_subscribers=["/clock=controller"], wait_for_subscribers=0)
    reach = {"/clock": 1}

    def ready() -> bool:
        return driver.ready_to_start(reach.get, lambda _t: 0, lambda _t, _n: 2)

    assert not ready()  # the controller's time source or its own subscription unmatched
    reach["/clock"] = 2
    assert ready()
    idle = _driver(wait_for_subscribers=0)
    assert idle.ready_to_start(lambda _t: None, lambda _t: 0, lambda _t, _n: 0)


def test_lockstep_start_waits_for_the_inputs_it_steps_on() -> None:
    settings = PlantNodeConfig.from_dict({"publish_clock": True, "odom_through_link": True})
    driver = _driver(Lockstep(settings.lockstep_config(100 * MS)), **settings.to_dict())
    hear = {"cmd_vel": 1, "controller/status": 1, "wifi/latency": 1, "wifi/odom_rx": 1}

    def ready() -> bool:
        return driver.ready_to_start(lambda _t: 1, lambda t: hear.get(t, 0), lambda _t, _n: 1)

    assert ready()
    for topic in list(hear):
        hear[topic] = 0
        assert not ready(), topic  # the lockstep would wait on this input in vain
        hear[topic] = 1


def test_lockstep_steps_on_the_awaited_event_not_on_a_timer() -> None:
    settings = PlantNodeConfig.from_dict({"publish_clock": True, "end_time": 1.0})
    lockstep = Lockstep(settings.lockstep_config(100 * MS))
    driver = _driver(lockstep, publish_clock=True)
    driver.on_lockstep_timer(0.0, lambda: True)  # start: waits for the status of tick 0
    assert not lockstep.due(0.0)  # nothing came: no step acts (no need to poll)
    assert driver.steps(0.0) == []
    # the status of tick 0 arrives: the clock moves at once to its send time
    actions = driver.on_status(0, 2 * MS, 0.0)
    assert PublishClock(2 * MS) in actions
    assert not lockstep.due(0.0)  # now waiting for the link's record
    # the record announces a delivery at 3 ms: the clock moves there and waits for the Twist
    assert PublishClock(3 * MS) in driver.on_record(0, 0, 3 * MS, 0.0)
    actions = driver.on_command((0.5, 0.0, 0.0), (0.0, 0.0, 0.0), lockstep.now_ns, wall=0.0)
    assert driver.commands == 1
    # on through the odometry instants (50 Hz; no /clock there) to tick 1
    assert PublishOdometry(20 * MS) in actions and PublishClock(20 * MS) not in actions
    assert PublishClock(100 * MS) in actions and lockstep.waiting == Wait("status", 1)
    # a deadline passes without the event: the slow timer's wall time makes a step due
    assert lockstep.due(0.0) is False and lockstep.due(1e6) is True


def test_the_plant_is_integrated_where_its_state_is_needed_and_measured_once_per_instant() -> None:
    """Lockstep: the clock's stops do not split the plant's segments (its noise draws)."""
    config = PlantConfig.from_dict(
        {"process_noise_density": [0.02, 0.02, 0.02], "odometry_noise_std": [0.01, 0.01, 0.01]}
    )
    plant = UnicyclePlant(config, np.zeros(3), child_rng(0, "test", "plant"), record_segments=True)
    settings = PlantNodeConfig.from_dict({"publish_clock": True})
    driver = PlantDriver(plant, settings, Lockstep(settings.lockstep_config(100 * MS)))
    driver.on_lockstep_timer(0.0, lambda: True)
    assert driver._carry_out([AdvanceTo(5 * MS), AdvanceTo(7 * MS)]) == []
    assert plant.time == 0.0  # a stop of the clock alone does not integrate
    truth, measured = driver.odometry_at(20 * MS)
    assert plant.time == pytest.approx(0.02) and len(plant.segments) == 1
    again = driver.odometry_at(20 * MS)  # the handshake's repeat: the same measurement
    assert np.array_equal(again[1], measured) and np.array_equal(again[0], truth)
    assert not np.array_equal(driver.odometry_at(40 * MS)[1], measured)


def test_moving_discs_state_is_their_true_state_at_plant_time() -> None:
    raw = [{"radius": 0.1, "start": [0.0, 0.0], "velocity": [1.0, 0.5]}]
    disc = WorldConfig.from_dict({"moving_obstacles": raw}).moving_obstacles
    plant = UnicyclePlant(PlantConfig(), np.zeros(3), child_rng(0, "test", "plant"))
    driver = PlantDriver(plant, PlantNodeConfig(), None, disc)
    actions = driver.on_realtime_tick(NS, lambda: True)
    assert actions[1:] == [PublishObstacles(NS), PublishOdometry(NS)]  # with every odometry
    seen = driver.obstacle_state(NS + 200 * MS)
    assert np.allclose(seen.centres, [[0.2, 0.1]]) and np.allclose(seen.velocities, [[1.0, 0.5]])
    settings = PlantNodeConfig.from_dict(
        {"odom_through_link": True, "obstacles_through_link": True}
    )
    timing = settings.lockstep_config(100 * MS, moving=True)
    assert timing.moving_obstacles and timing.obstacles_link == 2  # cmd, odom, obstacles


def test_a_plan_is_echoed_by_its_first_slot() -> None:
    # the latency monitor matches echoes to sent commands by value: a plan's echo is
    # the command the controller applies first (its first slot), stamped on arrival
    driver = _driver()
    driver.on_realtime_tick(1 * NS, lambda: True)
    twists = [((0.25, 0.0, 0.0), (0.0, 0.0, 0.5)), ((0.3, 0.0, 0.0), (0.0, 0.0, 0.0))]
    echo = driver.on_plan(NS, [0.0, 0.1], twists, NS + 20 * MS)
    assert echo == [ReportCommand(NS + 20 * MS, 0.25, 0.5)]
