"""ROS 2 node ``controller``: NMPC / delay-compensated NMPC / Tube-MPC at period h.

Ticks at h on the node's clock (a timer; with ``use_sim_time`` each ``/clock``, and with
``tick_manifest`` the lockstep's manifest of the tick: :mod:`.ros_sim_inputs`) drive
:class:`~wifi_mpc_controller.control_loop.ControlLoop` (the tick rules), which solves for each
tick's odometry (the moving discs' state on ``obstacles_topic``; with ``playback:
acknowledged`` the plan echoes on ``plant/cmd_received``, :mod:`.plan_reports`) against the
reference, whose time origin t0 is the stamp of the latched ``reference_path``.

Out: the command (``command_kind``, :data:`wifi_nmpc_common.wire.COMMAND_KINDS`: Twist /
TwistStamped on ``wifi/cmd_vel_tx`` or the plan on ``wifi/plan_tx``), sent ``send_offset`` [s]
after the tick on the node clock (0: at once), and one ``controller/status``
(diagnostic_msgs/DiagnosticArray) per tick: header stamp = tick time, one status ``controller``
(level and message: :func:`.control_loop.tick_level`; keys
:class:`wifi_nmpc_common.wire.StatusKey`); with section ``monitor`` enabled a second status
``latency_monitor`` (:class:`~wifi_nmpc_common.monitor_wire.MonitorKey`) from
:class:`~wifi_mpc_controller.online.OnlineMonitor`.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from wifi_mpc_controller import loop_actions as acts
from wifi_mpc_controller import ros_messages as msgs
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.control_loop import ControlLoop
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.loop_settings import ControllerNodeConfig
from wifi_mpc_controller.online import node_monitor
from wifi_mpc_controller.plan_reports import plan_reports
from wifi_mpc_controller.ros_sim_inputs import SimTimeInputs
from wifi_mpc_controller.sim_ticks import SimTicks
from wifi_mpc_controller.tick_gate import TickGate
from wifi_nmpc_common.ros_node import run_node, take_pending
from wifi_nmpc_common.ros_params import declare_config_file, declare_section, use_sim_time
from wifi_nmpc_common.ros_types import make_qos, qos_profile
from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import (
    CMD_RECEIVED_TOPIC,
    LATCHED_QOS,
    LATENCY_QOS,
    LATENCY_TOPIC,
    MOVING_OBSTACLES_QOS,
    NS,
    REFERENCE_PATH_TOPIC,
    STATUS_QOS,
    STATUS_TOPIC,
    command_topics,
    stamp_to_ns,
    yaw_of,
)
from wifi_nmpc_common.world.moving import observe
from wifi_nmpc_common.world.world import World, WorldConfig


class ControllerNode(Node):
    """Runs the MPC at period h and sends its command over the (emulated) link."""

    def __init__(self) -> None:
        super().__init__("controller")
        sections = declare_config_file(self, ("controller", "world", "monitor"))
        # max_odom_age, odom_wait_timeout: settable while running (ros2 param set)
        settings = declare_section(self, ControllerNodeConfig, on_change=self._on_settings)
        self.config = ControllerConfig.from_dict(sections["controller"], "controller")
        world = World(WorldConfig.from_dict(sections["world"], "world"))
        moving = observe(world.moving_obstacles, 0.0) if world.moving_obstacles else None
        radii = [] if moving is None else moving.radii.tolist()
        obstacles, radius = world.obstacle_tuples(), world.robot_radius
        self.controller = make_controller(self.config, obstacles, radius, moving_radii=radii)
        # the latency monitor (section monitor): the robot's echoes, or the link's records
        self.online = node_monitor(sections["monitor"], self.controller)
        sub, monitor = self.create_subscription, self.online.config
        if monitor.enabled and monitor.source != "feedback":
            record, qos = self.online.record, qos_profile(LATENCY_QOS)
            sub(Float64MultiArray, LATENCY_TOPIC, lambda m: record(list(m.data)), qos)
        # the robot's echoes also report the plans it received (playback 'acknowledged')
        reports = plan_reports(self.config, self.controller.acknowledge)
        echoes = reports is not None or (monitor.enabled and monitor.source == "feedback")
        sim = use_sim_time(self)  # with tick_manifest each tick waits for its manifest
        gate = TickGate(echoes) if sim and settings.tick_manifest else None
        self.loop = ControlLoop(
            self.controller,
            world.reference,
            float(self.config.dt),
            int(self.config.reference_rows) - 1,  # N (+ the wireless plan's lead)
            settings,
            clock=lambda: self._ticks.now(self.get_clock().now().nanoseconds),
            wall=time.monotonic,
            clearance=world.clearance_at,  # status ERROR while the robot is in an obstacle
            moving=moving,
            reports=reports,
            gate=gate,
        )
        self._kind = settings.command_kind
        cmd_type, cmd_qos = msgs.MESSAGE_TYPES[self._kind], make_qos(settings.cmd_reliability, 10)
        self._cmd_pub = self.create_publisher(cmd_type, command_topics(self._kind)[0], cmd_qos)
        status_qos, odom_qos = qos_profile(STATUS_QOS), make_qos(settings.odom_reliability, 10)
        self._status_pub = self.create_publisher(DiagnosticArray, STATUS_TOPIC, status_qos)
        self._subs = [sub(TwistStamped, CMD_RECEIVED_TOPIC, self._on_echo, 100)] if echoes else []
        self._subs.append(sub(Odometry, settings.odom_topic, self._on_odom, odom_qos))
        if moving is not None:  # the moving discs' state (plant, or the perception link)
            qos = make_qos(settings.obstacles_reliability, MOVING_OBSTACLES_QOS.depth)
            on = self._on_obstacles
            self._subs.append(sub(MultiDOFJointTrajectory, settings.obstacles_topic, on, qos))
        sub(Path, REFERENCE_PATH_TOPIC, self._on_path, qos_profile(LATCHED_QOS))
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.005, lambda: self._do(self.loop.on_wait_check()), clock=steady)
        self._ticks = SimTicks(round(self.config.dt * NS))
        if sim:  # ticks and due commands from /clock (sim_ticks), else timers
            self.executor_kind = "events"
            manifest = None if gate is None else self._on_manifest  # once the feeds matched
            inputs = (self._ticks, self._on_timer, self._on_send_timer, manifest, self._subs)
            SimTimeInputs(self, *inputs)
        else:
            self.create_timer(self.config.dt, self._on_timer)
            if settings.send_offset > 0.0:
                self.create_timer(0.001, self._on_send_timer, clock=steady)
        self._do(acts.ready_logs(self.config, self.controller.margins.to_dict()))

    def _matched(self) -> bool:
        """Our publishers reach the link, the recorder (and the clock owner)."""
        cmd, status, wait = self._cmd_pub, self._status_pub, self.loop.settings
        return bool(
            cmd.get_subscription_count() >= wait.wait_for_cmd_subscribers
            and status.get_subscription_count() >= wait.wait_for_status_subscribers
        )

    def _on_path(self, message: Path) -> None:
        self._do(self.loop.on_path(stamp_to_ns(message.header.stamp), self._matched()))

    def _on_settings(self, settings: ControllerNodeConfig) -> None:
        self.loop.settings = settings

    def _on_odom(self, message: Odometry) -> None:
        pose = message.pose.pose
        state = np.array([pose.position.x, pose.position.y, yaw_of(pose.orientation)])
        self._do(self.loop.on_odometry(stamp_to_ns(message.header.stamp), state, self._matched()))

    def _on_obstacles(self, message: MultiDOFJointTrajectory) -> None:
        try:
            stamp, centres, velocities = msgs.obstacle_state(message)
        except ValueError as error:
            self.get_logger().warning(f"obstacle state ignored: {error}")
            return
        self._do(self.loop.on_obstacles(stamp, np.array(centres), np.array(velocities)))

    def _on_timer(self) -> None:
        # first all delivered messages (the executor may run us first): the tick sees them
        for subscription in self._subs:
            for message in take_pending(subscription):
                subscription.callback(message)
        self._do(self.loop.on_timer(self._matched()))

    def _on_echo(self, m: TwistStamped) -> None:  # drained before the odometry at a tick
        v, omega, arrival_ns = m.twist.linear.x, m.twist.angular.z, stamp_to_ns(m.header.stamp)
        self.online.echoed(v, omega, arrival_ns / NS)
        self._do(self.loop.on_echo(v, omega, arrival_ns))

    def _on_manifest(self, manifest: TickManifest) -> None:
        self._do(self.loop.on_manifest(manifest))

    def _on_send_timer(self, now_ns: int | None = None) -> None:  # sim time: the newest /clock
        now_ns = self.get_clock().now().nanoseconds if now_ns is None else now_ns
        self._do(self.loop.on_clock(now_ns, self._matched()))

    def _do(self, actions: list[acts.Action]) -> None:
        for action in actions:
            match action:
                case acts.SendCommand(v=v, omega=omega):
                    self._cmd_pub.publish(msgs.command_message(self._kind, action, self.config.dt))
                    now = self._ticks.now(self.get_clock().now().nanoseconds) / NS
                    self.online.sent(self.loop.ticks, now, (v, omega))
                case acts.PublishStatus(status=status, level=level, message=text):
                    values = self.online.tick_status(status.tick_ns / NS)
                    self._status_pub.publish(msgs.status_message(status, level, text, values))
                case acts.Log(text=text, warning=True):  # rclpy: one severity per call site
                    self.get_logger().warning(text)
                case acts.Log(text=text):
                    self.get_logger().info(text)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi_mpc_controller controller_node``."""
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
