"""Scenario -> node parameters: the ROS 2 params file of one graph run (pure).

:func:`prepare_run` resolves a scenario once (the link calibration of the tube /
delay compensation applied by
:func:`~wifi_nmpc_bringup.config.calibration.calibrated_scenario`, as the batch
loop does it) and writes into the run directory

- ``scenario.yaml``: the resolved scenario (the record of the run; ``analyse``
  reads it);
- ``nodes/<node>.yaml``: each node's resolved sections (:func:`node_sections`),
  every value explicit, which the node validates with its package's config class;
- ``params.yaml``: a standard ROS 2 parameters file::

    plant:
      ros__parameters:
        config_file: <run>/nodes/plant.yaml
        use_sim_time: true
        publish_clock: true
        ...

passed to every node with ``--ros-args --params-file <run>/params.yaml``; it
holds the node-level parameters (rates, QoS, timing).

For a robot in a namespace (``namespace="/robot1"``) the params file's keys are
the nodes' fully qualified names (``/robot1/plant``), the recorder records only
that robot's topics, and in simulated time every node remaps ``/clock`` to
``/robot1/clock`` (:func:`graph_remaps`), so robots in one ROS domain each run
their own lockstep. Topic names are relative (:mod:`wifi_nmpc_common.wire`):
the nodes resolve them in their namespace and with their remaps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from wifi_mpc_controller.plan_reports import uses_reports
from wifi_nmpc_bringup.config.calibration import (
    Calibration,
    calibrated_scenario,
    rollout_controller,
)
from wifi_nmpc_bringup.config.graph import GraphConfig
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.send_instants import SEND_INSTANTS_TOPIC, SEND_INSTANTS_TYPE
from wifi_nmpc_common.tick_manifest import TICK_MANIFEST_TOPIC, TICK_MANIFEST_TYPE
from wifi_nmpc_common.wire import (
    CLOCK_TOPIC,
    CMD_RECEIVED_TOPIC,
    COMMAND_TYPES,
    GROUND_TRUTH_TOPIC,
    LATENCY_TOPIC,
    MOVING_OBSTACLES_RX_TOPIC,
    MOVING_OBSTACLES_TOPIC,
    MOVING_OBSTACLES_TYPE,
    OBSTACLES_TOPIC,
    ODOM_RX_TOPIC,
    ODOM_TOPIC,
    REFERENCE_PATH_TOPIC,
    STATUS_TOPIC,
    command_topics,
    link_names,
    normalise_namespace,
    resolve_topic,
)
from wifi_nmpc_common.world.world import WorldConfig

NODE_NAMES = ("recorder", "link_emulator", "controller", "plant")

# topic -> type of every topic the graph publishes (the recorder subscribes at start)
GRAPH_TOPICS = {
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    ODOM_TOPIC: "nav_msgs/msg/Odometry",
    GROUND_TRUTH_TOPIC: "nav_msgs/msg/Odometry",
    CMD_RECEIVED_TOPIC: "geometry_msgs/msg/TwistStamped",
    LATENCY_TOPIC: "std_msgs/msg/Float64MultiArray",
    STATUS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    OBSTACLES_TOPIC: "visualization_msgs/msg/MarkerArray",
    REFERENCE_PATH_TOPIC: "nav_msgs/msg/Path",
    SEND_INSTANTS_TOPIC: SEND_INSTANTS_TYPE,  # simulated time: the lockstep's, to the link
    TICK_MANIFEST_TOPIC: TICK_MANIFEST_TYPE,  # simulated time: the lockstep's, to the controller
}


def node_sections(scenario: Scenario, rollout: int = 0) -> dict[str, dict[str, Any]]:
    """``node name -> {section: mapping}``: what each node reads from its ``config_file``.

    The link emulator gets rollout ``rollout``'s link: its TWT phase drawn from the
    seed unless the scenario pins it (:meth:`Scenario.rollout_link`), as in the batch loop;
    a wireless-aware controller gets that phase in its timing (``rollout_controller``).

    Raises:
        ConfigError: ``scenario`` still asks for calibration (resolve it first).
    """
    if scenario.calibrate:
        raise ConfigError(
            "controller.calibrate", "resolve the scenario (calibrated_scenario) first"
        )
    run = scenario.run.to_dict()
    world = scenario.world.to_dict()
    monitor = scenario.monitor.to_dict()
    changes = {"changes": scenario.link_schedule.to_list()}
    return {
        "link_emulator": {
            "run": run,
            "link": scenario.rollout_link(rollout).to_dict(),
            "link_changes": changes,
        },
        "controller": {
            "controller": rollout_controller(scenario, rollout).to_dict(),
            "world": world,
            "monitor": monitor,
        },
        "plant": {"run": run, "plant": scenario.plant.to_dict(), "world": world},
    }


def write_node_files(scenario: Scenario, directory: Path, rollout: int = 0) -> dict[str, Path]:
    """Write :func:`node_sections` as ``<directory>/<node>.yaml``; node name -> path."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, sections in node_sections(scenario, rollout).items():
        path = directory / f"{name}.yaml"
        path.write_text(yaml.safe_dump(sections, sort_keys=False))
        paths[name] = path
    return paths


