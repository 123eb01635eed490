"""ROS 2 node ``plant``: the unicycle robot, its world, and (optionally) the clock.

Integrates :class:`unicycle_sim.plant.UnicyclePlant` exactly, applies each
``/cmd_vel`` Twist at the time it arrives (``command_kind: twist_stamped``: a
TwistStamped, discarded when older than the one in effect; ``plan``: each
trajectory_msgs/MultiDOFJointTrajectory on ``/plan`` goes to the plant's plan
buffer, :mod:`unicycle_sim.plan_buffer`), brakes on command timeout (the
core's ``plant.command_timeout``), and publishes

- ``/odom`` (nav_msgs/Odometry): the odometry measurement at ``odom_rate``;
- ``/plant/ground_truth`` (nav_msgs/Odometry): the true state at the same instants;
- ``/obstacles`` (visualization_msgs/MarkerArray) and ``/reference_path``
  (nav_msgs/Path, header stamp = the reference's time origin t0), latched;
- ``/clock`` (rosgraph_msgs/Clock) when ``publish_clock`` is true.

A Twist with a non-finite field, a non-planar component (linear.y/z,
angular.x/y) or a speed beyond ``max_linear_speed`` / ``max_angular_speed``
is rejected with a warning and never reaches the plant.

Time: the run starts (t0, plant time 0) once ``wait_for_subscribers`` nodes
subscribe to the odometry and a publisher feeds ``/cmd_vel``. In real time the
plant follows the node's clock. With ``publish_clock`` the node owns simulated
time and runs the **lockstep** of :mod:`unicycle_sim.lockstep`: this node feeds
it the controller's statuses, the link's records on ``/wifi/latency``, the
Twists and (``odom_through_link``) the odometry the link delivers on
``odom_link_topic``, and carries out what it answers (advance the plant,
publish odometry and ``/clock``, finish).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from unicycle_sim.lockstep import (
    Action,
    AdvanceTo,
    Finish,
    Lockstep,
    LockstepConfig,
    LogProgress,
    PublishClock,
    PublishOdometry,
    Start,
    Warn,
)
from unicycle_sim.plan_buffer import PlanError, StampedPlan
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import (
    declare_bool,
    declare_config_file,
    declare_float,
    declare_int,
    declare_string,
    declare_string_list,
)
from wifi_nmpc_common.ros_types import make_qos, qos_profile, time_msg
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.wire import (
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_KINDS,
    GROUND_TRUTH_TOPIC,
    LATCHED_QOS,
    LATENCY_QOS,
    LATENCY_TOPIC,
    NS,
    OBSTACLES_TOPIC,
    ODOM_RX_TOPIC,
    ODOM_TOPIC,
    REFERENCE_PATH_TOPIC,
    RELIABILITY_CHOICES,
    STATUS_QOS,
    STATUS_TOPIC,
    PacketRecord,
    command_topics,
    ns_to_seconds,
    quaternion_of_yaw,
    seconds_to_ns,
    stamp_to_ns,
    status_tick,
)
from wifi_nmpc_common.world.world import World, WorldConfig


def twist_problem(message: Twist, max_linear: float, max_angular: float) -> str:
    """Why a Twist cannot drive a unicycle, or "" if it can."""
    values = (
        message.linear.x,
        message.linear.y,
        message.linear.z,
        message.angular.x,
        message.angular.y,
        message.angular.z,
    )
    if not all(math.isfinite(v) for v in values):
        return f"non-finite component in {values}"
    if any(abs(v) > 1e-9 for v in (message.linear.y, message.linear.z)) or any(
        abs(v) > 1e-9 for v in (message.angular.x, message.angular.y)
    ):
        return "non-planar component (linear.y/z or angular.x/y not 0)"
    if abs(message.linear.x) > max_linear:
        return f"linear.x = {message.linear.x:g} m/s beyond max_linear_speed {max_linear:g}"
    if abs(message.angular.z) > max_angular:
        return f"angular.z = {message.angular.z:g} rad/s beyond max_angular_speed {max_angular:g}"
    return ""


class PlantNode(Node):
    """The simulated robot: exact unicycle, delayed commands, odometry, world, clock."""

    def __init__(self) -> None:
        super().__init__("plant")
        sections = declare_config_file(self, ("run", "plant", "world"))
        rollout = declare_int(self, "rollout", 0, 0, 1_000_000, "rollout index (random stream)")
        self._odom_rate = declare_float(
            self, "odom_rate", 50.0, 0.1, 1000.0, "odometry publish rate [Hz]"
        )
        self._marker_period = declare_float(
            self, "marker_period", 1.0, 0.05, 3600.0, "obstacles/path republish period [s]"
        )
        self._end_time = declare_float(
            self, "end_time", 0.0, 0.0, 1e6, "stop after this plant time [s]; 0: run until stopped"
        )
        self._publish_clock = declare_bool(
            self, "publish_clock", False, "own /clock: simulated time in lockstep"
        )
        self._lockstep_timeout = declare_float(
            self, "lockstep_timeout", 2.0, 0.01, 60.0, "wall time to wait for an event [s]"
        )
        self._odom_through_link = declare_bool(
            self,
            "odom_through_link",
            False,
            "lockstep: the odometry goes through link 1; wait for its record and delivery",
        )
        self._odom_link_topic = declare_string(
            self,
            "odom_link_topic",
            ODOM_RX_TOPIC,
            "lockstep with odom_through_link: link 1's odometry output, watched for deliveries",
        )
        self._wait_for_subscribers = declare_int(
            self, "wait_for_subscribers", 1, 0, 100, "odometry subscribers needed to start"
        )
        required = declare_string_list(
            self,
            "required_subscribers",
            [],
            "'topic=node' entries: the run starts once each node subscribes to that topic",
        )
        self._required: list[tuple[str, str]] = []
        for entry in required:
            topic, sep, node_name = entry.partition("=")
            if not sep or not topic or not node_name:
                raise ConfigError(
                    "plant.required_subscribers", f"entries are 'topic=node', got {entry!r}"
                )
            self._required.append((topic, node_name))
        self._max_linear = declare_float(
            self, "max_linear_speed", 5.0, 0.0, 100.0, "largest accepted |linear.x| [m/s]"
        )
        self._max_angular = declare_float(
            self, "max_angular_speed", 10.0, 0.0, 100.0, "largest accepted |angular.z| [rad/s]"
        )
        cmd_reliability = declare_string(
            self, "cmd_reliability", "best_effort", "QoS of /cmd_vel", RELIABILITY_CHOICES
        )
        kind = declare_string(
            self, "command_kind", "twist", "what arrives from the link", COMMAND_KINDS
        )
        odom_reliability = declare_string(
            self, "odom_reliability", "reliable", "QoS of /odom", RELIABILITY_CHOICES
        )
        self._frame = declare_string(self, "frame_id", "odom", "fixed frame")
        self._child_frame = declare_string(self, "child_frame_id", "base_link", "robot frame")
        run = RunConfig.from_dict(sections["run"], "run")
        plant_config = PlantConfig.from_dict(sections["plant"], "plant")
        world_config = WorldConfig.from_dict(sections["world"], "world")
        dt = run.dt
        self._dt_ns = seconds_to_ns(dt)
        self.world = World(world_config)
        reference = self.world.reference
        self.plant = UnicyclePlant(
            plant_config,
            plant_config.start_state(reference.state(0.0)),
            child_rng(run.seed, "rollout", rollout, "plant"),
        )
        self._reference_period = float(world_config.reference.period)

        odom_qos = make_qos(odom_reliability, 10)
        latched = qos_profile(LATCHED_QOS)
        self._odom_pub = self.create_publisher(Odometry, ODOM_TOPIC, odom_qos)
        self._truth_pub = self.create_publisher(Odometry, GROUND_TRUTH_TOPIC, odom_qos)
        self._obstacle_pub = self.create_publisher(MarkerArray, OBSTACLES_TOPIC, latched)
        self._path_pub = self.create_publisher(Path, REFERENCE_PATH_TOPIC, latched)
        self._clock_pub = (
            self.create_publisher(Clock, CLOCK_TOPIC, qos_profile(CLOCK_QOS))
            if self._publish_clock
            else None
        )
        handlers = {
            "twist": (Twist, self._on_cmd),
            "twist_stamped": (TwistStamped, self._on_cmd_stamped),
            "plan": (MultiDOFJointTrajectory, self._on_plan),
        }
        message_type, handler = handlers[kind]
        self._command_topic = command_topics(kind)[1]
        self.create_subscription(
            message_type, self._command_topic, handler, make_qos(cmd_reliability, 10)
        )
        self._cmd_seq = 0
        self.rejected = 0
        self._started = False
        self._t0_ns = 0
        self._finished = False
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._lockstep: Lockstep | None = None
        if self._publish_clock:
            self._lockstep = Lockstep(
                LockstepConfig(
                    dt_ns=self._dt_ns,
                    odom_period_ns=max(1, round(NS / self._odom_rate)),
                    end_ns=seconds_to_ns(self._end_time) if self._end_time > 0.0 else None,
                    timeout=self._lockstep_timeout,
                    odom_through_link=self._odom_through_link,
                )
            )
            self.create_subscription(
                DiagnosticArray, STATUS_TOPIC, self._on_status, qos_profile(STATUS_QOS)
            )
            self.create_subscription(
                Float64MultiArray, LATENCY_TOPIC, self._on_record, qos_profile(LATENCY_QOS)
            )
            if self._odom_through_link:
                # best effort matches the link's output whatever its reliability
                self.create_subscription(
                    Odometry,
                    self._odom_link_topic,
                    self._on_odometry_delivered,
                    make_qos("best_effort", 100),
                )
            self.create_timer(0.0005, self._on_lockstep_timer, clock=steady)
        else:
            self.create_timer(1.0 / self._odom_rate, self._realtime_tick)
        self._marker_timer = self.create_timer(
            self._marker_period, self._publish_world, clock=steady
        )
        mode = "lockstep simulated time (owns /clock)" if self._publish_clock else "node clock"
        self.get_logger().info(
            f"ready; {mode}; dt {dt:g} s; odom {self._odom_rate:g} Hz; "
            f"end_time {self._end_time:g} s; waiting for {self._wait_for_subscribers} subscriber(s)"
        )

    # -- helpers --------------------------------------------------------------------------
    def _now_ns(self) -> int:
        if self._lockstep is not None:
            return self._lockstep.now_ns
        return self.get_clock().now().nanoseconds

    def _plant_time(self, ns: int) -> float:
        return ns_to_seconds(ns - self._t0_ns)

    def _ready_to_start(self) -> bool:
        if self.count_subscribers(ODOM_TOPIC) < self._wait_for_subscribers:
            return False
        for topic, node_name in self._required:
            names = {info.node_name for info in self.get_subscriptions_info_by_topic(topic)}
            if node_name not in names:
                return False
        if (
            self._lockstep is not None
            and self._odom_through_link
            and self.count_publishers(self._odom_link_topic) < 1
        ):
            return False  # the link's odometry output is not up yet
        return self._wait_for_subscribers == 0 or self.count_publishers(self._command_topic) >= 1

    def _odometry(self, state: Any, ns: int) -> Odometry:
        message = Odometry()
        message.header.stamp = time_msg(ns)
        message.header.frame_id = self._frame
        message.child_frame_id = self._child_frame
        message.pose.pose.position.x = float(state[0])
        message.pose.pose.position.y = float(state[1])
        q = message.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion_of_yaw(float(state[2]))
        v, omega = self.plant.applied_input
        message.twist.twist.linear.x = float(v)
        message.twist.twist.angular.z = float(omega)
        return message

    def _publish_odometry(self, ns: int) -> None:
        self._truth_pub.publish(self._odometry(self.plant.state, ns))
        self._odom_pub.publish(self._odometry(self.plant.measure(), ns))

    def _publish_world(self) -> None:
        stamp = time_msg(self._t0_ns if self._started else self._now_ns())  # markers: any time
        markers = MarkerArray()
        for index, obstacle in enumerate(self.world.obstacles):
            marker = Marker()
            marker.header.frame_id = self._frame
            marker.header.stamp = stamp
            marker.ns = "obstacles"
            marker.id = index
            marker.type = Marker.CYLINDER
            marker.action = Marker.ADD
            marker.pose.position.x = float(obstacle.x)
            marker.pose.position.y = float(obstacle.y)
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = 2.0 * float(obstacle.radius)
            marker.scale.z = 0.3
            marker.color.r, marker.color.a = 1.0, 0.8
            markers.markers.append(marker)
        self._obstacle_pub.publish(markers)
        if not self._started:
            return  # the path's stamp is the time origin t0: only once the run started
        path = Path()
        path.header.frame_id = self._frame
        path.header.stamp = stamp  # the reference's time origin t0
        times = np.arange(0.0, self._reference_period + 1e-9, ns_to_seconds(self._dt_ns))
        for t, state in zip(times, self.world.reference.states(times), strict=True):
            pose = PoseStamped()
            pose.header.frame_id = self._frame
            pose.header.stamp = time_msg(self._t0_ns + seconds_to_ns(float(t)))
            pose.pose.position.x = float(state[0])
            pose.pose.position.y = float(state[1])
            q = pose.pose.orientation
            q.x, q.y, q.z, q.w = quaternion_of_yaw(float(state[2]))
            path.poses.append(pose)
        self._path_pub.publish(path)

    def _start(self, ns: int) -> None:
        self._started = True
        self._t0_ns = ns
        self._publish_world()
        self.get_logger().info(f"started: t0 = {ns_to_seconds(ns):.3f} s")

    def _log_progress(self) -> None:
        x, y, _ = self.plant.state
        self.get_logger().info(
            f"progress: t = {self.plant.time:.1f} s, x = {x:+.2f} m, y = {y:+.2f} m, "
            f"{self._cmd_seq} commands, {len(self.plant.timeouts)} timeouts"
        )

    def _finish(self) -> None:
        if self._finished:
            return
        self._finished = True
        self.get_logger().info(
            f"finished at plant time {self.plant.time:.3f} s: {self._cmd_seq} commands applied "
            f"or discarded, {self.rejected} rejected, {len(self.plant.timeouts)} timeouts"
        )
        self.context.try_shutdown()

    # -- commands -------------------------------------------------------------------------
    def _on_cmd(self, message: Twist, seq: int | None = None) -> None:
        problem = twist_problem(message, self._max_linear, self._max_angular)
        if problem:
            self._reject(problem)
            return
        if not self._started or self._finished:
            return
        t = max(self._plant_time(self._now_ns()), self.plant.time)
        self.plant.advance_to(t)
        order = self._cmd_seq if seq is None else seq
        self.plant.apply_now(order, float(message.linear.x), float(message.angular.z))
        self._cmd_seq += 1
        if self._lockstep is not None:
            self._lockstep.on_command()

    def _reject(self, problem: str) -> None:
        self.rejected += 1
        self.get_logger().warning(f"rejected {self._command_topic}: {problem}")
        if self._lockstep is not None:
            self._lockstep.on_command()

    def _on_cmd_stamped(self, message: TwistStamped) -> None:
        """A TwistStamped: its stamp [ns] orders it (an older one arriving late is stale)."""
        self._on_cmd(message.twist, stamp_to_ns(message.header.stamp))

    def _on_plan(self, message: MultiDOFJointTrajectory) -> None:
        """A plan for the plan buffer: seq = its stamp (the tick) [ns]; slot j starts
        ``time_from_start`` of point j after it."""
        stamp_ns = stamp_to_ns(message.header.stamp)
        try:
            inputs = []
            for point in message.points:
                twist = point.velocities[0] if point.velocities else Twist()
                problem = twist_problem(twist, self._max_linear, self._max_angular)
                if problem:
                    raise PlanError(problem)
                inputs.append((float(twist.linear.x), float(twist.angular.z)))
            offsets = [stamp_to_ns(p.time_from_start) / NS for p in message.points]
            plan = StampedPlan.from_points(stamp_ns, self._plant_time(stamp_ns), offsets, inputs)
        except PlanError as error:
            self._reject(f"plan stamped {stamp_ns / NS:.3f} s: {error}")
            return
        if not self._started or self._finished:
            return
        self.plant.advance_to(max(self._plant_time(self._now_ns()), self.plant.time))
        self.plant.apply_plan_now(plan)
        self._cmd_seq += 1
        if self._lockstep is not None:
            self._lockstep.on_command()

    # -- real time --------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if not self._started:
            if not self._ready_to_start():
                return
            self._start(now)
        t = self._plant_time(now)
        if math.floor(t / 2.0) > math.floor(self.plant.time / 2.0):
            self._log_progress()
        self.plant.advance_to(max(t, self.plant.time))
        self._publish_odometry(now)
        if self._end_time > 0.0 and t >= self._end_time:
            self._finish()

    # -- lockstep simulated time ------------------------------------------------------------
    def _on_status(self, message: DiagnosticArray) -> None:
        assert self._lockstep is not None
        for status in message.status:
            tick = status_tick({kv.key: kv.value for kv in status.values})
            if tick is not None:
                self._lockstep.on_status(*tick)

    def _on_record(self, message: Float64MultiArray) -> None:
        assert self._lockstep is not None
        record = PacketRecord.from_data(list(message.data))
        if record is None:
            return
        self._execute(self._lockstep.on_record(record.link_index, record.seq, record.delivery_ns()))

    def _on_odometry_delivered(self, message: Odometry) -> None:
        assert self._lockstep is not None
        self._lockstep.on_odometry_delivered(stamp_to_ns(message.header.stamp))

    def _on_lockstep_timer(self) -> None:
        assert self._lockstep is not None
        ready = self._lockstep.started or self._ready_to_start()
        self._execute(self._lockstep.step(time.monotonic(), ready))

    def _execute(self, actions: list[Action]) -> None:
        for action in actions:
            match action:
                case AdvanceTo(time_ns=ns):
                    self.plant.advance_to(max(ns_to_seconds(ns), self.plant.time))
                case PublishOdometry(time_ns=ns):
                    self._publish_odometry(ns)
                case PublishClock(time_ns=ns):
                    self._publish_clock_at(ns)
                case Start(time_ns=ns):
                    self._start(ns)
                case LogProgress():
                    self._log_progress()
                case Warn(message=text):
                    self.get_logger().warning(text)
                case Finish():
                    self._finish()

    def _publish_clock_at(self, ns: int) -> None:
        assert self._clock_pub is not None
        message = Clock()
        message.clock = time_msg(ns)
        self._clock_pub.publish(message)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run unicycle_sim plant_node``."""
    run_node(PlantNode, args)


if __name__ == "__main__":
    main()
