"""The link emulator node's simulated-time input (ROS side): clock, send instants, stamps.

With ``use_sim_time`` the link node (``link_emulator_node``) hands every packet here.
:class:`SimTimeInput` subscribes to ``/clock`` (each update releases the packets due by
then: :meth:`~wifi6_link_emulator.delay_line.Releaser.release`; a jump ends the node,
:class:`~wifi_nmpc_common.clock_guard.ClockGuard`) and, for the links named in
``lockstep_links``, to the lockstep's send instants (``lockstep/send_instants``,
:mod:`wifi_nmpc_common.send_instants`). A packet of such a link is stamped at its
announced send instant once both are in (:class:`~wifi6_link_emulator.announced.AnnouncedArrivals`):
the protocol that tells the link, instead of a wait, which instant the packet left at.

A packet of any other link (a sender outside the lockstep: a test, a replay) is stamped
with the newest clock the node has: it takes every ``/clock`` update already waiting in
its queue, for ``sim_settle`` wall seconds (the update that released the packet may
still be on its way: a guess, which only the announcements make exact).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int64MultiArray

from wifi6_link_emulator.announced import AnnouncedArrivals
from wifi6_link_emulator.delay_line import LinkNodeConfig, Releaser
from wifi_nmpc_common import send_instants as sends
from wifi_nmpc_common.clock_guard import ClockGuard
from wifi_nmpc_common.ros_node import take_pending
from wifi_nmpc_common.ros_types import qos_profile
from wifi_nmpc_common.wire import CLOCK_QOS, CLOCK_TOPIC, seconds_to_ns, stamp_to_ns

Ingest = Callable[[int, bytes, int, int | None], None]
"""The node's ingestion: (link index, payload, arrival [ns], sender sequence), the order of
:data:`wifi6_link_emulator.ros_realtime.OnMessage`."""

_SETTLE_POLL = 0.0002  # [s] wall between two takes of the /clock queue while settling


class SimTimeInput:
    """The simulated-time path of the link node (see the module docstring).

    Args:
        node: the link emulator node (its subscriptions are made on it).
        settings: the node's parameters (``links``, ``lockstep_links``, ``sim_settle``,
            ``max_clock_step``).
        releaser: the node's delay line.
        ingest: stamps a packet into the delay line and publishes its record.
    """

    def __init__(
        self, node: Node, settings: LinkNodeConfig, releaser: Releaser, ingest: Ingest
    ) -> None:
        self._settings, self._releaser, self._ingest = settings, releaser, ingest
        self._node_clock, self._logger = node.get_clock(), node.get_logger()
        self._clock_ns = 0
        self._guard = ClockGuard(seconds_to_ns(settings.max_clock_step))
        indices = [settings.links.index(name) for name in settings.lockstep_links]
        self.announced = AnnouncedArrivals(indices)
        self._clock = node.create_subscription(
            Clock, CLOCK_TOPIC, self._on_clock, qos_profile(CLOCK_QOS)
        )
        if indices:
            qos = qos_profile(sends.SEND_INSTANTS_QOS)
            topic, on = sends.SEND_INSTANTS_TOPIC, self._on_send_instants
            node.create_subscription(Int64MultiArray, topic, on, qos)

    def on_message(self, index: int, data: bytes, sender_seq: int | None) -> None:
        """A packet arrived on link ``index``: stamp it now, or once its send instant is in."""
        if self.announced.announced(index):
            for ready in self.announced.on_packet(index, data, sender_seq):
                self._ingest(ready.link_index, ready.payload, ready.time_ns, ready.sender_seq)
            return
        settle_end = time.monotonic() + self._settings.sim_settle
        self._drain_clock()
        while time.monotonic() < settle_end:
            time.sleep(_SETTLE_POLL)
            self._drain_clock()
        now_ns = max(self._node_clock.now().nanoseconds, self._clock_ns)  # the newer of the two
        self._ingest(index, data, now_ns, sender_seq)

    def _on_send_instants(self, message: Int64MultiArray) -> None:
        try:
            instants = sends.from_data(message.data)
        except ValueError as error:
            self._logger.warning(f"{sends.SEND_INSTANTS_TOPIC} message ignored: {error}")
            return
        for instant in instants:
            for ready in self.announced.on_announcement(instant):
                self._ingest(ready.link_index, ready.payload, ready.time_ns, ready.sender_seq)

    def _drain_clock(self) -> None:
        """Take the /clock updates that reached us but wait in the executor's queue."""
        for message in take_pending(self._clock):
            self._on_clock(message)

    def _on_clock(self, message: Clock) -> None:
        self._clock_ns = now_ns = self._guard.observe(stamp_to_ns(message.clock))
        self._releaser.release(now_ns)

    def summary(self) -> list[str]:
        """The exit report's line on the announced links (none without them)."""
        return [self.announced.summary()] if self._settings.lockstep_links else []
