"""Nodes refuse bad parameters; the plant rejects malformed Twists; graph helpers."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import yaml

from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.processes import ManagedProcess, stop_process

if TYPE_CHECKING:
    from conftest import ProcessPool

pytestmark = pytest.mark.ros


def _run_to_exit(
    processes: ProcessPool, name: str, command: list[str], timeout: float = 60.0
) -> ManagedProcess:
    process = processes.start(name, command)
    deadline = time.monotonic() + timeout
    while process.returncode is None and time.monotonic() < deadline:
        time.sleep(0.05)
    return process


def _start_recorder(processes: ProcessPool, output: Path, *parameters: str) -> ManagedProcess:
    """Start the recorder writing to ``output`` with further ``name:=value`` parameters."""
    arguments = [str(find_executable("wifi_nmpc_bringup", "recorder_node")), "--ros-args"]
    for parameter in (f"output:={output}", *parameters):
        arguments += ["-p", parameter]
    return processes.start("recorder", arguments)


def _wait_for_recording(recorder: ManagedProcess, deadline: float) -> None:
    """Wait until the recorder says it records, or until ``deadline`` (monotonic [s])."""
    while "recording to" not in recorder.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)


@pytest.mark.parametrize(
    ("package", "executable", "arguments", "named"),
    [
        ("unicycle_sim", "plant_node", ["-p", "odom_rate:=-5.0"], "plant.odom_rate"),
        ("unicycle_sim", "plant_node", ["-p", "odom_rate:=fast"], "plant.odom_rate"),
        (
            "wifi6_link_emulator",
            "link_emulator_node",
            ["-p", "cmd.reliability:=sometimes"],
            "link_emulator.cmd.reliability",
        ),
        (
            "wifi6_link_emulator",
            "link_emulator_node",
            ["-p", "cmd.message_type:=no_such_pkg/msg/Thing"],
            "link_emulator.cmd.message_type",
        ),
        ("wifi_mpc_controller", "controller_node", ["-p", "send_offset:=3.0"], "send_offset"),
    ],
)
def test_bad_parameter_refuses_to_start(
    processes: ProcessPool, package: str, executable: str, arguments: list[str], named: str
) -> None:
    command = [str(find_executable(package, executable)), "--ros-args", *arguments]
    process = _run_to_exit(processes, executable, command)
    assert process.returncode == 2, process.log_text()
    text = process.log_text()
    assert "refusing to start" in text and named in text, text
    assert "Traceback" not in text


def test_bad_core_config_in_scenario_names_the_field(
    processes: ProcessPool, tmp_path: Path
) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump({"controller": {"dt": 0.1, "horizon": 0}}))
    command = [
        str(find_executable("wifi_mpc_controller", "controller_node")),
        "--ros-args",
        "-p",
        f"config_file:={config}",
    ]
    process = _run_to_exit(processes, "controller", command)
    assert process.returncode == 2, process.log_text()
    assert "controller.horizon" in process.log_text()


def test_unknown_section_in_config_file_refuses_to_start(
    processes: ProcessPool, tmp_path: Path
) -> None:
    config = tmp_path / "plant.yaml"
    config.write_text(yaml.safe_dump({"run": {"dt": 0.1}, "controller": {}}))
    command = [
        str(find_executable("unicycle_sim", "plant_node")),
        "--ros-args",
        "-p",
        f"config_file:={config}",
    ]
    process = _run_to_exit(processes, "plant", command)
    assert process.returncode == 2, process.log_text()
    assert "plant.config_file.controller" in process.log_text()


def test_plant_rejects_malformed_twists(processes: ProcessPool, ros_domain_id: int) -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    plant = processes.start(
        "plant",
        [
            str(find_executable("unicycle_sim", "plant_node")),
            "--ros-args",
            "-p",
            "wait_for_subscribers:=0",
            "-p",
            "odom_rate:=50.0",
            "-p",
            "cmd_reliability:=reliable",
        ],
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    poses: list[tuple[float, float]] = []
    try:
        node = Node("twist_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        node.create_subscription(
            Odometry,
            "/plant/ground_truth",
            lambda m: poses.append((m.pose.pose.position.x, m.pose.pose.position.y)),
            10,
        )
        publisher = node.create_publisher(Twist, "/cmd_vel", 10)

        def spin_for(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)

        deadline = time.monotonic() + 60.0
        while (not poses or publisher.get_subscription_count() == 0) and (
            time.monotonic() < deadline
        ):
            spin_for(0.1)
        assert poses, plant.log_text()
        start = poses[-1]
        bad = []
        for field, value in (
            ("linear.x", math.nan),
            ("angular.z", math.inf),
            ("linear.y", 0.5),
            ("linear.x", 1e6),
        ):
            message = Twist()
            part, axis = field.split(".")
            setattr(getattr(message, part), axis, value)
            bad.append(message)
        for _ in range(5):
            for message in bad:
                publisher.publish(message)
            spin_for(0.1)
        # every one of the 20 rejected (reliable: none lost), then a pose taken after them
        while plant.log_text().count("rejected cmd_vel") < 20 and time.monotonic() < deadline:
            spin_for(0.05)
        assert plant.log_text().count("rejected cmd_vel") == 20, plant.log_text()
        seen = len(poses)
        while len(poses) < seen + 3 and time.monotonic() < deadline:
            spin_for(0.05)
        assert math.dist(poses[-1], start) < 1e-12, "a rejected Twist moved the robot"
        good = Twist()
        good.linear.x = 0.3
        for _ in range(5):
            publisher.publish(good)
            spin_for(0.1)
        while math.dist(poses[-1], start) <= 0.05 and time.monotonic() < deadline:
            spin_for(0.05)
        assert math.dist(poses[-1], start) > 0.05, "a valid Twist did not move the robot"
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_replay_republishes_at_scaled_speed(
    processes: ProcessPool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from wifi_nmpc_bringup.bags.bagfile import (
        BagWriter,
        default_qos_profile,
        read_messages,
        ros2_typestore,
    )
    from wifi_nmpc_bringup.graph.ros_replay import replay_bag

    store = ros2_typestore()
    twist_type = "geometry_msgs/msg/Twist"
    vector = store.types["geometry_msgs/msg/Vector3"]
    source = tmp_path / "source"
    writer = BagWriter(source)
    writer.add_topic("/cmd_vel", twist_type, [default_qos_profile("reliable", 10)])
    count, spacing = 20, 100_000_000  # 20 messages, 0.1 s apart: 1.9 s of bag time
    for i in range(count):
        message = store.types[twist_type](
            linear=vector(x=float(i), y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)
        )
        writer.write("/cmd_vel", i * spacing, bytes(store.serialize_cdr(message, twist_type)))
    writer.close()
    copy = tmp_path / "copy"
    recorder = _start_recorder(processes, copy, f"expected_topics:=['/cmd_vel={twist_type}']")
    deadline = time.monotonic() + 30.0
    _wait_for_recording(recorder, deadline)
    monkeypatch.setenv("ROS_DOMAIN_ID", processes.env["ROS_DOMAIN_ID"])
    # play once the recorder is matched; the replay waits for its acknowledgements
    result = replay_bag(source, rate=2.0, delay=30.0, subscribers=1)
    assert result.messages == count
    assert 0.9 <= result.wall_time <= 1.5  # 1.9 s of bag time at 2x
    assert stop_process(recorder) == 0
    replayed = list(read_messages(copy, ["/cmd_vel"]))
    assert [m.message.linear.x for m in replayed] == [float(i) for i in range(count)]
    gaps = [(b.timestamp_ns - a.timestamp_ns) / 1e9 for a, b in itertools.pairwise(replayed)]
    assert 0.03 <= sorted(gaps)[len(gaps) // 2] <= 0.07  # 0.1 s spacing at rate 2


def test_killed_recorder_bag_is_recovered(processes: ProcessPool, ros_domain_id: int) -> None:
    """SIGKILL the recorder mid-run: recover_bag gets back all but the last second."""
    import os
    import signal

    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.node import Node

    from wifi_nmpc_bringup.bags.bagfile import read_messages
    from wifi_nmpc_bringup.bags.recovery import run_recovery

    bag = Path(processes.log_dir).parent / "killed_bag"
    twist_type = "geometry_msgs/msg/Twist"
    recorder = _start_recorder(
        processes, bag, f"expected_topics:=['/probe={twist_type}']", "flush_period:=0.5"
    )
    deadline = time.monotonic() + 30.0
    _wait_for_recording(recorder, deadline)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    sent = 0
    try:
        node = Node("probe", context=context)
        # keep every sample (150 are sent) until the recorder acknowledges it: when the
        # recorder's side matches us later than ours matched it, the first ones are repaired
        publisher = node.create_publisher(Twist, "/probe", 1000)
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        start = time.monotonic()
        while time.monotonic() - start < 3.0:
            message = Twist()
            message.linear.x = float(sent)
            publisher.publish(message)
            sent += 1
            time.sleep(0.02)
        # every sample acknowledged before the kill: the recorder has them all (the bag
        # loses only what it had not flushed), and the writer holds none for a dead reader
        # (destroying a writer with samples pending to a SIGKILLed reader crashed Fast DDS
        # 2.14 once in a full run: a segfault in destroy_node)
        publisher.wait_for_all_acked(Duration(seconds=10.0))
        os.killpg(recorder.popen.pid, signal.SIGKILL)
        recorder.popen.wait()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert not (bag / "metadata.yaml").exists()  # killed: no clean close
    result = run_recovery(bag)
    assert result.truncated
    values = [m.message.linear.x for m in read_messages(bag, ["/probe"])]
    # all but (at most) the last second of the 50 Hz stream, in order, none invented
    assert values == [float(i) for i in range(len(values))]
    assert len(values) >= sent - 50


@pytest.mark.slow
def test_controller_runs_on_a_replayed_bag(
    processes: ProcessPool, tmp_path: Path, ros_domain_id: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Record a run, then drive a fresh controller with the bag's odometry, path and clock."""
    from wifi_nmpc_bringup.bags.analysis import read_bag_data
    from wifi_nmpc_bringup.bags.bagfile import read_messages
    from wifi_nmpc_bringup.graph.orchestrate import run_graph
    from wifi_nmpc_bringup.graph.ros_replay import replay_bag
    from wifi_nmpc_common.wire import NS, stamp_to_ns

    run = run_graph("S2", tmp_path, "sim", duration=3.0, domain_id=ros_domain_id, progress=None)
    assert run.success
    copy = tmp_path / "from_replay"
    recorder = _start_recorder(
        processes,
        copy,
        "use_sim_time:=true",
        "expected_topics:=['/controller/status=diagnostic_msgs/msg/DiagnosticArray']",
    )
    controller = processes.start(
        "controller",
        [
            str(find_executable("wifi_mpc_controller", "controller_node")),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            f"config_file:={run.run.node_files['controller']}",
            "-p",
            "wait_for_status_subscribers:=1",  # no tick before the recorder hears it
        ],
    )
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not (
        "ready;" in controller.log_text() and "recording to" in recorder.log_text()
    ):
        time.sleep(0.05)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain_id))
    # play once the controller and the recorder are matched on every replayed topic
    result = replay_bag(
        run.bag_path,
        rate=1.0,
        topics=["/odom", "/reference_path", "/clock"],
        delay=60.0,
        subscribers=2,
    )
    assert result.messages > 100
    assert stop_process(controller) == 0
    assert stop_process(recorder) == 0
    recorded = read_bag_data(run.bag_path)
    clock = {stamp_to_ns(m.message.clock) for m in read_messages(run.bag_path, ["/clock"])}
    replayed = read_bag_data(copy)
    ticks = [round(float(s["tick_time"]) * 1e9) for s in replayed.status]
    odometry = [round(float(s["odom_stamp"]) * 1e9) for s in replayed.status]
    # the controller ticked on the recorded clock (each tick at a recorded /clock
    # instant), each with a recorded odometry not from its future. The replay is paced
    # by the wall clock, not a lockstep: a starved controller may miss a tick (the
    # load decides how many), so the count asks for half of the 30
    assert ticks[0] == 0 and all(t in clock for t in ticks), ticks
    assert set(odometry) <= set(recorded.odom_times)
    assert all(o <= t for o, t in zip(odometry, ticks, strict=True))
    assert len(ticks) >= 15 and max(ticks) <= 3 * NS
