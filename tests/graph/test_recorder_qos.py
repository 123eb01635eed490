"""The recorder requests the QoS rosbag2 would, also when it subscribes before the publisher."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_bringup.bags.bagfile import read_messages
from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.processes import stop_process

if TYPE_CHECKING:
    from conftest import ProcessPool

pytestmark = pytest.mark.ros

TWIST = "geometry_msgs/msg/Twist"
# topic -> (reliability, durability) its publisher offers
OFFERS = {
    "/qos_best_effort": ("best_effort", "volatile"),
    "/qos_reliable": ("reliable", "volatile"),
    "/qos_latched": ("reliable", "transient_local"),
}


def test_recorder_matches_publishers_that_appear_after_it(
    processes: ProcessPool, tmp_path: Path, ros_domain_id: int
) -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.node import Node

    from wifi_nmpc_common.ros_types import make_qos, qos_spec_of

    bag = tmp_path / "bag"
    expected = ",".join(f"'{topic}={TWIST}'" for topic in OFFERS)
    recorder = processes.start(
        "recorder",
        [
            str(find_executable("wifi_nmpc_bringup", "recorder_node")),
            "--ros-args",
            "-p",
            f"output:={bag}",
            "-p",
            f"expected_topics:=[{expected}]",
            "-p",
            "discovery_period:=0.2",
        ],
    )
    deadline = time.monotonic() + 30.0
    while "recording to" not in recorder.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        node = Node("qos_probe", context=context)
        # before any publisher: rosbag2's fallback, reliable / volatile
        while time.monotonic() < deadline and any(
            not node.get_subscriptions_info_by_topic(t) for t in OFFERS
        ):
            time.sleep(0.05)
        for topic in OFFERS:
            (info,) = node.get_subscriptions_info_by_topic(topic)
            spec = qos_spec_of(info.qos_profile)
            assert (spec.reliability, spec.durability) == ("reliable", "volatile"), topic
        publishers = {}
        for topic, (reliability, durability) in OFFERS.items():
            depth = 1 if durability == "transient_local" else 10
            publishers[topic] = node.create_publisher(
                Twist, topic, make_qos(reliability, depth, durability)
            )
        latched = Twist()
        latched.linear.x = -1.0
        publishers["/qos_latched"].publish(latched)  # before the recorder adapts
        # the recorder re-adapts to the offers: its request becomes the offered profile
        requested: dict[str, tuple[str, str]] = {}
        while time.monotonic() < deadline and requested != OFFERS:
            time.sleep(0.1)
            requested = {}
            for topic in OFFERS:
                infos = node.get_subscriptions_info_by_topic(topic)
                if len(infos) == 1:
                    spec = qos_spec_of(infos[0].qos_profile)
                    requested[topic] = (spec.reliability, spec.durability)
        assert requested == OFFERS, recorder.log_text()
        while time.monotonic() < deadline and any(
            p.get_subscription_count() < 1 for p in publishers.values()
        ):
            time.sleep(0.05)
        for i in range(5):
            for publisher in publishers.values():
                message = Twist()
                message.linear.x = float(i)
                publisher.publish(message)
            time.sleep(0.05)
        # the reliable messages acknowledged: the recorder holds them, and the best-effort
        # ones, sent before each round's reliable ones on the same socket, came first
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=30))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert stop_process(recorder) == 0, recorder.log_text()
    by_topic: dict[str, list[float]] = {topic: [] for topic in OFFERS}
    for message in read_messages(bag):
        if message.topic in by_topic:
            by_topic[message.topic].append(message.message.linear.x)
    # every message of the matched publishers, and the latched one from before
    assert by_topic["/qos_best_effort"][-5:] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert by_topic["/qos_reliable"] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert by_topic["/qos_latched"][0] == -1.0
    assert by_topic["/qos_latched"][-5:] == [0.0, 1.0, 2.0, 3.0, 4.0]
