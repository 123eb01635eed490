"""ROS 2 node ``plant``: the unicycle robot, its world, and (optionally) the clock.

Runs :class:`~unicycle_sim.plant_driver.PlantDriver` (the exact unicycle; commands or plans
applied on arrival, malformed ones rejected; start, real-time and lockstep rules). Publishes
``odom`` and ``plant/ground_truth`` (Odometry, at ``odom_rate``), latched ``obstacles``
(MarkerArray) and ``reference_path`` (Path, stamp = the time origin t0), what reached the robot
on ``plant/cmd_received`` (TwistStamped, stamped on arrival), the discs' state on
``obstacles/state`` at each tick, with ``publish_clock`` ``/clock``, the send instants and the
tick manifests (the lockstep, fed statuses, records and deliveries: :mod:`.ros_lockstep`; a run
with timeouts exits with status 1)."""

from __future__ import annotations

import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from unicycle_sim import actions as act
from unicycle_sim import plant_driver as drv
from unicycle_sim import ros_messages as msgs
from unicycle_sim.lockstep import Lockstep
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from unicycle_sim.plant_driver import PlantDriver
from unicycle_sim.plant_settings import PlantNodeConfig
from unicycle_sim.ros_lockstep import LockstepWiring
from wifi_nmpc_common import wire
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.ros_graph import heard, reached, receiving_subscriptions
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import declare_config_file, declare_section
from wifi_nmpc_common.ros_types import make_qos, qos_profile, time_msg
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.world.world import World, WorldConfig


