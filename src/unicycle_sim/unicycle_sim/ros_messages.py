"""The plant's outgoing messages built from core values (ROS layer, imports message types).

The plant node publishes what these return; the values come from the ROS-free
cores (:mod:`unicycle_sim.plant_driver`, :mod:`wifi_nmpc_common.world`).
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.publisher import Publisher
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from unicycle_sim.plant import FloatArray
from unicycle_sim.plant_driver import PlantDriver, reference_poses
from unicycle_sim.plant_settings import PlantNodeConfig
from wifi_nmpc_common import wire
from wifi_nmpc_common.ros_types import time_msg
from wifi_nmpc_common.world.moving import ObstacleObservation
from wifi_nmpc_common.world.world import World


def odometry_message(
    state: FloatArray, applied: FloatArray, ns: int, frame_id: str, child_frame_id: str
) -> Odometry:
    """Pose ``state`` [px [m], py [m], theta [rad]] and twist ``applied`` [v [m/s],
    omega [rad/s]] at time ``ns`` [ns]."""
    message = Odometry()
    message.header.stamp = time_msg(ns)
    message.header.frame_id = frame_id
    message.child_frame_id = child_frame_id
    pose = message.pose.pose
    pose.position.x, pose.position.y = float(state[0]), float(state[1])
    q = pose.orientation
    q.x, q.y, q.z, q.w = wire.quaternion_of_yaw(float(state[2]))
    message.twist.twist.linear.x = float(applied[0])
    message.twist.twist.angular.z = float(applied[1])
    return message


def measured_odometry(
    driver: PlantDriver, measured: FloatArray, ns: int, settings: PlantNodeConfig
) -> Odometry:
    """``odom`` at ``ns`` [ns]: the measured pose ``measured`` (from
    ``driver.odometry_at(ns)``) with the input in effect as its twist."""
    frames = (settings.frame_id, settings.child_frame_id)
    return odometry_message(measured, driver.plant.applied_input, ns, *frames)


def publish_ground_truth(
    publisher: Publisher, driver: PlantDriver, ns: int, settings: PlantNodeConfig
) -> None:
    """Publish ``plant/ground_truth`` up to node time ``ns`` [ns] (after
    ``driver.odometry_at(ns)``): an Odometry (pose: the true state, twist: the input in
    effect) where each piece of the plant's path integrated since the last call began
    (:meth:`~unicycle_sim.plant.UnicyclePlant.take_truth`: an arrival, a plan slot, a
    timeout; stamped t0 + its plant time), then at ``ns``. Consecutive messages are the
    plant's exact segments, its process-noise jumps included
    (``wifi_nmpc_bringup.bags.truth``)."""
    plant, frames = driver.plant, (settings.frame_id, settings.child_frame_id)
    for t, state, applied in plant.take_truth():
        stamp = driver.t0_ns + wire.seconds_to_ns(t)
        publisher.publish(odometry_message(state, applied, stamp, *frames))
    publisher.publish(odometry_message(plant.state, plant.applied_input, ns, *frames))


def command_echo(ns: int, v: float, omega: float) -> TwistStamped:
    """The robot's echo of a received command: ``v`` [m/s], ``omega`` [rad/s], stamped ``ns``."""
    echo = TwistStamped()
    echo.header.stamp = time_msg(ns)
    echo.twist.linear.x, echo.twist.angular.z = v, omega
    return echo


def obstacles_state(ns: int, frame_id: str, seen: ObstacleObservation) -> MultiDOFJointTrajectory:
    """The moving discs' state ``seen`` (centres [m], velocities [m/s]) true at ``ns`` [ns], in
    the layout of ``wire.MOVING_OBSTACLES_TOPIC`` (see ``wire.read_obstacles``)."""
    message = MultiDOFJointTrajectory(joint_names=wire.obstacle_names(len(seen.centres)))
    message.header.stamp, message.header.frame_id = time_msg(ns), frame_id
    point = MultiDOFJointTrajectoryPoint()
    for (x, y), (vx, vy) in zip(seen.centres.tolist(), seen.velocities.tolist(), strict=True):
        transform = Transform()
        transform.translation.x, transform.translation.y = float(x), float(y)
        transform.rotation.w = 1.0
        point.transforms.append(transform)
        twist = Twist()
        twist.linear.x, twist.linear.y = float(vx), float(vy)
        point.velocities.append(twist)
    message.points = [point]
    return message


def obstacle_markers(world: World, frame_id: str, stamp: Time) -> MarkerArray:
    """The static obstacles as cylinders (diameter = 2 radius [m])."""
    markers = MarkerArray()
    for index, obstacle in enumerate(world.obstacles):
        marker = Marker(ns="obstacles", id=index, type=Marker.CYLINDER, action=Marker.ADD)
        marker.header.frame_id, marker.header.stamp = frame_id, stamp
        marker.pose.position.x, marker.pose.position.y = float(obstacle.x), float(obstacle.y)
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = 2.0 * float(obstacle.radius)
        marker.scale.z, marker.color.r, marker.color.a = 0.3, 1.0, 0.8
        markers.markers.append(marker)
    return markers


def reference_path(world: World, dt_ns: int, t0_ns: int, frame_id: str) -> Path:
    """The time-indexed reference from the time origin ``t0_ns`` [ns], one pose per step."""
    path = Path()
    path.header.frame_id, path.header.stamp = frame_id, time_msg(t0_ns)
    for ns, x, y, yaw in reference_poses(world, dt_ns, t0_ns):
        pose = PoseStamped()
        pose.header.frame_id, pose.header.stamp = frame_id, time_msg(ns)
        pose.pose.position.x, pose.pose.position.y = x, y
        q = pose.pose.orientation
        q.x, q.y, q.z, q.w = wire.quaternion_of_yaw(yaw)
        path.poses.append(pose)
    return path
