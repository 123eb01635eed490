"""Remaps and namespaces: every check uses resolved names, a namespace moves a whole robot."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.bags.bagfile import bag_topics
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_bringup.graph.params import resolved_topics_of

if TYPE_CHECKING:
    from conftest import ProcessPool, RosProbe

pytestmark = pytest.mark.ros

DURATION = 1.5  # [s] simulated


def _logs(result: object) -> dict[str, str]:
    return {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}  # type: ignore[attr-defined]


def _run_s2(tmp_path: Path, ros_domain_id: int, **naming: Any) -> tuple[Any, dict[str, str]]:
    """S2 through the graph for DURATION (sim time) with ``naming`` (remaps or namespace).

    Returns the run (asserted successful) and its bag's topics.
    """
    result = run_graph(
        "S2",
        tmp_path,
        "sim",
        duration=DURATION,
        domain_id=ros_domain_id,
        progress=None,
        **naming,
    )
    assert result.success, _logs(result)
    return result, bag_topics(result.bag_path)


def test_plant_start_check_follows_a_remap(processes: ProcessPool, ros_probe: RosProbe) -> None:
    """-r /cmd_vel:=/robot/cmd_vel: a publisher on the old name does not start the run."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    plant = processes.node(
        "plant", "unicycle_sim", "plant_node", "-r", "/cmd_vel:=/robot/cmd_vel", odom_rate=20.0
    )
    node, _executor = ros_probe.open("remap_probe")
    node.create_subscription(Odometry, "/odom", lambda _m: None, 10)
    node.create_publisher(Twist, "/cmd_vel", 10)  # the old name: unrelated now
    deadline = time.monotonic() + 30.0
    while "ready;" not in plant.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(2.0)
    assert "started:" not in plant.log_text(), plant.log_text()
    node.create_publisher(Twist, "/robot/cmd_vel", 10)  # the remapped name
    while "started:" not in plant.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "started:" in plant.log_text(), plant.log_text()


def test_remapped_graph_runs(tmp_path: Path, ros_domain_id: int) -> None:
    """The docs' example remap on every node: the run starts, the command moves topic."""
    result, topics = _run_s2(tmp_path, ros_domain_id, remaps=[("/cmd_vel", "/robot/cmd_vel")])
    assert "/robot/cmd_vel" in topics and "/cmd_vel" not in topics, sorted(topics)
    data = read_bag_data(result.bag_path)
    steps = round(DURATION / result.run.scenario.dt)
    assert data.topic_counts["/controller/status"] == steps
    assert data.topic_counts["/robot/cmd_vel"] >= steps - 2


def test_namespaced_graph_is_the_same_robot(tmp_path: Path, ros_domain_id: int) -> None:
    """--namespace /robot1: every topic (and the sim clock) under it; the same rollout."""
    result, topics = _run_s2(tmp_path, ros_domain_id, namespace="robot1")
    assert all(t.startswith("/robot1/") for t in topics), sorted(topics)
    expected = resolved_topics_of(result.run.graph, "/robot1")
    assert "/robot1/clock" in expected and "/robot1/odom" in expected
    assert {t: topics.get(t) for t in expected} == expected
    data = read_bag_data(result.bag_path)
    assert data.namespace == "/robot1"
    steps = round(DURATION / result.run.scenario.dt)
    assert data.topic_counts["/robot1/controller/status"] == steps
    analysis = analyse_bag(result.bag_path)
    scenario, _ = calibrated_scenario(result.run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6
