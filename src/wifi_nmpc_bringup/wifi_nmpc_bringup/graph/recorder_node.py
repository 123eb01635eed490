"""ROS 2 node ``recorder``: records topics to a rosbag2 MCAP bag (what ``ros2 bag record`` does).

Subscribes to every topic of the graph (or the listed ones) with serialized
(raw) subscriptions, so any message type is stored as the CDR bytes it was
published with; the offered QoS of each topic's publishers goes into the bag.
The requested QoS follows rosbag2's rule (:func:`wifi_nmpc_common.wire.recording_qos`):
adapted to the publishers' offers, reliable while none is known (an
``expected_topics`` entry subscribed before its publisher exists), and
re-adapted (the subscription made anew) when the publishers' offers call for
another profile. Topic names (also in ``topics``, ``exclude`` and
``expected_topics``) resolve against the node's namespace and remaps; the bag
holds the resolved names. Messages are stamped with the receive time on the
node's clock (simulated time when ``use_sim_time`` is true, as rosbag2 does).
The bag is flushed every ``flush_period`` [s]; Ctrl-C (SIGINT) closes it
cleanly; after SIGKILL run ``recover_bag <bag>``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from wifi_nmpc_bringup.bags.bagfile import BagWriter
from wifi_nmpc_bringup.graph.recording import RecorderConfig
from wifi_nmpc_common.cli import check_output_directory
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import declare_section
from wifi_nmpc_common.ros_types import message_class, qos_profile, qos_spec_of, qos_to_dict
from wifi_nmpc_common.wire import QosSpec, recording_qos


@dataclass
class _Recording:
    """One recorded topic: its subscription, type and the QoS it requested."""

    subscription: Any
    type_name: str
    qos: QosSpec


class RecorderNode(Node):
    """Records the graph's topics into a rosbag2 MCAP bag directory."""

    def __init__(self) -> None:
        super().__init__("recorder")
        self._bag: BagWriter | None = None
        settings = declare_section(self, RecorderConfig)
        resolve = self.resolve_topic_name
        self.settings = replace(
            settings,
            topics=tuple(resolve(t) for t in settings.topics if t),
            exclude=tuple(resolve(t) for t in settings.exclude if t),
        )
        self._recordings: dict[str, _Recording] = {}  # by resolved topic name
        check_output_directory("recorder.output", Path(self.settings.output).parent)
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
            if not types or not self.settings.wanted(topic):
                continue
            recording = self._recordings.get(topic)
            if recording is not None:
                self._adapt(topic, recording)
                continue
            try:
                self._subscribe(topic, types[0])
            except WifiNmpcError as error:
                self.get_logger().warning(f"not recording {topic}: {error}")

    def _offered(self, topic: str) -> list[QosSpec]:
        return [qos_spec_of(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]

    def _subscribe(self, name: str, type_name: str) -> None:
        topic = self.resolve_topic_name(name)
        if topic in self._recordings or not self.settings.wanted(topic):
            return
        cls = message_class(type_name, field=f"type of {topic}")
        qos = recording_qos(self._offered(topic), self.settings.depth)
        subscription = self._raw_subscription(cls, topic, type_name, qos)
        self._recordings[topic] = _Recording(subscription, type_name, qos)
        self.get_logger().info(
            f"recording {topic} [{type_name}], {qos.reliability} / {qos.durability}"
        )

    def _adapt(self, topic: str, recording: _Recording) -> None:
        """Subscribe anew when the publishers' offers call for another QoS (rosbag2's rule)."""
        offered = self._offered(topic)
        wanted = recording_qos(offered, self.settings.depth)
        if not offered or wanted == recording.qos:
            return
        self.destroy_subscription(recording.subscription)
        cls = message_class(recording.type_name, field=f"type of {topic}")
        recording.subscription = self._raw_subscription(cls, topic, recording.type_name, wanted)
        recording.qos = wanted
        self.get_logger().info(
            f"recording {topic} anew with {wanted.reliability} / {wanted.durability}, "
            f"matching its {len(offered)} publisher(s)"
        )

    def _raw_subscription(self, cls: Any, topic: str, type_name: str, qos: QosSpec) -> Any:
        def store(data: bytes) -> None:
            if self._bag is None:
                return
            if topic not in self._bag.topics:
                # The channel goes into the bag with the first message, when the
                # publishers (and so their offered QoS) are known.
                infos = self.get_publishers_info_by_topic(topic)
                self._bag.add_topic(topic, type_name, [qos_to_dict(i.qos_profile) for i in infos])
            self._bag.write(topic, self.get_clock().now().nanoseconds, data)

        return self.create_subscription(cls, topic, store, qos_profile(qos), raw=True)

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
