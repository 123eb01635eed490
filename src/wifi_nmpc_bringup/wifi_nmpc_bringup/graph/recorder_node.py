"""ROS 2 node ``recorder``: records topics to a rosbag2 MCAP bag (what ``ros2 bag record`` does).

Subscribes to every topic of the graph (or the listed ones) with serialized
(raw) subscriptions, so any message type is stored as the CDR bytes it was
published with; the offered QoS of each topic's publishers goes into the bag.
Messages are stamped with the receive time on the node's clock (simulated time
when ``use_sim_time`` is true, as rosbag2 does). The bag is flushed every
``flush_period`` [s]; Ctrl-C (SIGINT) closes it cleanly; after SIGKILL run
``recover_bag <bag>``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from wifi_nmpc_bringup.bags.bagfile import BagWriter
from wifi_nmpc_bringup.graph.recording import RecorderConfig
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import declare_section
from wifi_nmpc_common.ros_types import message_class, qos_to_dict, subscription_qos_for


class RecorderNode(Node):
    """Records the graph's topics into a rosbag2 MCAP bag directory."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self._bag: BagWriter | None = None
        self.settings = declare_section(self, RecorderConfig)
        self._subscriptions_by_topic: dict[str, Any] = {}
        self._bag = BagWriter(Path(self.settings.output), flush_period=self.settings.flush_period)
        for topic, type_name in self.settings.expected_pairs():
            self._subscribe(topic, type_name)
        self._discover()
        # wall-clock timers: they must run whether or not simulated time advances
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.settings.discovery_period, self._discover, clock=steady)
        self.create_timer(self.settings.flush_period, self._flush, clock=steady)
        self.get_logger().info(f"recording to {self._bag.path}")

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if (
                topic in self._subscriptions_by_topic
                or not self.settings.wanted(topic)
                or not types
            ):
                continue
            try:
                self._subscribe(topic, types[0])
            except WifiNmpcError as error:
                self.get_logger().warning(f"not recording {topic}: {error}")

    def _subscribe(self, topic: str, type_name: str) -> None:
        assert self._bag is not None
        if topic in self._subscriptions_by_topic or not self.settings.wanted(topic):
            return
        cls = message_class(type_name, field=f"type of {topic}")
        offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        qos = subscription_qos_for(offered)

        def store(data: bytes, topic: str = topic, type_name: str = type_name) -> None:
            if self._bag is None:
                return
            if topic not in self._bag.topics:
                # The channel goes into the bag with the first message, when the
                # publishers (and so their offered QoS) are known.
                infos = self.get_publishers_info_by_topic(topic)
                self._bag.add_topic(topic, type_name, [qos_to_dict(i.qos_profile) for i in infos])
            self._bag.write(topic, self.get_clock().now().nanoseconds, data)

        self._subscriptions_by_topic[topic] = self.create_subscription(
            cls, topic, store, qos, raw=True
        )
        self.get_logger().info(f"recording {topic} [{type_name}]")

    def _flush(self) -> None:
        if self._bag is not None:
            self._bag.flush()

    def destroy_node(self) -> None:
        """Close the bag (summary, index, metadata.yaml), then the node."""
        if self._bag is not None:
            bag, self._bag = self._bag, None
            bag.close()
            print(f"[recorder] closed {bag.path}: {bag.message_count} messages", flush=True)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi_nmpc_bringup recorder_node``."""
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
