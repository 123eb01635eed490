"""The plant node's lockstep (ROS side): what it publishes and the messages it waits on.

In simulated time (``publish_clock``) the plant's :class:`~unicycle_sim.lockstep.Lockstep`
owns ``/clock``, announces send instants to the link emulator
(:mod:`wifi_nmpc_common.send_instants`) and tells the controller what each tick must hold
(:mod:`wifi_nmpc_common.tick_manifest`). :class:`LockstepWiring` makes those publishers and
the subscriptions the lockstep waits on (the controller's status, the link's records,
with feedback over the link its outputs), turns each message into a
:class:`~unicycle_sim.plant_driver.PlantDriver` call, hands the actions back to the node,
and publishes the lockstep's own actions (:meth:`LockstepWiring.publish`).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from unicycle_sim import actions as act
from unicycle_sim.plant_driver import PlantDriver
from unicycle_sim.plant_settings import PlantNodeConfig
from wifi_nmpc_common import send_instants as sends
from wifi_nmpc_common import tick_manifest as manifests
from wifi_nmpc_common import wire
from wifi_nmpc_common.ros_types import make_qos, qos_profile, time_msg

Do = Callable[[list[act.Action]], None]
"""The node's carrying out of actions."""


class LockstepWiring:
    """The lockstep's publishers, subscriptions and slow timer on the plant node.

    Args:
        node: the plant node.
        driver: its driver (with a lockstep).
        settings: the node's parameters.
        do: carries out the actions each event returns (the node's).
        ready: the graph is connected and the run may start.
    """

    def __init__(
        self,
        node: Node,
        driver: PlantDriver,
        settings: PlantNodeConfig,
        do: Do,
        ready: Callable[[], bool],
    ) -> None:
        self._driver, self._do, self._ready = driver, do, ready
        pub, sub = node.create_publisher, node.create_subscription
        self._clock = pub(Clock, wire.CLOCK_TOPIC, qos_profile(wire.CLOCK_QOS))
        qos = qos_profile(sends.SEND_INSTANTS_QOS)
        self._sends = pub(Int64MultiArray, sends.SEND_INSTANTS_TOPIC, qos)
        qos = qos_profile(manifests.TICK_MANIFEST_QOS)
        self._manifests = pub(Int64MultiArray, manifests.TICK_MANIFEST_TOPIC, qos)
        sub(DiagnosticArray, wire.STATUS_TOPIC, self._on_status, qos_profile(wire.STATUS_QOS))
        sub(Float64MultiArray, wire.LATENCY_TOPIC, self._on_record, qos_profile(wire.LATENCY_QOS))
        qos = make_qos("best_effort", 100)  # matches the link's output whatever its QoS
        if settings.odom_through_link:
            sub(Odometry, settings.odom_link_topic, self._on_odometry_delivered, qos)
        if settings.obstacles_through_link:
            sub(MultiDOFJointTrajectory, settings.obstacles_link_topic, self._on_seen, qos)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(PlantDriver.TIMER_PERIOD, self._on_timer, clock=steady)

    def publish(self, action: act.Action) -> bool:
        """Publish ``action`` if it is the lockstep's own (clock, send instant, manifest)."""
        match action:
            case act.PublishClock(time_ns=ns):
                self._clock.publish(Clock(clock=time_msg(ns)))
            case act.AnnounceSend():
                self._sends.publish(Int64MultiArray(data=sends.to_data([action])))
            case act.PublishManifest(manifest=manifest):
                self._manifests.publish(Int64MultiArray(data=manifests.to_data(manifest)))
            case _:
                return False
        return True

    def _on_timer(self) -> None:
        self._do(self._driver.on_lockstep_timer(time.monotonic(), self._ready))

    def _on_status(self, message: DiagnosticArray) -> None:
        for status in message.status:
            tick = wire.status_tick({kv.key: kv.value for kv in status.values})
            if tick is not None:
                self._do(self._driver.on_status(*tick, time.monotonic()))

    def _on_record(self, message: Float64MultiArray) -> None:
        record = wire.PacketRecord.from_data(list(message.data))
        if record is not None:
            link, seq, delivery = record.link_index, record.seq, record.delivery_ns()
            self._do(self._driver.on_record(link, seq, delivery, time.monotonic()))

    def _on_odometry_delivered(self, message: Odometry) -> None:
        stamp = wire.stamp_to_ns(message.header.stamp)
        self._do(self._driver.on_odometry_delivered(stamp, time.monotonic()))

    def _on_seen(self, message: MultiDOFJointTrajectory) -> None:  # the perception link's
        stamp = wire.stamp_to_ns(message.header.stamp)
        self._do(self._driver.on_obstacles_delivered(stamp, time.monotonic()))
