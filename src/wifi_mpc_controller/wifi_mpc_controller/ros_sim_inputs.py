"""The controller node's simulated-time inputs (ROS side): ``/clock`` and the tick manifests.

With ``use_sim_time`` the controller takes its ticks from ``/clock`` itself
(:class:`~wifi_mpc_controller.sim_ticks.SimTicks`: as rclpy's timer at h would fire) and,
with ``tick_manifest``, the lockstep's manifest of each tick from ``lockstep/tick_manifest``
(:mod:`wifi_nmpc_common.tick_manifest`), which the tick logic waits for before it solves
(:mod:`wifi_mpc_controller.tick_gate`). :class:`SimTimeInputs` makes both subscriptions on
the node and turns each message into a call of the node's.

The manifest subscription is also the controller's start signal: it is made only once each
feedback subscription (``feeds``: the odometry, the discs' state, the echoes) has matched a
publisher.
The plant starts the run only once the controller subscribes to the manifests
(``required_subscribers``), so nothing the link delivers best effort at the start (the
odometry of t0 over an ideal link, at once) reaches a reader that has not yet matched the
link's output, which would lose it: a DDS writer and reader match each other independently.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.subscription import Subscription
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int64MultiArray

from wifi_mpc_controller.sim_ticks import SimTicks
from wifi_nmpc_common import tick_manifest as manifests
from wifi_nmpc_common.ros_types import qos_profile
from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import CLOCK_QOS, CLOCK_TOPIC, stamp_to_ns


class SimTimeInputs:
    """``/clock`` (a tick when one is due, then the clock's news) and the tick manifests.

    Args:
        node: the controller node (the subscriptions are made on it).
        ticks: the ticks at h decided from ``/clock``.
        on_tick: a tick is due (the node's timer callback).
        on_clock: the clock reached ``now`` [ns] (commands due, tick 0).
        on_manifest: a tick's manifest arrived (None: manifests are not read).
        feeds: the feedback subscriptions that must have matched a publisher before the
            manifests are subscribed to (the start signal).
    """

    def __init__(
        self,
        node: Node,
        ticks: SimTicks,
        on_tick: Callable[[], None],
        on_clock: Callable[[int], None],
        on_manifest: Callable[[TickManifest], None] | None,
        feeds: Sequence[Subscription] = (),
    ) -> None:
        self._ticks, self._on_tick, self._now = ticks, on_tick, on_clock
        self._node, self._on_manifest, self._logger = node, on_manifest, node.get_logger()
        self._feeds = list(feeds)
        node.create_subscription(Clock, CLOCK_TOPIC, self._clock, qos_profile(CLOCK_QOS))
        if on_manifest is not None:
            steady = RosClock(clock_type=ClockType.STEADY_TIME)  # no /clock before the start
            self._gate = node.create_timer(0.02, self._open_manifests, clock=steady)
            self._open_manifests()

    def _open_manifests(self) -> None:
        """Subscribe to the manifests once every feed has matched a publisher."""
        if any(feed.get_publisher_count() < 1 for feed in self._feeds):
            return
        self._gate.cancel()
        qos, topic = qos_profile(manifests.TICK_MANIFEST_QOS), manifests.TICK_MANIFEST_TOPIC
        self._node.create_subscription(Int64MultiArray, topic, self._manifest, qos)
        self._logger.info("tick manifests: subscribed, feedback inputs matched")

    def _clock(self, message: Clock) -> None:
        if self._ticks.on_clock(stamp_to_ns(message.clock)):  # as the timer at h would fire
            self._on_tick()
        self._now(self._ticks.now_ns)

    def _manifest(self, message: Int64MultiArray) -> None:
        assert self._on_manifest is not None
        try:
            manifest = manifests.from_data(message.data)
        except ValueError as error:
            self._logger.warning(f"{manifests.TICK_MANIFEST_TOPIC} message ignored: {error}")
            return
        self._on_manifest(manifest)
