"""The real graph (four processes, own ROS_DOMAIN_ID) runs a short scenario; the bag is checked."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from wifi_mpc_controller.control_loop import NO_ODOMETRY
from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.bags.bagfile import read_messages
from wifi_nmpc_bringup.batch.loop import RolloutResult, run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.orchestrate import GraphRunResult, run_graph
from wifi_nmpc_bringup.graph.params import resolved_topics_of
from wifi_nmpc_common.wire import CMD_LINK, ODOM_LINK

pytestmark = pytest.mark.ros

DURATION = 3.0  # [s] simulated


def _check_bag(bag: Path, expected_types: dict[str, str]) -> dict[str, list[int]]:
    """Every graph topic present with its type; recording times monotone per topic."""
    data = read_bag_data(bag)
    for topic, kind in expected_types.items():
        assert data.topic_types.get(topic) == kind, (topic, data.topic_types.get(topic))
        assert data.topic_counts[topic] >= 1
    for topic, times in data.bag_times.items():
        assert all(b >= a for a, b in itertools.pairwise(times)), topic
    return data.bag_times


def test_sim_time_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    result = run_graph(
        "S2", tmp_path, "sim", duration=DURATION, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    assert set(result.exit_codes.values()) == {0}
    run = result.run
    _check_bag(result.bag_path, resolved_topics_of(run.graph))
    data = read_bag_data(result.bag_path)
    steps = round(DURATION / run.scenario.dt)
    odom_rate = run.graph.odom_rate
    counts = data.topic_counts
    # one status, command and link record per tick (ticks 0 .. steps-1, as the batch loop)
    assert counts["/controller/status"] == steps
    assert counts["/wifi/cmd_vel_tx"] == counts["/controller/status"]
    assert counts["/wifi/latency"] == counts["/wifi/cmd_vel_tx"]
    delivered = sum(1 for r in data.records if not r.dropped and r.delivery_time <= DURATION)
    assert abs(counts["/cmd_vel"] - delivered) <= 1
    # odometry at odom_rate on the simulated clock (plus the handshake's t = 0 repeats)
    expected_odom = odom_rate * DURATION + 1
    assert expected_odom <= counts["/odom"] <= expected_odom + 20
    stamps = sorted(set(data.odom_times))
    assert np.allclose(np.diff(stamps), 1e9 / odom_rate)
    # the ground truth at each odometry instant, and where each piece of the path began
    assert set(stamps) < set(data.truth_times)
    # header stamps of the odometry never go back
    assert all(b >= a for a, b in zip(data.odom_times, data.odom_times[1:], strict=False))
    # each command entered the link at its send instant, the lockstep's clock then (a
    # late /clock at the link would stamp an earlier arrival: another delay than the batch's)
    sends = [float(s["send_time"]) for s in data.status]
    arrivals = [r.arrival_time for r in data.records if r.link_index == CMD_LINK]
    assert np.allclose(arrivals, sends, rtol=0.0, atol=1e-9), (arrivals, sends)
    # the recorded delays are exactly the model's at the recorded arrival times
    analysis = analyse_bag(result.bag_path)
    assert analysis.model_check is not None
    assert analysis.model_check.max_abs_diff < 1e-9
    assert analysis.model_check.drop_mismatches == 0
    assert np.all(np.diff(analysis.arrival_times) > 0)
    # ... and the lockstep makes the graph the batch loop: same states, same delays
    scenario, _ = calibrated_scenario(run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6
    sent = min(len(analysis.delays), steps)
    assert np.allclose(analysis.delays[:sent], batch.delays[:sent], equal_nan=True)
    assert math.isclose(analysis.metrics.rmse, batch.metrics.rmse, rel_tol=1e-6)
    # the bag is also read by the mcap reader and by rosbags' AnyReader
    assert sum(1 for _ in read_messages(result.bag_path, ["/clock"])) == counts["/clock"]


@pytest.mark.slow
def test_real_time_graph_records_model_delays(tmp_path: Path, ros_domain_id: int) -> None:
    duration = 6.0
    result = run_graph(
        "S3", tmp_path, "real", duration=duration, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    types = resolved_topics_of(result.run.graph)
    assert "/clock" not in types
    _check_bag(result.bag_path, types)
    analysis = analyse_bag(result.bag_path)
    counts = analysis.topic_counts
    ticks = duration / result.run.scenario.dt
    # the controller ticks on its own timer, from the start of the run until it is
    # stopped (a little after the plant's end, however long stopping takes): count the
    # ticks inside the run, one per period
    data = read_bag_data(result.bag_path)
    assert data.t0_ns is not None
    begin, end = data.t0_ns / 1e9, data.t0_ns / 1e9 + duration
    in_run = [s for s in data.status if begin <= float(s["tick_time"]) <= end]
    assert 0.8 * ticks <= len(in_run) <= ticks + 1
    assert 0.8 * 50 * duration <= counts["/odom"] <= 50 * duration + 5
    assert analysis.model_check is not None
    # same stream, same arrival times: the emulator applied exactly the model's delays
    assert analysis.model_check.max_abs_diff < 1e-9
    assert analysis.metrics.samples >= 0.8 * ticks


def test_odometry_over_a_second_link(tmp_path: Path, ros_domain_id: int) -> None:
    """graph.link_odom: /odom also crosses an emulated link (its type taken from the graph)."""
    data = load_scenario("S2").to_dict()
    data["graph"] = {"link_odom": True}
    scenario_file = tmp_path / "S2_odom_link.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration=2.0, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    types = resolved_topics_of(result.run.graph)
    assert types["/wifi/odom_rx"] == "nav_msgs/msg/Odometry"
    _check_bag(result.bag_path, types)
    bag = read_bag_data(result.bag_path)
    odom_records = [r for r in bag.records if r.link_index == ODOM_LINK]
    assert len(odom_records) >= 0.9 * bag.topic_counts["/odom"]
    assert bag.topic_counts["/wifi/odom_rx"] >= 0.9 * len(odom_records)
    # the controller sees the odometry only after the link delivered it: always older
    solved = [s for s in bag.status if s["fallback"] != NO_ODOMETRY]
    ages = [float(s["tick_time"]) - float(s["odom_stamp"]) for s in solved]
    assert ages and min(ages) > 0.0
    # one status per tick, those skipped before the first odometry arrived too (no command)
    assert len(bag.status) == 20
    assert bag.topic_counts["/wifi/cmd_vel_tx"] == len(solved)


def test_packetized_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    """S3w: plans over the link to the plant's plan buffer; the graph is the batch loop."""
    result = run_graph(
        "S3w", tmp_path, "sim", duration=DURATION, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    run = result.run
    assert run.graph.command == "plan"
    types = resolved_topics_of(run.graph)
    assert types["/wifi/plan_tx"] == types["/plan"] == "trajectory_msgs/msg/MultiDOFJointTrajectory"
    _check_bag(result.bag_path, types)
    data = read_bag_data(result.bag_path)
    steps = round(DURATION / run.scenario.dt)
    assert data.topic_counts["/controller/status"] == steps
    assert data.topic_counts["/wifi/plan_tx"] == steps
    # the same plans, the same delays, the same states as the batch loop's plan buffer
    analysis = analyse_bag(result.bag_path)
    scenario, _ = calibrated_scenario(run.scenario.replace(steps=steps))
    assert scenario.controller.timing == run.scenario.controller.timing
    batch = run_rollout(scenario, 0)
    sent = min(len(analysis.delays), steps)
    assert np.allclose(analysis.delays[:sent], batch.delays[:sent], equal_nan=True)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6
    assert math.isclose(analysis.metrics.rmse, batch.metrics.rmse, rel_tol=1e-6)


def test_twist_stamped_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    """graph.command twist_stamped: the stamp orders commands, stale ones are discarded."""
    data = load_scenario("S3").to_dict()
    data["graph"] = {"command": "twist_stamped"}
    scenario_file = tmp_path / "S3_stamped.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration=2.0, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    types = resolved_topics_of(result.run.graph)
    assert types["/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
    _check_bag(result.bag_path, types)
    analysis = analyse_bag(result.bag_path)
    steps = 20
    scenario, _ = calibrated_scenario(result.run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6


def _graph_equals_batch(result: GraphRunResult, steps: int) -> tuple[float, RolloutResult]:
    """Max |state - batch state| [m] of a graph run over ``steps`` ticks, and the batch run."""
    analysis = analyse_bag(result.bag_path)
    scenario, _ = calibrated_scenario(result.run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    sent = np.isfinite(batch.send_times)
    difference = np.max(np.abs(analysis.states - batch.states[1:]), axis=1)
    first = int(np.argmax(difference > 1e-6)) + 1 if np.any(difference > 1e-6) else 0
    where = f"max {np.max(difference):.3g} m, first sample off by > 1e-6 m: {first}"
    assert np.allclose(analysis.delays, batch.delays[sent], equal_nan=True), where
    assert math.isclose(analysis.metrics.rmse, batch.metrics.rmse, rel_tol=1e-6), where
    return float(np.max(difference)), batch


def test_odometry_link_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    """graph.link_odom: the handshake draws nothing, tick 0 is the batch loop's, the
    controller has every odometry delivered before its tick (was 0.18 m off)."""
    data = load_scenario("S3").to_dict()
    data["graph"] = {"link_odom": True}
    scenario_file = tmp_path / "S3_odom_link.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration=DURATION, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    steps = round(DURATION / result.run.scenario.dt)
    difference, _ = _graph_equals_batch(result, steps)
    assert difference < 1e-9


def test_moving_disc_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    """A disc crossing the path: its state on obstacles/state (recorded), the controller's
    prediction and the run are the batch loop's."""
    data = load_scenario("S2").to_dict()
    # crosses the path at t ~ 2 s: the robot swerves (the disc changes the solves)
    data["world"]["moving_obstacles"] = [
        {"radius": 0.1, "start": [0.97, -0.2], "velocity": [0.0, 0.29]}
    ]
    scenario_file = tmp_path / "S2_moving.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration=DURATION, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    run = result.run
    types = resolved_topics_of(run.graph, world=run.scenario.world)
    assert types["/obstacles/state"] == "trajectory_msgs/msg/MultiDOFJointTrajectory"
    _check_bag(result.bag_path, types)
    steps = round(DURATION / run.scenario.dt)
    bag = read_bag_data(result.bag_path)
    assert bag.topic_counts["/obstacles/state"] == steps  # one per tick, none repeated
    difference, batch = _graph_equals_batch(result, steps)
    assert difference < 1e-12
    still = calibrated_scenario(load_scenario("S2").replace(steps=steps))[0]
    assert np.max(np.abs(run_rollout(still, 0).states - batch.states)) > 0.05  # it mattered


@pytest.mark.parametrize("controller", ["nmpc", "wireless_aware"])
def test_stress_scenario_graph_reproduces_the_batch_loop(
    tmp_path: Path, ros_domain_id: int, controller: str
) -> None:
    """The stress suite's file, 40 steps: odometry and the discs' state each over their
    own flow of the link, bursts, process and odometry noise, two crossing discs.

    The wireless-aware file's ``playback: acknowledged``: the controller node reads the
    robot's plan reports from the echoes on ``plant/cmd_received``, up to the stamp of
    the odometry it holds, as the batch loop passes ``UnicyclePlant.received``."""
    duration = 4.0
    data = load_scenario(f"stress/{controller}").to_dict()
    scenario_file = tmp_path / f"stress_{controller}.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    run = result.run
    assert run.scenario.world.perception_link and run.graph.link_odom
    types = resolved_topics_of(run.graph, world=run.scenario.world)
    _check_bag(result.bag_path, types)
    bag = read_bag_data(result.bag_path)
    steps = round(duration / run.scenario.dt)
    assert bag.topic_counts["/obstacles/state"] == steps
    assert bag.topic_counts["/controller/status"] == steps
    obstacle_records = [r for r in bag.records if r.link_index == 2]
    assert len(obstacle_records) == steps  # one draw per tick, as the batch loop's flow
    difference, _ = _graph_equals_batch(result, steps)
    # the graph's clock is integer ns: each command takes effect up to 0.5 ns off the
    # batch loop's float instant (|du| ~ 0.5 m/s over 0.5 ns: a few 1e-10 m)
    assert difference < 2e-9
    if run.scenario.controller.playback == "acknowledged":  # the reports were used: the
        # batch loop without them (predicted playback) is 6e-5 m away
        predicted = run.scenario.with_controller(playback="predicted").replace(steps=steps)
        batch = run_rollout(calibrated_scenario(predicted)[0], 0)
        analysis = analyse_bag(result.bag_path)
        assert np.max(np.abs(analysis.states - batch.states[1:])) > 1e-6


def test_zero_delay_feedback_is_seen_by_the_tick_it_arrives_at(
    tmp_path: Path, ros_domain_id: int
) -> None:
    """The ideal link (zero delay): the odometry and the discs' state of tick k arrive at
    ``k h`` itself, so tick k uses them (the batch loop's ``arrival <= t_k``); the tick's
    manifest names them, and the controller waits until it holds them."""
    duration = 3.0
    data = load_scenario("stress/nmpc").to_dict()
    data["link"]["enabled"] = False
    scenario_file = tmp_path / "stress_ideal.yaml"
    scenario_file.write_text(yaml.safe_dump(data))
    result = run_graph(
        scenario_file, tmp_path, "sim", duration, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    steps = round(duration / result.run.scenario.dt)
    bag = read_bag_data(result.bag_path)
    solved = [s for s in bag.status if s["fallback"] != NO_ODOMETRY]
    assert len(solved) == steps  # tick 0 too: the odometry of t0 arrived at t0
    # every tick solved on its own odometry and discs' state (delivered at the tick)
    assert all(float(s["odom_stamp"]) == float(s["tick_time"]) for s in solved)
    assert all(float(s["obstacle_stamp"]) == float(s["tick_time"]) for s in solved)
    difference, _ = _graph_equals_batch(result, steps)
    assert difference < 2e-9
