"""The controller's messages and core values (ROS layer, imports message types).

The controller node publishes what these return (the values come from the ROS-free
:mod:`wifi_mpc_controller.control_loop`) and reads the moving discs' state with
:func:`obstacle_state` (layout: :mod:`wifi_nmpc_common.wire`).
"""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from wifi_mpc_controller.loop_actions import Level, SendCommand
from wifi_nmpc_common.monitor_wire import MONITOR_STATUS_NAME
from wifi_nmpc_common.ros_types import time_msg
from wifi_nmpc_common.wire import (
    PLAN_JOINT,
    STATUS_HARDWARE_ID,
    STATUS_NAME,
    ControllerStatus,
    ns_to_sec_nanosec,
    read_obstacles,
    seconds_to_ns,
    stamp_to_ns,
)


def obstacle_state(
    message: MultiDOFJointTrajectory,
) -> tuple[int, list[tuple[float, float]], list[tuple[float, float]]]:
    """``(stamp [ns], centres [m], velocities [m/s])`` of an ``obstacles/state`` message.

    Raises:
        ValueError: not one point in the layout of ``wire.read_obstacles``.
    """
    if len(message.points) != 1:
        raise ValueError(f"expected one trajectory point, got {len(message.points)}")
    point = message.points[0]
    centres = [(t.translation.x, t.translation.y) for t in point.transforms]
    velocities = [(v.linear.x, v.linear.y) for v in point.velocities]
    rows = read_obstacles(list(message.joint_names), centres, velocities)
    return stamp_to_ns(message.header.stamp), *rows


MESSAGE_TYPES = {"twist": Twist, "twist_stamped": TwistStamped, "plan": MultiDOFJointTrajectory}


def command_message(kind: str, command: SendCommand, dt: float) -> object:
    """``command`` as the message of ``kind`` (wire.COMMAND_KINDS), stamped at its tick."""
    twist = Twist()
    twist.linear.x, twist.angular.z = command.v, command.omega
    if kind == "twist":
        return twist
    if kind == "twist_stamped":
        return TwistStamped(header=Header(stamp=time_msg(command.tick_ns)), twist=twist)
    message = MultiDOFJointTrajectory(joint_names=[PLAN_JOINT])
    message.header.stamp = time_msg(command.tick_ns)
    for j, (v, omega) in enumerate(command.plan):
        slot = Twist()
        slot.linear.x, slot.angular.z = v, omega
        sec, nanosec = ns_to_sec_nanosec(seconds_to_ns((command.lead + j) * dt))
        start = Duration(sec=sec, nanosec=nanosec)
        message.points.append(
            MultiDOFJointTrajectoryPoint(velocities=[slot], time_from_start=start)
        )
    return message


LEVELS = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
}


def status_message(
    status: ControllerStatus,
    level: Level,
    text: str,
    monitor: Mapping[str, str] | None = None,
) -> DiagnosticArray:
    """One ``controller/status`` array: the status ``controller`` of tick ``status.tick_ns``.

    With ``monitor`` (the latency monitor's wire strings) a second status
    ``latency_monitor`` (keys :class:`wifi_nmpc_common.monitor_wire.MonitorKey`).
    """
    entry = DiagnosticStatus(name=STATUS_NAME, hardware_id=STATUS_HARDWARE_ID, message=text)
    entry.level = LEVELS[level]
    entry.values = [KeyValue(key=k, value=v) for k, v in status.to_values().items()]
    message = DiagnosticArray()
    message.header.stamp = time_msg(status.tick_ns)
    message.status = [entry]
    if monitor is not None:
        watch = DiagnosticStatus(name=MONITOR_STATUS_NAME, message="")
        watch.values = [KeyValue(key=k, value=v) for k, v in monitor.items()]
        message.status.append(watch)
    return message