def send_offset_of(scenario: Scenario, graph: GraphConfig) -> float:
    """Sim mode: how long after its tick a command leaves [s] (models the solve time)."""
    if graph.time_mode == "real":
        return 0.0
    if graph.send_offset is not None:
        return graph.send_offset
    compute = scenario.batch.compute_time
    return 0.0 if isinstance(compute, str) else float(compute)


def _feedback(world: WorldConfig | None) -> tuple[bool, bool]:
    """``(moving discs, their state over the perception link)`` of ``world``."""
    moving = world is not None and bool(world.moving_obstacles)
    return moving, moving and world is not None and world.perception_link


def topics_of(graph: GraphConfig, world: WorldConfig | None = None) -> dict[str, str]:
    """Topic -> type of every topic the graph of ``graph`` (and ``world``) publishes."""
    topics = dict(GRAPH_TOPICS)
    moving, perception_link = _feedback(world)
    if moving:
        topics[MOVING_OBSTACLES_TOPIC] = MOVING_OBSTACLES_TYPE
    if perception_link:
        topics[MOVING_OBSTACLES_RX_TOPIC] = MOVING_OBSTACLES_TYPE
    for topic in command_topics(graph.command):
        topics[topic] = COMMAND_TYPES[graph.command]
    if graph.time_mode == "real":
        topics.pop(CLOCK_TOPIC)
        topics.pop(SEND_INSTANTS_TOPIC)
        topics.pop(TICK_MANIFEST_TOPIC)
    if graph.link_odom:
        topics[ODOM_RX_TOPIC] = "nav_msgs/msg/Odometry"
    return topics


def resolved_topics_of(
    graph: GraphConfig, namespace: str = "/", world: WorldConfig | None = None
) -> dict[str, str]:
    """:func:`topics_of` with each name resolved in ``namespace`` (no remaps; ``/clock``
    as :func:`graph_remaps` moves it): the names a bag of the run holds."""
    moved = dict(graph_remaps(namespace, graph))
    return {
        moved.get(name, resolve_topic(name, namespace)): kind
        for name, kind in topics_of(graph, world).items()
    }


def graph_remaps(namespace: str, graph: GraphConfig) -> list[tuple[str, str]]:
    """Remaps every node of a robot in ``namespace`` gets: its own ``/clock`` in sim time."""
    namespace = normalise_namespace(namespace)
    if namespace == "/" or graph.time_mode != "sim":
        return []
    return [(CLOCK_TOPIC, resolve_topic(CLOCK_TOPIC.lstrip("/"), namespace))]


