"""``scenario.launch.py``: two namespaced robots from the installed launch file.

Runs only where ``launch`` and ``launch_ros`` import (a full ROS 2 install);
the PyPI wheels of this venv have neither, so it skips here unless they are
put on PYTHONPATH.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.bags.bagfile import bag_topics
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_common.ament import share_directory

pytest.importorskip("launch")
pytest.importorskip("launch_ros")

pytestmark = pytest.mark.ros

DURATION = 1.5  # [s] simulated

# what `ros2 launch <file> name:=value ...` does, without ros2cli
_RUNNER = """
import sys
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

path, *arguments = sys.argv[1:]
service = LaunchService(argv=arguments)
service.include_launch_description(
    IncludeLaunchDescription(
        PythonLaunchDescriptionSource(path),
        launch_arguments=[tuple(a.split(":=", 1)) for a in arguments],
    )
)
sys.exit(service.run())
"""


def test_two_namespaced_robots_from_the_launch_file(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    launch_file = share_directory("wifi_nmpc_bringup") / "launch" / "scenario.launch.py"
    assert launch_file.is_file()
    output = tmp_path / "runs"
    result = subprocess.run(
        [
            sys.executable,
            "-c",
            _RUNNER,
            str(launch_file),
            "scenario:=S2",
            "time_mode:=sim",
            f"duration:={DURATION}",
            "namespace:=robot1,robot2",
            f"output:={output}",
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    log = result.stdout[-4000:] + result.stderr[-4000:]
    assert result.returncode == 0, log
    assert "Traceback" not in log, log
    bags = {bag.parent.name.split("_")[1]: bag for bag in sorted(output.glob("*/bag"))}
    assert set(bags) == {"robot1", "robot2"}, sorted(output.iterdir())
    scenario = load_scenario("S2")
    steps = round(DURATION / scenario.dt)
    resolved, _ = calibrated_scenario(scenario.replace(steps=steps))
    for index, robot in enumerate(("robot1", "robot2")):
        topics = bag_topics(bags[robot])
        assert all(t.startswith(f"/{robot}/") for t in topics), sorted(topics)
        assert f"/{robot}/clock" in topics  # its own lockstep clock
        data = read_bag_data(bags[robot])
        assert data.topic_counts[f"/{robot}/controller/status"] == steps
        # robot i is rollout i of the batch loop
        analysis = analyse_bag(bags[robot], rollout=index)
        batch = run_rollout(resolved, index)
        assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-6, robot
