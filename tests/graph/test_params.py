"""Scenario -> node parameters, the graph section, bag sampling and the CLIs' bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from unicycle_sim.plant import PlantConfig
from wifi6_link_emulator.config import LinkConfig
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.monitor_config import MonitorConfig
from wifi_nmpc_bringup.bags.analysis import main as analyse_main
from wifi_nmpc_bringup.bags.analysis import sample_states
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.graph import GraphConfig
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.orchestrate import main as orchestrate_main
from wifi_nmpc_bringup.graph.params import node_sections, prepare_run, topics_of
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.world.world import WorldConfig


def test_graph_config_validates_and_round_trips() -> None:
    config = GraphConfig.from_dict({"time_mode": "real", "odom_rate": 20.0})
    assert GraphConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match=r"graph\.odom_rate.*\[0\.1, 1000\]"):
        GraphConfig.from_dict({"odom_rate": 0.0})
    with pytest.raises(ConfigError, match=r"graph\.time_mode"):
        GraphConfig.from_dict({"time_mode": "warp"})
    with pytest.raises(ConfigError, match=r"graph\.odom_hz.*unknown key"):
        GraphConfig.from_dict({"odom_hz": 5})


def test_prepare_run_writes_a_ros2_params_file(tmp_path: Path) -> None:
    run = prepare_run(load_scenario("S2"), tmp_path / "run", "sim", duration=4.0)
    document = yaml.safe_load(run.params_file.read_text())
    assert set(document) == {"recorder", "link_emulator", "controller", "plant"}
    plant = document["plant"]["ros__parameters"]
    assert plant["publish_clock"] is True and plant["use_sim_time"] is True
    assert plant["end_time"] == 4.0
    assert plant["config_file"] == str(run.node_files["plant"])
    controller = document["controller"]["ros__parameters"]
    assert controller["send_offset"] == pytest.approx(run.scenario.batch.compute_time)
    link = document["link_emulator"]["ros__parameters"]
    assert link["cmd"]["reliability"] == "best_effort"  # the lossy link: best effort
    recorder = document["recorder"]["ros__parameters"]
    assert set(recorder["expected_topics"]) == {f"{t}={k}" for t, k in topics_of(run.graph).items()}
    # the resolved scenario the nodes read loads again, calibration applied
    assert load_scenario(run.scenario_file).calibrate is False


def test_each_node_gets_its_resolved_sections_and_they_validate(tmp_path: Path) -> None:
    raw = load_scenario("S4")  # calibrate: true
    with pytest.raises(ConfigError, match=r"controller\.calibrate"):
        node_sections(raw)
    resolved, calibration = calibrated_scenario(raw)
    assert calibration is not None
    sections = node_sections(resolved)
    assert set(sections["plant"]) == {"run", "plant", "world"}
    assert set(sections["controller"]) == {"controller", "world", "monitor"}
    assert set(sections["link_emulator"]) == {"run", "link", "link_changes"}
    assert MonitorConfig.from_dict(sections["controller"]["monitor"]) == resolved.monitor
    assert sections["link_emulator"]["link_changes"] == {"changes": []}
    assert "calibrate" not in sections["controller"]["controller"]
    # the classes the nodes validate with read back exactly the resolved scenario
    assert RunConfig.from_dict(sections["plant"]["run"]) == resolved.run
    assert RunConfig.from_dict(sections["link_emulator"]["run"]).seed == resolved.seed
    assert PlantConfig.from_dict(sections["plant"]["plant"]) == resolved.plant
    assert WorldConfig.from_dict(sections["plant"]["world"]) == resolved.world
    controller = ControllerConfig.from_dict(sections["controller"]["controller"])
    assert controller == resolved.controller and controller.delta_p99 == calibration.delta_p99
    assert LinkConfig.from_dict(sections["link_emulator"]["link"]) == resolved.link
    run = prepare_run(raw, tmp_path / "run", "sim")
    for name, path in run.node_files.items():
        assert yaml.safe_load(path.read_text()) == node_sections(run.scenario)[name]
        assert run.parameters[name]["config_file"] == str(path)


def test_dry_run_writes_the_files_and_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert orchestrate_main(["S2", "--dry-run", "--output", str(tmp_path)]) == 0
    printed = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines())
    assert set(printed) == {"scenario", "link_emulator", "controller", "plant", "params"}
    assert all(Path(path).is_file() for path in printed.values())
    assert not list(tmp_path.glob("*/bag"))


def test_real_time_run_has_no_clock_owner(tmp_path: Path) -> None:
    run = prepare_run(load_scenario("S3"), tmp_path / "run", "real")
    plant = run.parameters["plant"]
    assert plant["publish_clock"] is False and plant["use_sim_time"] is False
    assert run.parameters["controller"]["send_offset"] == 0.0
    assert "/clock" not in topics_of(run.graph)


def test_sample_states_interpolates_linearly_with_unwrapped_heading() -> None:
    times = [0, 1_000_000_000, 2_000_000_000]
    states = [(0.0, 0.0, math.pi - 0.1), (1.0, 2.0, -math.pi + 0.1), (2.0, 4.0, -math.pi + 0.3)]
    at = np.array([0.5e9, 1.5e9, 3.0e9])
    sampled = sample_states(times, states, at)
    assert sampled[0, :2] == pytest.approx([0.5, 1.0])
    assert sampled[0, 2] == pytest.approx(math.pi)  # across the +-pi cut, not through 0
    assert sampled[1, :2] == pytest.approx([1.5, 3.0])
    assert np.all(np.isnan(sampled[2]))  # outside the recorded span


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert orchestrate_main(["S2", "--domain-id", "500"]) == 2
    assert "--domain-id must be in [0, 232]" in capsys.readouterr().err
    assert orchestrate_main(["no_such_scenario", "--output", str(tmp_path)]) == 2
    assert "scenario" in capsys.readouterr().err
    assert analyse_main([str(tmp_path / "missing")]) == 2
    assert "analyse:" in capsys.readouterr().err


def test_a_namespaced_run_keys_its_nodes_and_moves_its_clock(tmp_path: Path) -> None:
    from wifi_nmpc_bringup.graph.params import resolved_topics_of

    run = prepare_run(load_scenario("S2"), tmp_path / "run", "sim", namespace="robot1")
    document = yaml.safe_load(run.params_file.read_text())
    assert set(document) == {
        "/robot1/recorder",
        "/robot1/link_emulator",
        "/robot1/controller",
        "/robot1/plant",
    }
    assert run.namespace == "/robot1"
    assert run.remaps == (("/clock", "/robot1/clock"),)
    arguments = run.ros_arguments()
    assert arguments[:4] == ["-r", "__ns:=/robot1", "-r", "/clock:=/robot1/clock"]
    assert arguments[-2:] == ["--params-file", str(run.params_file)]
    recorder = document["/robot1/recorder"]["ros__parameters"]
    assert set(recorder["topics"]) == set(topics_of(run.graph))  # relative: its robot's only
    resolved = resolved_topics_of(run.graph, "/robot1")
    assert "/robot1/clock" in resolved and "/robot1/controller/status" in resolved
    # no namespace: plain keys, no remaps; real time: no clock to move
    plain = prepare_run(load_scenario("S2"), tmp_path / "plain", "sim")
    assert plain.remaps == () and plain.ros_arguments()[0] == "--params-file"
    real = prepare_run(load_scenario("S2"), tmp_path / "real", "real", namespace="/r2")
    assert real.remaps == ()
    with pytest.raises(ConfigError, match="namespace"):
        prepare_run(load_scenario("S2"), tmp_path / "bad", "sim", namespace="robot-1")


def test_moving_discs_and_the_perception_link_in_the_params(tmp_path: Path) -> None:
    """stress/nmpc: odometry and the discs' state each over their own flow of the link."""
    run = prepare_run(load_scenario("stress/nmpc"), tmp_path / "run", "sim", duration=1.0)
    document = yaml.safe_load(run.params_file.read_text())
    link = document["link_emulator"]["ros__parameters"]
    assert link["links"] == ["cmd", "odom", "obstacles"]  # record link_index 2: the discs
    assert link["obstacles"]["input_topic"] == "obstacles/state"
    assert link["obstacles"]["output_topic"] == "wifi/obstacles_rx"
    controller = document["controller"]["ros__parameters"]
    assert controller["obstacles_topic"] == "wifi/obstacles_rx"
    assert controller["skip_without_odometry"] is True  # the batch loop's tick rule
    plant = document["plant"]["ros__parameters"]
    assert plant["obstacles_through_link"] is True and plant["odom_through_link"] is True
    assert "wifi/obstacles_rx=controller" in plant["required_subscribers"]
    assert "obstacles/state=link_emulator" in plant["required_subscribers"]
    topics = topics_of(run.graph, run.scenario.world)
    kind = "trajectory_msgs/msg/MultiDOFJointTrajectory"
    assert topics["obstacles/state"] == topics["wifi/obstacles_rx"] == kind
    recorder = document["recorder"]["ros__parameters"]
    assert set(recorder["topics"]) == set(topics)  # both recorded
    # without the perception link: the plant's state straight to the controller, the tick's own
    direct = load_scenario("stress/nmpc")
    direct = direct.replace(
        world=WorldConfig.from_dict({**direct.world.to_dict(), "perception_link": False})
    )
    run = prepare_run(direct, tmp_path / "direct", "sim", duration=1.0)
    document = yaml.safe_load(run.params_file.read_text())
    controller = document["controller"]["ros__parameters"]
    assert (
        controller["obstacles_topic"] == "obstacles/state" and controller["max_obstacle_age"] == 0
    )
    assert document["link_emulator"]["ros__parameters"]["links"] == ["cmd", "odom"]
    assert "wifi/obstacles_rx" not in topics_of(run.graph, run.scenario.world)


@pytest.mark.parametrize(("playback", "waits"), [("acknowledged", True), ("predicted", False)])
def test_the_plant_waits_for_the_controllers_echo_subscription_when_it_reads_plan_reports(
    tmp_path: Path, playback: str, waits: bool
) -> None:
    """``playback: acknowledged``: the controller reads the plan echoes (its plan reports),
    so the plant starts only once they reach it (none is published before the match)."""
    scenario = load_scenario("stress/wireless_aware").with_controller(playback=playback)
    run = prepare_run(scenario, tmp_path / "run", "sim", duration=1.0)
    plant = yaml.safe_load(run.params_file.read_text())["plant"]["ros__parameters"]
    assert ("plant/cmd_received=controller" in plant["required_subscribers"]) is waits