def required_subscribers(
    graph: GraphConfig, world: WorldConfig | None = None, echo_to_controller: bool = False
) -> list[str]:
    """``topic=node`` pairs the plant waits for before it starts the run.

    On the plant's own topics it also waits until its publisher has matched that
    many subscriptions (``PlantDriver.ready_to_start``). ``world``: its moving discs'
    state topics (and the perception link's). ``echo_to_controller``: the
    controller reads the plant's command echoes (its latency monitor, or its plan
    reports: ``controller.playback: acknowledged``).
    """
    pairs = [
        f"{ODOM_RX_TOPIC if graph.link_odom else ODOM_TOPIC}=controller",
        f"{ODOM_TOPIC}=recorder",
        f"{GROUND_TRUTH_TOPIC}=recorder",
        # every record of the run: the recorder is subscribed before the clock starts
        f"{command_topics(graph.command)[0]}=recorder",
        f"{command_topics(graph.command)[1]}=recorder",
        f"{LATENCY_TOPIC}=recorder",
        f"{STATUS_TOPIC}=recorder",
    ]
    pairs.append(f"{CMD_RECEIVED_TOPIC}=recorder")  # the echoes (a plan's: its first slot)
    if echo_to_controller:
        pairs.append(f"{CMD_RECEIVED_TOPIC}=controller")
    if graph.time_mode == "sim":
        pairs += [f"{CLOCK_TOPIC}={node}" for node in ("controller", "link_emulator", "recorder")]
        pairs += [f"{SEND_INSTANTS_TOPIC}={node}" for node in ("link_emulator", "recorder")]
        pairs += [f"{TICK_MANIFEST_TOPIC}={node}" for node in ("controller", "recorder")]
    if graph.link_odom:
        pairs += [f"{ODOM_TOPIC}=link_emulator", f"{ODOM_RX_TOPIC}=recorder"]
    moving, perception_link = _feedback(world)
    if moving:
        first = "link_emulator" if perception_link else "controller"
        pairs += [f"{MOVING_OBSTACLES_TOPIC}={first}", f"{MOVING_OBSTACLES_TOPIC}=recorder"]
    if perception_link:
        pairs += [f"{MOVING_OBSTACLES_RX_TOPIC}={n}" for n in ("controller", "recorder")]
    return pairs


