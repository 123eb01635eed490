"""Every node of a run in one process (``orchestrate --one-process``, ``graph_nodes``).

The graph in one process on rclpy's EventsExecutor is the batch loop (states within
1e-6 m, the bag complete), and the EventsExecutor fires a timer on the simulated
clock (the controller's tick) once at each ``/clock`` step past its due time.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.graph.orchestrate import main as orchestrate_main
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_bringup.graph.ros_one_process import arguments
from wifi_nmpc_common.errors import ConfigError

DURATION = 3.0  # [s] simulated

# A node on the simulated clock with a 0.1 s timer, and a /clock publisher in the same
# process stepping 0.02 s at a time (as the plant's lockstep does), both on the
# EventsExecutor; after each step the executor runs until idle. Prints the clock
# times at which the timer ran.
_TIMER_SCRIPT = """
import json, time
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
rclpy.init()
owner = Node("owner")
user = Node("user", parameter_overrides=[Parameter("use_sim_time", value=True)])
pub = owner.create_publisher(Clock, "/clock", 100)
fired = []
user.create_timer(0.1, lambda: fired.append(user.get_clock().now().nanoseconds))
executor = EventsExecutor()
executor.add_node(owner)
executor.add_node(user)
deadline = time.monotonic() + 30.0
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    executor.spin_once(timeout_sec=0.01)
for step in range(1, 51):
    message = Clock()
    message.clock.sec, message.clock.nanosec = divmod(step * 20_000_000, 10**9)
    pub.publish(message)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.005)
print(json.dumps(fired))
rclpy.shutdown()
"""


def test_graph_nodes_arguments_pick_the_executor_and_override_the_settle() -> None:
    executor, ros_args = arguments(["graph_nodes", "--ros-args", "--params-file", "p.yaml"])
    assert executor == "events"
    assert ros_args == [
        "graph_nodes",
        "--ros-args",
        "--params-file",
        "p.yaml",
        "--ros-args",
        "-p",
        "sim_settle:=0.0",
        "-p",
        "executor:=events",
    ]
    executor, ros_args = arguments(["graph_nodes", "--executor", "single", "--ros-args"])
    assert executor == "single" and "--executor" not in ros_args
    with pytest.raises(ConfigError, match=r"graph_nodes.--executor.*'fast'"):
        arguments(["graph_nodes", "--executor", "fast"])


@pytest.mark.ros
def test_events_executor_fires_a_sim_time_timer_at_each_clock_step(
    ros_env: dict[str, str],
) -> None:
    done = subprocess.run(
        [sys.executable, "-c", _TIMER_SCRIPT],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    fired = json.loads(done.stdout.strip().splitlines()[-1])
    # once at each 0.1 s of the simulated clock (50 steps of 0.02 s: 1.0 s), on time
    assert fired == [k * 100_000_000 for k in range(1, 11)]


@pytest.mark.ros
def test_one_process_graph_reproduces_the_batch_loop(tmp_path: Path, ros_domain_id: int) -> None:
    result = run_graph(
        "S2",
        tmp_path,
        "sim",
        duration=DURATION,
        domain_id=ros_domain_id,
        progress=None,
        one_process=True,
    )
    assert result.success, {n: p.read_text()[-3000:] for n, p in result.log_paths.items()}
    assert result.exit_codes == {"nodes": 0}
    assert set(result.log_paths) == {"nodes", "recorder", "link_emulator", "controller", "plant"}
    log = result.log_paths["nodes"].read_text()
    assert "waits per tick [ms]:" in log and "0 timeouts" in log
    steps = round(DURATION / result.run.scenario.dt)
    data = read_bag_data(result.bag_path)
    counts = data.topic_counts
    # the bag is complete: the recorder in the process kept pace with the graph
    assert counts["/controller/status"] == counts["/wifi/cmd_vel_tx"] == steps
    assert counts["/wifi/latency"] == steps
    assert counts["/odom"] >= result.run.graph.odom_rate * DURATION + 1
    analysis = analyse_bag(result.bag_path)
    scenario, _ = calibrated_scenario(result.run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    assert np.allclose(analysis.delays[:steps], batch.delays[:steps], equal_nan=True)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6
    assert math.isclose(analysis.metrics.rmse, batch.metrics.rmse, rel_tol=1e-6)


def test_orchestrate_help_names_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        orchestrate_main(["--help"])
    assert "--one-process" in capsys.readouterr().out
