"""ROS 2 node ``controller``: NMPC / delay-compensated NMPC / Tube-MPC at period h.

A timer at h on the node's clock (simulated time with ``use_sim_time``) solves
:meth:`wifi_mpc_controller.controller.Controller.solve` for the latest
odometry against the time-indexed reference, whose time origin t0 is the
header stamp of the latched ``/reference_path``. The first solve (tick 0)
happens at the first odometry stamped t0 (otherwise the timer starts the
ticks), and only once the command and status publishers have matched
``wait_for_cmd_subscribers`` / ``wait_for_status_subscribers`` subscriptions. Odometry older than
``max_odom_age`` [s] at a tick is waited for (up to ``odom_wait_timeout``
wall seconds), so in simulated time each tick uses the state of that tick.

Out: the command (``command_kind``: geometry_msgs/Twist or TwistStamped on
``/wifi/cmd_vel_tx``, or the whole plan, trajectory_msgs/MultiDOFJointTrajectory on
``/wifi/plan_tx``, as :data:`wifi_nmpc_common.wire.COMMAND_KINDS` describes), sent
``send_offset`` [s] after the tick on the node clock (0: at once), and one
``/controller/status`` (diagnostic_msgs/DiagnosticArray) per tick: header
stamp = tick time, one status ``controller`` (level OK, WARN on a fallback,
ERROR on brake; message = solver status) whose key/values are ``tick``,
``tick_time``, ``send_time``, ``odom_stamp`` [s], ``solve_time`` [s],
``success``, ``fallback``, ``cost``, ``v`` [m/s], ``omega`` [rad/s],
``margin_obstacle`` [m], ``margin_v`` [m/s], ``margin_omega`` [rad/s].
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import ControlResult, make_controller
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import (
    declare_config_file,
    declare_float,
    declare_int,
    declare_string,
    use_sim_time,
)
from wifi_nmpc_common.ros_types import make_qos, qos_profile, time_msg
from wifi_nmpc_common.wire import (
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_KINDS,
    LATCHED_QOS,
    ODOM_TOPIC,
    PLAN_JOINT,
    REFERENCE_PATH_TOPIC,
    RELIABILITY_CHOICES,
    STATUS_HARDWARE_ID,
    STATUS_NAME,
    STATUS_QOS,
    STATUS_TOPIC,
    ControllerStatus,
    command_topics,
    ns_to_sec_nanosec,
    ns_to_seconds,
    seconds_to_ns,
    stamp_to_ns,
    yaw_of,
)
from wifi_nmpc_common.world.world import World, WorldConfig

ODOM_BUFFER = 16  # odometry messages held (0.3 s at 50 Hz)
_MESSAGE_TYPES = {"twist": Twist, "twist_stamped": TwistStamped, "plan": MultiDOFJointTrajectory}


def command_message(
    kind: str, tick_ns: int, dt: float, result: ControlResult, lead: int = 0
) -> object:
    """The command of ``result`` as ``kind`` (see wire.COMMAND_KINDS), stamped ``tick_ns``;
    a plan's point j starts ``(lead + j) dt`` after the stamp (its first slot is the
    slot of its predicted effect time)."""
    if kind == "plan":
        message = MultiDOFJointTrajectory()
        message.header.stamp = time_msg(tick_ns)
        message.joint_names = [PLAN_JOINT]
        for j, (v, omega) in enumerate(result.predicted_inputs.tolist()):
            point = MultiDOFJointTrajectoryPoint()
            twist = Twist()
            twist.linear.x, twist.angular.z = float(v), float(omega)
            point.velocities = [twist]
            sec, nanosec = ns_to_sec_nanosec(seconds_to_ns((lead + j) * dt))
            point.time_from_start = Duration(sec=sec, nanosec=nanosec)
            message.points.append(point)
        return message
    twist = Twist()
    twist.linear.x, twist.angular.z = float(result.u[0]), float(result.u[1])
    if kind == "twist":
        return twist
    stamped = TwistStamped()
    stamped.header.stamp = time_msg(tick_ns)
    stamped.twist = twist
    return stamped


class ControllerNode(Node):
    """Runs the MPC at period h and sends its command over the (emulated) link."""

    def __init__(self) -> None:
        super().__init__("controller")
        sections = declare_config_file(self, ("controller", "world"))
        self._max_odom_age = declare_float(
            self, "max_odom_age", 0.05, 0.0, 10.0, "odometry older than this is waited for [s]"
        )
        self._odom_wait_timeout = declare_float(
            self, "odom_wait_timeout", 0.05, 0.0, 60.0, "wall time to wait for fresh odometry [s]"
        )
        self._send_offset = declare_float(
            self, "send_offset", 0.0, 0.0, 1.0, "send the command this long after the tick [s]"
        )
        self._wait_cmd_subscribers = declare_int(
            self,
            "wait_for_cmd_subscribers",
            0,
            0,
            100,
            "no tick before the command publisher has matched this many subscriptions",
        )
        self._wait_status_subscribers = declare_int(
            self,
            "wait_for_status_subscribers",
            0,
            0,
            100,
            "no tick before the status publisher has matched this many subscriptions",
        )
        odom_topic = declare_string(self, "odom_topic", ODOM_TOPIC, "odometry in")
        odom_reliability = declare_string(
            self, "odom_reliability", "reliable", "QoS of the odometry in", RELIABILITY_CHOICES
        )
        cmd_reliability = declare_string(
            self, "cmd_reliability", "reliable", "QoS of the command out", RELIABILITY_CHOICES
        )
        self._kind = declare_string(
            self, "command_kind", "twist", "what the controller sends", COMMAND_KINDS
        )
        self.config = ControllerConfig.from_dict(sections["controller"], "controller")
        world = World(WorldConfig.from_dict(sections["world"], "world"))
        self.reference = world.reference
        self.controller = make_controller(
            self.config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
        )
        self._dt = float(self.config.dt)
        self._horizon = int(self.config.reference_rows) - 1  # N (+ the plan's lead)

        self._cmd_pub = self.create_publisher(
            _MESSAGE_TYPES[self._kind],
            command_topics(self._kind)[0],
            make_qos(cmd_reliability, 10),
        )
        self._status_pub = self.create_publisher(
            DiagnosticArray, STATUS_TOPIC, qos_profile(STATUS_QOS)
        )
        self.create_subscription(
            Odometry, odom_topic, self._on_odom, make_qos(odom_reliability, 10)
        )
        self.create_subscription(
            Path, REFERENCE_PATH_TOPIC, self._on_path, qos_profile(LATCHED_QOS)
        )
        self._t0_ns: int | None = None
        # recent odometry, oldest first: a tick uses the newest one stamped at or before it
        self._odoms: deque[tuple[int, np.ndarray]] = deque(maxlen=ODOM_BUFFER)
        self._pending_tick: int | None = None
        self._pending_since = 0.0
        self._ticks = 0
        self._u_prev = np.zeros(2)
        # commands waiting for their send time (send_offset > 0): sent from the /clock
        # callback in simulated time (exact), from a 1 ms timer on the wall clock otherwise
        self._outbox: list[tuple[int, object]] = []
        self.create_timer(self._dt, self._on_timer)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.005, self._check_wait, clock=steady)
        if use_sim_time(self):
            self.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, qos_profile(CLOCK_QOS))
        elif self._send_offset > 0.0:
            self.create_timer(
                0.001, lambda: self._send_due(self.get_clock().now().nanoseconds), clock=steady
            )
        self.get_logger().info(
            f"ready; {self.config.variant} / {self.config.backend}, N = {self.config.horizon}, "
            f"h = {self._dt:g} s, margins {self.controller.margins.to_dict()}"
        )

    # -- inputs ---------------------------------------------------------------------------
    def _on_path(self, message: Path) -> None:
        t0 = stamp_to_ns(message.header.stamp)
        if self._t0_ns != t0:
            self._t0_ns = t0
            self.get_logger().info(f"reference time origin t0 = {ns_to_seconds(t0):.3f} s")
        self._maybe_first_tick()

    def _on_odom(self, message: Odometry) -> None:
        pose = message.pose.pose
        state = np.array([pose.position.x, pose.position.y, yaw_of(pose.orientation)])
        stamp = stamp_to_ns(message.header.stamp)
        self._odoms.append((stamp, state))
        self._maybe_first_tick()
        self._try_solve()

    def _matched(self) -> bool:
        """Our publishers reach the link, the recorder (and the clock owner)."""
        return (
            self._cmd_pub.get_subscription_count() >= self._wait_cmd_subscribers
            and self._status_pub.get_subscription_count() >= self._wait_status_subscribers
        )

    def _maybe_first_tick(self) -> None:
        """Tick 0 as soon as the time origin and an odometry are known (and we are heard)."""
        if self._ticks or self._pending_tick is not None:
            return
        if self._t0_ns is None or not self._odoms or not self._matched():
            return
        # at t0 itself when the odometry is the one of t0 (exact in simulated time);
        # otherwise the timer starts the ticks
        if self._odom_for(self._t0_ns)[0] == self._t0_ns:
            self._request_tick(self._t0_ns)

    def _odom_for(self, tick_ns: int) -> tuple[int, np.ndarray]:
        """The newest odometry stamped at or before ``tick_ns`` (else the oldest held).

        In the live graph the newest is never later than the tick; a replayed bag can
        deliver odometry ahead of its /clock, and a tick must not use a measurement
        from its own future.
        """
        for entry in reversed(self._odoms):
            if entry[0] <= tick_ns:
                return entry
        return self._odoms[0]

    def _on_timer(self) -> None:
        if self._t0_ns is None or not self._odoms or not self._matched():
            return
        self._request_tick(self.get_clock().now().nanoseconds)

    def _request_tick(self, tick_ns: int) -> None:
        if self._pending_tick is not None:
            self.get_logger().warning(
                f"tick at {ns_to_seconds(self._pending_tick):.3f} s skipped: no fresh odometry"
            )
        self._pending_tick = tick_ns
        self._pending_since = time.monotonic()
        self._try_solve()

    def _check_wait(self) -> None:
        if self._pending_tick is not None:
            self._try_solve()

    def _try_solve(self) -> None:
        if self._pending_tick is None or not self._odoms or self._t0_ns is None:
            return
        stamp, _ = self._odom_for(self._pending_tick)
        fresh = (
            self._pending_tick - seconds_to_ns(self._max_odom_age) <= stamp <= self._pending_tick
        )
        if not fresh:
            if time.monotonic() - self._pending_since < self._odom_wait_timeout:
                return
            self.get_logger().warning(
                f"tick {ns_to_seconds(self._pending_tick):.3f} s: odometry is "
                f"{(self._pending_tick - stamp) / 1e6:.1f} ms old; solving with it"
            )
        tick_ns, self._pending_tick = self._pending_tick, None
        self._solve(tick_ns)

    # -- the control step -----------------------------------------------------------------
    def _solve(self, tick_ns: int) -> None:
        assert self._odoms and self._t0_ns is not None
        odom_ns, state = self._odom_for(tick_ns)
        t = ns_to_seconds(tick_ns - self._t0_ns)
        tick = round(t / self._dt)
        times = t + self._dt * np.arange(self._horizon + 1)
        result = self.controller.solve(
            state,
            self.reference.states(times),
            self.reference.inputs(times[:-1]),
            self._u_prev,
            now=t if self.config.packetized else None,
        )
        self._u_prev = np.array(result.u, dtype=float)
        self._ticks += 1
        send_ns = tick_ns + seconds_to_ns(self._send_offset)
        lead = round(result.plan_stamp / self._dt) - tick if self.config.packetized else 0
        command = command_message(self._kind, tick_ns, self._dt, result, lead)
        self._publish_status(tick, tick_ns, send_ns, odom_ns, result)
        if send_ns <= self.get_clock().now().nanoseconds:
            self._cmd_pub.publish(command)
            return
        self._outbox.append((send_ns, command))

    def _send_due(self, now_ns: int) -> None:
        while self._outbox and self._outbox[0][0] <= now_ns:
            _, command = self._outbox.pop(0)
            self._cmd_pub.publish(command)

    def _on_clock(self, message: Clock) -> None:
        self._send_due(stamp_to_ns(message.clock))

    def _publish_status(
        self, tick: int, tick_ns: int, send_ns: int, odom_ns: int, result: ControlResult
    ) -> None:
        status = DiagnosticStatus()
        status.name = STATUS_NAME
        status.hardware_id = STATUS_HARDWARE_ID
        if result.fallback == "brake":
            status.level = DiagnosticStatus.ERROR
        elif result.fallback:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        status.message = str(result.status)
        margins = result.margins or {}
        values = ControllerStatus(
            tick=tick,
            tick_ns=tick_ns,
            send_ns=send_ns,
            odom_ns=odom_ns,
            solve_time=result.solve_time,
            success=result.success,
            fallback=result.fallback,
            cost=result.cost,
            v=float(result.u[0]),
            omega=float(result.u[1]),
            margin_obstacle=float(margins.get("obstacle", 0.0)),
            margin_v=float(margins.get("v", 0.0)),
            margin_omega=float(margins.get("omega", 0.0)),
        ).to_values()
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        message = DiagnosticArray()
        message.header.stamp = time_msg(tick_ns)
        message.status = [status]
        self._status_pub.publish(message)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi_mpc_controller controller_node``."""
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