def node_parameters(
    scenario: Scenario,
    node_files: Mapping[str, Path],
    bag_path: Path,
    graph: GraphConfig,
    duration: float | None = None,
    rollout: int = 0,
    namespace: str = "/",
) -> dict[str, dict[str, Any]]:
    """``node name -> {parameter: value}`` for one run of ``scenario``.

    Args:
        scenario: the resolved scenario (calibration applied).
        node_files: node name -> its configuration file (:func:`write_node_files`).
        bag_path: the bag directory the recorder creates.
        graph: the graph settings (time mode, rates, ...).
        duration: run length [s] (default ``steps * dt``).
        rollout: rollout index (random streams as in the batch loop).
        namespace: the robot's namespace ("/": none); a namespaced recorder records
            only the robot's own topics.
    """
    sim = graph.time_mode == "sim"
    run_length = scenario.duration if duration is None else float(duration)
    if run_length <= 0.0:
        raise ConfigError("duration", f"must be in (0, inf) s, got {run_length:g}")
    common = {"use_sim_time": sim}
    world = scenario.world
    perception_link = _feedback(world)[1]
    links = link_names(graph.link_odom, perception_link)
    monitor = scenario.monitor
    echoes = monitor.enabled and monitor.source == "feedback"  # the controller reads echoes
    advice = monitor.enabled and monitor.apply_advice
    # the link reads the controller's status (its advice) when it has a schedule to renegotiate
    advice_in = advice and scenario.rollout_link_schedule(rollout).enabled
    link: dict[str, Any] = {
        **common,
        "config_file": str(node_files["link_emulator"]),
        "rollout": rollout,
        "links": links,
        # real time: SCHED_FIFO delivery thread where permitted (the node warns otherwise)
        "realtime_priority": 0 if sim else 50,
        # simulated time: every link's packets are stamped at the lockstep's announced send
        # instants (no input overflow to count there: the EventsExecutor, ~10x less per callback)
        **({"lockstep_links": list(links), "executor": "events"} if sim else {}),
        # the controller's TWT advice renegotiates the command link (monitor.apply_advice)
        "follow_twt_advice": advice,
        "advice_tolerance": monitor.advice_tolerance,
        # a hop takes input only once its output and the records reach every subscriber
        # (the controller's gate on its command publisher then covers the link's outputs):
        # the records go to the recorder, the plant's lockstep, the oracle monitor
        "wait_for_record_subscribers": 1 + int(sim) + int(monitor.enabled and not echoes),
        "cmd": {
            "input_topic": command_topics(graph.command)[0],
            "output_topic": command_topics(graph.command)[1],
            "message_type": COMMAND_TYPES[graph.command],
            "reliability": "best_effort",
            "wait_for_subscribers": 2,  # the plant and the recorder
        },
    }
    if graph.link_odom:
        link["odom"] = {
            "input_topic": ODOM_TOPIC,
            "output_topic": ODOM_RX_TOPIC,
            "message_type": "",  # from the graph: any type works
            "reliability": "best_effort",
            # the controller, the recorder and (lockstep) the plant
            "wait_for_subscribers": 2 + int(sim),
        }
    if perception_link:
        link["obstacles"] = {
            "input_topic": MOVING_OBSTACLES_TOPIC,
            "output_topic": MOVING_OBSTACLES_RX_TOPIC,
            "message_type": MOVING_OBSTACLES_TYPE,
            "reliability": "best_effort",
            # the controller, the recorder and (lockstep) the plant
            "wait_for_subscribers": 2 + int(sim),
        }
    controller = {
        **common,
        "config_file": str(node_files["controller"]),
        "command_kind": graph.command,
        "odom_topic": ODOM_RX_TOPIC if graph.link_odom else ODOM_TOPIC,
        "send_offset": send_offset_of(scenario, graph),
        # sim: each tick waits for the odometry of that tick; real: the latest one;
        # odometry over the link: whatever the link delivered last (it is late by design)
        # past it the tick brakes (stale odometry); real time: two odometry periods or
        # one control period, whichever is longer
        "max_odom_age": (
            10.0
            if graph.link_odom
            else (0.0 if sim else max(2.0 / graph.odom_rate, float(scenario.dt)))
        ),
        # sim: the wait of a tick for its odometry (and for the discs' state of that tick)
        "odom_wait_timeout": graph.lockstep_timeout if sim else 0.02,
        # sim, odometry over the link: the batch loop's rule (tick 0 at t0; a tick before
        # any odometry arrived is skipped, reported by a status)
        "skip_without_odometry": sim and graph.link_odom,
        # the lossy link delivers odometry best effort
        "odom_reliability": "best_effort" if graph.link_odom else "reliable",
        # the discs' state: the tick's own (sim; real time: as the odometry), or over the
        # perception link whatever it delivered last
        "obstacles_topic": MOVING_OBSTACLES_RX_TOPIC if perception_link else MOVING_OBSTACLES_TOPIC,
        "max_obstacle_age": (
            10.0
            if perception_link
            else (0.0 if sim else max(2.0 / graph.odom_rate, float(scenario.dt)))
        ),
        "obstacles_reliability": "best_effort" if perception_link else "reliable",
        # sim: a tick solves once the lockstep's manifest of it is in and what it names is
        # held (the feedback delivered by the tick); past half the lockstep's wait it warns
        # and solves with what it holds
        "tick_manifest": sim,
        "manifest_timeout": 0.5 * graph.lockstep_timeout,
        # no tick before the command reaches the link and the recorder, and the status
        # the recorder (and the plant's lockstep in simulated time, the link with advice)
        "wait_for_cmd_subscribers": 2,
        "wait_for_status_subscribers": 1 + int(sim) + int(advice_in),
    }
    plant = {
        **common,
        "config_file": str(node_files["plant"]),
        "command_kind": graph.command,
        "rollout": rollout,
        "odom_rate": graph.odom_rate,
        "publish_clock": sim,
        "odom_through_link": graph.link_odom,
        "obstacles_through_link": perception_link,
        "lockstep_timeout": graph.lockstep_timeout,
        "end_time": run_length,
        "wait_for_subscribers": 1,
        # start only when the controller and the recorder listen (nothing of the run is lost)
        # the controller reads the echoes: its latency monitor, or its plan reports
        "required_subscribers": required_subscribers(
            graph, world, echoes or uses_reports(scenario.controller)
        ),
    }
    recorder = {
        **common,
        "output": str(bag_path),
        "expected_topics": [f"{t}={kind}" for t, kind in topics_of(graph, world).items()],
        # only the run's topics: a peer on the domain cannot fill the disk
        "topics": list(topics_of(graph, world)),
        "exclude": ["/parameter_events"],
        "flush_period": graph.flush_period,
    }
    if normalise_namespace(namespace) != "/":
        recorder["topics"] = list(topics_of(graph, world))  # resolved by the recorder: its own
    return {
        "recorder": recorder,
        "link_emulator": link,
        "controller": controller,
        "plant": plant,
    }


