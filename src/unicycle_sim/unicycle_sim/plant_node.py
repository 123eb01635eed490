"""ROS 2 node ``plant``: the unicycle robot, its world, and (optionally) the clock.

Runs :class:`~unicycle_sim.plant_driver.PlantDriver` (the exact unicycle; ``cmd_vel``
Twists applied on arrival, malformed ones rejected; start, real-time and lockstep
rules: that module). Publishes ``odom`` and ``plant/ground_truth`` (Odometry) at
``odom_rate``, latched ``obstacles`` (MarkerArray) and ``reference_path`` (Path,
stamp = the reference's time origin t0), each command that reached the robot on
``plant/cmd_received`` (TwistStamped, stamped on arrival), and with ``publish_clock``
``/clock``, the lockstep fed the statuses, ``wifi/latency`` records and delivered odometry.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Header
from visualization_msgs.msg import Marker, MarkerArray

from unicycle_sim import actions as act
from unicycle_sim.lockstep import Lockstep
from unicycle_sim.plant import FloatArray, PlantConfig, UnicyclePlant
from unicycle_sim.plant_driver import PlantDriver, PlantNodeConfig, reference_poses
from wifi_nmpc_common import wire
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.ros_graph import receives
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import declare_config_file, declare_section
from wifi_nmpc_common.ros_types import make_qos, qos_profile, time_msg
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.world.world import World, WorldConfig


class PlantNode(Node):
    """The simulated robot: exact unicycle, delayed commands, odometry, world, clock."""

    def __init__(self) -> None:
        super().__init__("plant")
        sections = declare_config_file(self, ("run", "plant", "world"))
        s = self.settings = declare_section(self, PlantNodeConfig, on_change=self._on_settings)
        self._required = [(self.resolve_topic_name(t), n) for t, n in s.required_pairs()]
        run = RunConfig.from_dict(sections["run"], "run")
        plant_config = PlantConfig.from_dict(sections["plant"], "plant")
        self.world = World(WorldConfig.from_dict(sections["world"], "world"))
        self._dt_ns = wire.seconds_to_ns(run.dt)
        rng = child_rng(run.seed, "rollout", s.rollout, "plant")
        start = plant_config.start_state(self.world.reference.state(0.0))
        plant = UnicyclePlant(plant_config, start, rng)
        lockstep = Lockstep(s.lockstep_config(self._dt_ns)) if s.publish_clock else None
        self.driver = PlantDriver(plant, s, lockstep)
        odom_qos, latched = make_qos(s.odom_reliability, 10), qos_profile(wire.LATCHED_QOS)
        self._odom_pub = self.create_publisher(Odometry, wire.ODOM_TOPIC, odom_qos)
        self._truth_pub = self.create_publisher(Odometry, wire.GROUND_TRUTH_TOPIC, odom_qos)
        self._obstacle_pub = self.create_publisher(MarkerArray, wire.OBSTACLES_TOPIC, latched)
        self._path_pub = self.create_publisher(Path, wire.REFERENCE_PATH_TOPIC, latched)
        self._echo_pub = self.create_publisher(TwistStamped, wire.CMD_RECEIVED_TOPIC, odom_qos)
        if lockstep is not None:
            clock_qos = qos_profile(wire.CLOCK_QOS)
            self._clock_pub = self.create_publisher(Clock, wire.CLOCK_TOPIC, clock_qos)
        cmd_qos = make_qos(s.cmd_reliability, 10)
        self._cmd_sub = self.create_subscription(Twist, wire.CMD_VEL_TOPIC, self._on_cmd, cmd_qos)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if lockstep is not None:
            sub = self.create_subscription
            status_qos, record_qos = qos_profile(wire.STATUS_QOS), qos_profile(wire.LATENCY_QOS)
            sub(DiagnosticArray, wire.STATUS_TOPIC, self._on_status, status_qos)
            sub(Float64MultiArray, wire.LATENCY_TOPIC, self._on_record, record_qos)
            if s.odom_through_link:  # best effort matches the link's output whatever its QoS
                qos = make_qos("best_effort", 100)
                sub(Odometry, s.odom_link_topic, self._on_odometry_delivered, qos)
            self.create_timer(0.0005, self._on_lockstep_timer, clock=steady)
        else:
            self.create_timer(1.0 / s.odom_rate, self._on_realtime_timer)
        self.create_timer(s.marker_period, self._publish_world, clock=steady)
        mode = "lockstep simulated time (owns /clock)" if lockstep else "node clock"
        wait = f"end_time {s.end_time:g} s; waiting for {s.wait_for_subscribers} subscriber(s)"
        self.get_logger().info(f"ready; {mode}; dt {run.dt:g} s; odom {s.odom_rate:g} Hz; {wait}")

    def _on_settings(self, settings: PlantNodeConfig) -> None:  # max_*_speed (ros2 param set)
        self.settings = self.driver.settings = settings

    def _ready_to_start(self) -> bool:
        s = self.settings
        if self._odom_pub.get_subscription_count() < s.wait_for_subscribers:  # matched ones
            return False
        if not all(receives(self, topic, node) for topic, node in self._required):
            return False
        through_link = self.driver.lockstep is not None and s.odom_through_link
        if through_link and not self.count_publishers(self.resolve_topic_name(s.odom_link_topic)):
            return False  # the link's odometry output is not up yet
        return s.wait_for_subscribers == 0 or self.count_publishers(self._cmd_sub.topic_name) >= 1

    def _now_ns(self) -> int:
        lockstep = self.driver.lockstep
        return lockstep.now_ns if lockstep is not None else self.get_clock().now().nanoseconds

    def _odometry(self, state: FloatArray, ns: int) -> Odometry:
        message = Odometry()
        message.header.stamp = time_msg(ns)
        message.header.frame_id = self.settings.frame_id
        message.child_frame_id = self.settings.child_frame_id
        pose = message.pose.pose
        pose.position.x, pose.position.y = float(state[0]), float(state[1])
        q = pose.orientation
        q.x, q.y, q.z, q.w = wire.quaternion_of_yaw(float(state[2]))
        v, omega = self.driver.plant.applied_input
        message.twist.twist.linear.x, message.twist.twist.angular.z = float(v), float(omega)
        return message

    def _publish_world(self) -> None:
        started, t0_ns = self.driver.started, self.driver.t0_ns
        stamp = time_msg(t0_ns if started else self._now_ns())  # markers: any time
        markers = MarkerArray()
        for index, obstacle in enumerate(self.world.obstacles):
            marker = Marker(ns="obstacles", id=index, type=Marker.CYLINDER, action=Marker.ADD)
            marker.header.frame_id, marker.header.stamp = self.settings.frame_id, stamp
            marker.pose.position.x, marker.pose.position.y = float(obstacle.x), float(obstacle.y)
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = 2.0 * float(obstacle.radius)
            marker.scale.z, marker.color.r, marker.color.a = 0.3, 1.0, 0.8
            markers.markers.append(marker)
        self._obstacle_pub.publish(markers)
        if not started:
            return  # the path's stamp is the time origin t0: only once the run started
        path = Path()
        path.header.frame_id, path.header.stamp = self.settings.frame_id, stamp
        for ns, x, y, yaw in reference_poses(self.world, self._dt_ns, t0_ns):
            pose = PoseStamped()
            pose.header.frame_id, pose.header.stamp = self.settings.frame_id, time_msg(ns)
            pose.pose.position.x, pose.pose.position.y = x, y
            q = pose.pose.orientation
            q.x, q.y, q.z, q.w = wire.quaternion_of_yaw(yaw)
            path.poses.append(pose)
        self._path_pub.publish(path)

    def _on_cmd(self, message: Twist) -> None:
        linear = (message.linear.x, message.linear.y, message.linear.z)
        angular = (message.angular.x, message.angular.y, message.angular.z)
        self._do(self.driver.on_command(linear, angular, self._now_ns()))

    def _on_realtime_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        self._do(self.driver.on_realtime_tick(now, self._ready_to_start))

    def _on_lockstep_timer(self) -> None:
        self._do(self.driver.on_lockstep_timer(time.monotonic(), self._ready_to_start))

    def _on_status(self, message: DiagnosticArray) -> None:
        assert self.driver.lockstep is not None
        for status in message.status:
            tick = wire.status_tick({kv.key: kv.value for kv in status.values})
            if tick is not None:
                self.driver.lockstep.on_status(*tick)

    def _on_record(self, message: Float64MultiArray) -> None:
        record = wire.PacketRecord.from_data(list(message.data))
        if record is not None:
            self._do(self.driver.on_record(record.link_index, record.seq, record.delivery_ns()))

    def _on_odometry_delivered(self, message: Odometry) -> None:
        assert self.driver.lockstep is not None
        self.driver.lockstep.on_odometry_delivered(wire.stamp_to_ns(message.header.stamp))

    def _do(self, actions: list[act.Action]) -> None:
        for action in actions:
            match action:
                case act.PublishOdometry(time_ns=ns):
                    self._truth_pub.publish(self._odometry(self.driver.plant.state, ns))
                    self._odom_pub.publish(self._odometry(self.driver.plant.measure(), ns))
                case act.PublishClock(time_ns=ns):
                    self._clock_pub.publish(Clock(clock=time_msg(ns)))
                case act.Start(time_ns=ns):
                    self._publish_world()
                    self.get_logger().info(f"started: t0 = {wire.ns_to_seconds(ns):.3f} s")
                case act.LogProgress():
                    self.get_logger().info(self.driver.progress_line())
                case act.Warn(message=text):
                    self.get_logger().warning(text)
                case act.ReportCommand(time_ns=ns, v=v, omega=omega):
                    echo = TwistStamped(header=Header(stamp=time_msg(ns)))
                    echo.twist.linear.x, echo.twist.angular.z = v, omega
                    self._echo_pub.publish(echo)
                case act.Finish():
                    self.get_logger().info(self.driver.finish_line())
                    self.context.try_shutdown()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run unicycle_sim plant_node``."""
    run_node(PlantNode, args)


if __name__ == "__main__":
    main()
