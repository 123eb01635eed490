"""``ros2 param set`` on a running node: read-once parameters refuse, dynamic ones apply.

What ``ros2 param set /controller odom_topic /foo`` does, through the node's
``set_parameters`` / ``describe_parameters`` services.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from conftest import ProcessPool, RosProbe

pytestmark = pytest.mark.ros


class _ParameterClient:
    """The set/get/describe services of one node, called synchronously."""

    def __init__(self, node: Any, executor: Any, target: str) -> None:
        from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters

        self.node, self.executor = node, executor
        self.set = node.create_client(SetParameters, f"{target}/set_parameters")
        self.get = node.create_client(GetParameters, f"{target}/get_parameters")
        self.describe = node.create_client(DescribeParameters, f"{target}/describe_parameters")

    def call(self, client: Any, request: Any) -> Any:
        deadline = time.monotonic() + 30.0
        while not client.service_is_ready() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=30.0)
        assert future.done(), "no answer from the parameter service"
        return future.result()

    def set_value(self, name: str, value: Any) -> Any:
        from rclpy.parameter import Parameter

        request = self.set.srv_type.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        return self.call(self.set, request).results[0]

    def value(self, name: str) -> Any:
        from rclpy.parameter import parameter_value_to_python

        request = self.get.srv_type.Request(names=[name])
        return parameter_value_to_python(self.call(self.get, request).values[0])

    def read_only(self, name: str) -> bool:
        request = self.describe.srv_type.Request(names=[name])
        return bool(self.call(self.describe, request).descriptors[0].read_only)


def test_controller_refuses_read_once_parameters_and_applies_dynamic_ones(
    processes: ProcessPool, ros_probe: RosProbe
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from nav_msgs.msg import Odometry, Path

    from wifi_nmpc_common.ros_types import make_qos, time_msg

    controller = processes.node(
        "controller",
        "wifi_mpc_controller",
        "controller_node",
        max_odom_age=0.05,
        odom_wait_timeout=0.0,
    )
    levels: list[int] = []
    node, executor = ros_probe.open("param_probe")
    params = _ParameterClient(node, executor, "/controller")
    # read once: refused, value unchanged
    for name, value in (("odom_topic", "/foo"), ("cmd_reliability", "garbage")):
        assert params.read_only(name), name
        before = params.value(name)
        result = params.set_value(name, value)
        assert not result.successful and "read-only" in result.reason, (name, result)
        assert params.value(name) == before
    # dynamic: validated (range) and applied
    assert not params.read_only("max_odom_age")
    refused = params.set_value("max_odom_age", -1.0)
    assert not refused.successful and "max_odom_age" in refused.reason, refused
    assert params.value("max_odom_age") == 0.05

    def on_status(message: DiagnosticArray) -> None:
        levels.extend(ord(status.level) for status in message.status)

    node.create_subscription(DiagnosticArray, "/controller/status", on_status, 100)
    path_pub = node.create_publisher(
        Path, "/reference_path", make_qos("reliable", 1, "transient_local")
    )
    odom_pub = node.create_publisher(Odometry, "/odom", 10)
    path = Path()
    path.header.stamp = time_msg(node.get_clock().now().nanoseconds)
    path_pub.publish(path)

    def feed(seconds: float) -> None:  # odometry 0.3 s old at about 50 Hz
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            odometry = Odometry()
            odometry.pose.pose.position.x = 1.5  # the reference's start; (0, 0) is in an
            odometry.pose.pose.orientation.w = 1.0  # obstacle: status ERROR in_obstacle
            odometry.header.stamp = time_msg(node.get_clock().now().nanoseconds - 300_000_000)
            odom_pub.publish(odometry)
            executor.spin_once(timeout_sec=0.02)

    deadline = time.monotonic() + 60.0
    while len(levels) < 3 and time.monotonic() < deadline:
        feed(0.2)
    assert levels and all(level == ord(DiagnosticStatus.ERROR) for level in levels), levels
    accepted = params.set_value("max_odom_age", 0.5)
    assert accepted.successful, accepted
    assert params.value("max_odom_age") == 0.5
    levels.clear()
    feed(1.0)
    # the same 0.3 s old odometry is fresh enough now: the controller solves
    assert levels and ord(DiagnosticStatus.ERROR) not in levels[1:], levels
    assert controller.returncode is None, controller.log_text()


def test_plant_speed_limits_are_settable_and_validated(
    processes: ProcessPool, ros_probe: RosProbe
) -> None:
    plant = processes.node("plant", "unicycle_sim", "plant_node")
    node, executor = ros_probe.open("param_probe")
    params = _ParameterClient(node, executor, "/plant")
    assert not params.set_value("odom_rate", 10.0).successful  # read once
    assert not params.set_value("max_linear_speed", 500.0).successful  # out of range
    assert params.set_value("max_linear_speed", 0.5).successful
    assert params.value("max_linear_speed") == 0.5
    assert plant.returncode is None, plant.log_text()