def params_file_text(parameters: Mapping[str, Mapping[str, Any]], namespace: str = "/") -> str:
    """A ROS 2 params file (``node: ros__parameters: ...``) of ``parameters``.

    Keys are the nodes' names, or their fully qualified names in ``namespace``.
    """
    namespace = normalise_namespace(namespace)
    document = {
        (name if namespace == "/" else resolve_topic(name, namespace)): {
            "ros__parameters": dict(values)
        }
        for name, values in parameters.items()
    }
    return yaml.safe_dump(document, default_flow_style=False, sort_keys=False)


@dataclass(frozen=True)
class PreparedRun:
    """The files of one graph run."""

    directory: Path
    scenario: Scenario
    scenario_file: Path
    node_files: dict[str, Path]
    params_file: Path
    bag_path: Path
    graph: GraphConfig
    parameters: dict[str, dict[str, Any]]
    calibration: Calibration | None
    namespace: str = "/"
    remaps: tuple[tuple[str, str], ...] = ()  # (from, to) for every node of the run

    def ros_arguments(self) -> list[str]:
        """What follows ``--ros-args`` for each node: namespace, remaps, the params file."""
        arguments = [] if self.namespace == "/" else ["-r", f"__ns:={self.namespace}"]
        for source, target in self.remaps:
            arguments += ["-r", f"{source}:={target}"]
        return [*arguments, "--params-file", str(self.params_file)]


def prepare_run(
    scenario: Scenario,
    directory: Path,
    time_mode: str | None = None,
    duration: float | None = None,
    rollout: int = 0,
    namespace: str = "/",
    remaps: Sequence[tuple[str, str]] = (),
) -> PreparedRun:
    """Resolve ``scenario`` and write its files into ``directory`` (see the module docstring).

    Args:
        time_mode: ``sim`` or ``real`` (overrides the scenario's ``graph.time_mode``).
        duration: run length [s] (default ``steps * dt``).
        namespace: the robot's namespace ("/": none).
        remaps: further ``(from, to)`` topic remaps for every node (after
            :func:`graph_remaps`).
    """
    namespace = normalise_namespace(namespace)
    graph = scenario.graph_config
    if time_mode is not None:
        graph = graph.replace(time_mode=time_mode)
    if scenario.controller.packetized and graph.command != "plan":
        if graph.command != "twist":
            raise ConfigError(
                "graph.command",
                f"a packetized controller sends plans: must be 'plan', got {graph.command!r}",
            )
        graph = graph.replace(command="plan")
    elif not scenario.controller.packetized and graph.command == "plan":
        raise ConfigError(
            "graph.command", "'plan' needs a packetized controller (controller.packetized: true)"
        )
    resolved, calibration = calibrated_scenario(scenario)
    resolved = resolved.replace(graph=graph)
    directory.mkdir(parents=True, exist_ok=True)
    scenario_file = directory / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(resolved.to_dict(), sort_keys=False))
    node_files = write_node_files(resolved, directory / "nodes", rollout)
    bag_path = directory / "bag"
    parameters = node_parameters(
        resolved, node_files, bag_path, graph, duration, rollout, namespace
    )
    params_file = directory / "params.yaml"
    params_file.write_text(params_file_text(parameters, namespace))
    return PreparedRun(
        directory=directory,
        scenario=resolved,
        scenario_file=scenario_file,
        node_files=node_files,
        params_file=params_file,
        bag_path=bag_path,
        graph=graph,
        parameters=parameters,
        calibration=calibration,
        namespace=namespace,
        remaps=(*graph_remaps(namespace, graph), *((str(a), str(b)) for a, b in remaps)),
    )
