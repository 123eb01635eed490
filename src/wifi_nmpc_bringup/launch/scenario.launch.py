"""Run a scenario through the ROS graph: ``ros2 launch wifi_nmpc_bringup scenario.launch.py``.

::

    ros2 launch wifi_nmpc_bringup scenario.launch.py scenario:=S2
    ros2 launch wifi_nmpc_bringup scenario.launch.py scenario:=S3 time_mode:=real duration:=20
    ros2 launch wifi_nmpc_bringup scenario.launch.py scenario:=S2 namespace:=robot1,robot2
    ros2 launch wifi_nmpc_bringup scenario.launch.py scenario:=S2 cpu_placement:=auto

The launch counterpart of ``orchestrate``: the same params file per robot
(``wifi_nmpc_bringup.graph.orchestrate.prepare_robots``), the recorder, the
link emulator, the controller and the plant of each robot started as
``launch_ros`` nodes in the robot's namespace (a comma-separated ``namespace``
starts one robot per entry, robot i on rollout ``rollout + i``). The launch
shuts down once every plant has finished its run; each recorder then closes
its bag under ``<output>/<scenario>_<robot>_<mode>_<stamp>_<pid>/bag``.
``cpu_placement`` (``off``, ``auto``, ``CONTROLLER[:OTHERS]``: the rule of
``wifi_nmpc_bringup.graph.placement``) starts each node through that module's exec
prefix on its CPU set: the controllers on theirs, every other node on the others'.
"""

from __future__ import annotations

import sys
from pathlib import Path

from launch import LaunchContext, LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from wifi_nmpc_bringup.graph.orchestrate import GRAPH_PROCESSES, prepare_robots
from wifi_nmpc_bringup.graph.placement import OFF, format_cpus, parse_placement
from wifi_nmpc_common.errors import WifiNmpcError

# name, default, description
ARGUMENTS = (
    ("scenario", "S2", "shipped scenario name (S1 ... S4d) or a scenario file"),
    ("namespace", "", "robot namespace; comma-separated: one robot per entry"),
    ("time_mode", "", "sim | real; empty: the scenario's graph.time_mode"),
    ("duration", "", "run length [s]; empty: the scenario's steps * dt"),
    ("rollout", "0", "rollout index of the first robot (random streams)"),
    ("output", "results/launch", "run directories are created under it"),
    ("cpu_placement", OFF, "off | auto | CONTROLLER[:OTHERS] CPU lists (graph.placement)"),
)


def _robots(context: LaunchContext) -> list:
    values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    namespaces = [n.strip() for n in values["namespace"].split(",")] or ["/"]
    try:  # the placement first: a bad spec creates no run directory
        placement = parse_placement(values["cpu_placement"], field="cpu_placement")
        runs = prepare_robots(
            values["scenario"],
            Path(values["output"]),
            [n or "/" for n in namespaces],
            values["time_mode"] or None,
            float(values["duration"]) if values["duration"] else None,
            int(values["rollout"]),
        )
    except (WifiNmpcError, ValueError) as error:
        return [
            LogInfo(msg=f"[scenario.launch.py] refusing to start: {error}"),
            EmitEvent(event=Shutdown(reason="bad launch argument")),
        ]
    actions: list = []
    plants = []
    for run in runs:
        actions.append(LogInfo(msg=f"[scenario.launch.py] {run.namespace}: {run.directory}"))
        for name, package, executable, _ready in GRAPH_PROCESSES:
            prefix = (
                None
                if placement is None
                else f"{sys.executable} -m wifi_nmpc_bringup.graph.placement "
                f"{format_cpus(placement.cpus_of(name))} --"
            )
            node = Node(
                prefix=prefix,
                package=package,
                executable=executable,
                name=name,
                namespace=run.namespace,
                parameters=[str(run.params_file)],
                remappings=list(run.remaps),
                output="screen",
            )
            actions.append(node)
            if name == "plant":
                plants.append(node)
    finished: set[int] = set()

    def on_plant_exit(event: object, _context: LaunchContext) -> list:
        finished.add(id(getattr(event, "action", event)))
        if len(finished) < len(plants):
            return []
        return [EmitEvent(event=Shutdown(reason="every plant finished its run"))]

    for plant in plants:
        actions.append(
            RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=on_plant_exit))
        )
    return actions


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the robots they describe."""
    return LaunchDescription(
        [
            *(DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS),
            OpaqueFunction(function=_robots),
        ]
    )
