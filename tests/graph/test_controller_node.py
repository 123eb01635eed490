"""The controller node brakes and reports ERROR on stale odometry, and drives on fresh."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from conftest import ProcessPool, RosProbe

pytestmark = pytest.mark.ros

HOUR = 3600 * 1_000_000_000  # [ns]


def test_stale_odometry_brakes_with_error_then_fresh_drives(
    processes: ProcessPool, ros_probe: RosProbe
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry, Path

    from wifi_nmpc_common.ros_types import make_qos, time_msg
    from wifi_nmpc_common.wire import StatusKey, quaternion_of_yaw
    from wifi_nmpc_common.world.world import World, WorldConfig

    controller = processes.node(
        "controller",
        "wifi_mpc_controller",
        "controller_node",
        max_odom_age=0.1,
        odom_wait_timeout=0.02,
    )
    start = World(WorldConfig.from_dict({})).reference.state(0.0)
    statuses: list[tuple[int, str, str]] = []
    commands: list[tuple[float, float]] = []
    node, executor = ros_probe.open("odom_probe")

    def on_status(message: DiagnosticArray) -> None:
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            statuses.append((ord(status.level), status.message, values[StatusKey.FALLBACK]))

    node.create_subscription(DiagnosticArray, "/controller/status", on_status, 100)
    node.create_subscription(
        Twist, "/wifi/cmd_vel_tx", lambda m: commands.append((m.linear.x, m.angular.z)), 100
    )
    latched = make_qos("reliable", 1, "transient_local")
    path_pub = node.create_publisher(Path, "/reference_path", latched)
    odom_pub = node.create_publisher(Odometry, "/odom", 10)
    now_ns = node.get_clock().now().nanoseconds
    path = Path()
    path.header.stamp = time_msg(now_ns)
    path_pub.publish(path)

    def odometry(stamp_ns: int) -> Odometry:
        message = Odometry()
        message.header.stamp = time_msg(stamp_ns)
        message.pose.pose.position.x = float(start[0])
        message.pose.pose.position.y = float(start[1])
        _, _, qz, qw = quaternion_of_yaw(float(start[2]))
        message.pose.pose.orientation.z, message.pose.pose.orientation.w = qz, qw
        return message

    def drive(seconds: float, age_ns: int) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            odom_pub.publish(odometry(node.get_clock().now().nanoseconds - age_ns))
            for _ in range(5):  # odometry at about 100 Hz
                executor.spin_once(timeout_sec=0.002)

    deadline = time.monotonic() + 60.0
    while len(statuses) < 5 and time.monotonic() < deadline:
        drive(0.2, HOUR)  # odometry an hour old
    stale = list(statuses)
    assert len(stale) >= 5, controller.log_text()
    assert all(level == ord(DiagnosticStatus.ERROR) for level, _, _ in stale), stale
    assert all(text.startswith("stale_odometry: ") for _, text, _ in stale), stale
    ages = [float(text.split()[1]) for _, text, _ in stale]
    assert all(abs(age - 3600.0) < 1.0 for age in ages), ages
    assert all(fallback == "brake" for _, _, fallback in stale)
    assert commands and all(c == (0.0, 0.0) for c in commands), commands
    statuses.clear()
    commands.clear()
    drive(1.5, 0)  # fresh odometry: it solves and drives
    assert statuses, controller.log_text()
    assert all(level != ord(DiagnosticStatus.ERROR) for level, _, _ in statuses[2:]), statuses
    assert any(abs(v) > 0.05 for v, _ in commands), commands
    assert controller.returncode is None, controller.log_text()