class PlantNode(Node):
    """The simulated robot: exact unicycle, delayed commands, odometry, world, clock."""

    run_over = False  # the run has ended (run_node stops: one process, the others drain)

    def __init__(self) -> None:
        super().__init__("plant")
        sections = declare_config_file(self, ("run", "plant", "world"))
        s = self.settings = declare_section(self, PlantNodeConfig, on_change=self._on_settings)
        run = RunConfig.from_dict(sections["run"], "run")
        plant_config = PlantConfig.from_dict(sections["plant"], "plant")
        self.world = World(WorldConfig.from_dict(sections["world"], "world"))
        self._dt_ns = wire.seconds_to_ns(run.dt)
        rng = child_rng(run.seed, "rollout", s.rollout, "plant")
        start = plant_config.start_state(self.world.reference.state(0.0))
        plant = UnicyclePlant(plant_config, start, rng, record_segments=True)  # the truth
        moving = self.world.moving_obstacles
        timing = s.lockstep_config(self._dt_ns, bool(moving))
        lockstep = Lockstep(timing) if s.publish_clock else None
        self.driver = PlantDriver(plant, s, lockstep, moving)
        depth = 1000 if s.publish_clock else 10  # lockstep: the recorder may lag the graph
        odom_qos, latched = make_qos(s.odom_reliability, depth), qos_profile(wire.LATCHED_QOS)
        self._odom_pub = self.create_publisher(Odometry, wire.ODOM_TOPIC, odom_qos)
        self._truth_pub = self.create_publisher(Odometry, wire.GROUND_TRUTH_TOPIC, odom_qos)
        self._obstacle_pub = self.create_publisher(MarkerArray, wire.OBSTACLES_TOPIC, latched)
        self._path_pub = self.create_publisher(Path, wire.REFERENCE_PATH_TOPIC, latched)
        self._echo_pub = self.create_publisher(TwistStamped, wire.CMD_RECEIVED_TOPIC, odom_qos)
        if moving:
            qos, topic = qos_profile(wire.MOVING_OBSTACLES_QOS), wire.MOVING_OBSTACLES_TOPIC
            self._moving_pub = self.create_publisher(MultiDOFJointTrajectory, topic, qos)
        kinds = {"twist": Twist, "twist_stamped": TwistStamped, "plan": MultiDOFJointTrajectory}
        on = {  # a TwistStamped's / a plan's header stamp is its sequence number
            "twist": self._on_cmd,
            "twist_stamped": lambda m: self._on_cmd(m.twist, wire.stamp_to_ns(m.header.stamp)),
            "plan": lambda m: self._do(
                self.driver.on_plan_message(m, self._now_ns(), time.monotonic())
            ),
        }
        sub, kind = self.create_subscription, s.command_kind
        sub(kinds[kind], wire.command_topics(kind)[1], on[kind], make_qos(s.cmd_reliability, 10))
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._lockstep: LockstepWiring | None = None
        if lockstep is not None:  # on the EventsExecutor (run_node): ~10x less per callback
            self.executor_kind = "events"
            self._lockstep = LockstepWiring(self, self.driver, s, self._do, self._ready_to_start)
        else:
            self.create_timer(1.0 / s.odom_rate, self._on_realtime_timer)
        self.create_timer(s.marker_period, self._publish_world, clock=steady)
        mode = "lockstep simulated time (owns /clock)" if lockstep else "node clock"
        wait = f"end_time {s.end_time:g} s; waiting for {s.wait_for_subscribers} subscriber(s)"
        self.get_logger().info(f"ready; {mode}; dt {run.dt:g} s; odom {s.odom_rate:g} Hz; {wait}")

    def _on_settings(self, settings: PlantNodeConfig) -> None:  # max_*_speed (ros2 param set)
        self.settings = self.driver.settings = settings

    def _ready_to_start(self) -> bool:
        resolve = self.resolve_topic_name
        return self.driver.ready_to_start(
            lambda topic: reached(self, resolve(topic)),
            lambda topic: heard(self, resolve(topic)),
            lambda topic, node: receiving_subscriptions(self, resolve(topic), node),
        )

    def _now_ns(self) -> int:
        step = self.driver.lockstep
        return self.get_clock().now().nanoseconds if step is None else step.now_ns

    def _publish_world(self) -> None:
        started, t0_ns = self.driver.started, self.driver.t0_ns
        stamp = time_msg(t0_ns if started else self._now_ns())  # markers: any time
        self._obstacle_pub.publish(msgs.obstacle_markers(self.world, self.settings.frame_id, stamp))
        if started:  # the path's stamp is the time origin t0: only once the run started
            frame = self.settings.frame_id
            self._path_pub.publish(msgs.reference_path(self.world, self._dt_ns, t0_ns, frame))

    def _on_cmd(self, message: Twist, stamp_ns: int | None = None) -> None:
        linear, angular = drv.twist_vectors(message)
        now, wall = self._now_ns(), time.monotonic()
        self._do(self.driver.on_command(linear, angular, now, stamp_ns, wall))

    def _on_realtime_timer(self) -> None:
        self._do(self.driver.on_realtime_tick(self._now_ns(), self._ready_to_start))

    def _do(self, actions: list[act.Action]) -> None:
        for action in actions:
            if self._lockstep is not None and self._lockstep.publish(action):
                continue  # the lockstep's own: /clock, a send instant, a tick manifest
            match action:
                case act.PublishOdometry(time_ns=ns):
                    _, measured = self.driver.odometry_at(ns)  # the truth: every input's too
                    msgs.publish_ground_truth(self._truth_pub, self.driver, ns, self.settings)
                    self._odom_pub.publish(
                        msgs.measured_odometry(self.driver, measured, ns, self.settings)
                    )
                case act.PublishObstacles(time_ns=ns):
                    seen, frame = self.driver.obstacle_state(ns), self.settings.frame_id
                    self._moving_pub.publish(msgs.obstacles_state(ns, frame, seen))
                case act.Start(time_ns=ns):
                    self._publish_world()
                    self.get_logger().info(f"started: t0 = {wire.ns_to_seconds(ns):.3f} s")
                case act.LogProgress():
                    self.get_logger().info(self.driver.progress_line())
                case act.Warn(message=text):
                    self.get_logger().warning(text)
                case act.ReportCommand(time_ns=ns, v=v, omega=omega):
                    self._echo_pub.publish(msgs.command_echo(ns, v, omega))
                case act.Finish():
                    self.get_logger().info(self.driver.finish_line())
                    if failure := self.driver.run_failure():
                        self.get_logger().error(failure)
                        self.exit_code = 1
                    self.run_over = True  # run_node stops, drains, flushes (acknowledgements)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run unicycle_sim plant_node``."""
    run_node(PlantNode, args)


if __name__ == "__main__":
    main()
