"""Start gates on matched endpoints: the link emulator's input opens only once its outputs
are heard, so a publisher that waits for the input's match loses nothing downstream."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest

from wifi_nmpc_common.ament import find_executable

if TYPE_CHECKING:
    from conftest import ProcessPool

pytestmark = pytest.mark.ros


def test_link_input_opens_once_its_outputs_are_matched(
    processes: ProcessPool, ros_domain_id: int
) -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from wifi_nmpc_common.ros_types import make_qos, qos_profile
    from wifi_nmpc_common.wire import LATENCY_QOS, PacketRecord

    link = processes.start(
        "link_emulator",
        [
            str(find_executable("wifi6_link_emulator", "link_emulator_node")),
            "--ros-args",
            "-p",
            "cmd.wait_for_subscribers:=1",
            "-p",
            "wait_for_record_subscribers:=1",
        ],
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    twists: list[float] = []
    records: list[int] = []
    try:
        node = Node("gate_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        publisher = node.create_publisher(Twist, "/wifi/cmd_vel_tx", 10)
        deadline = time.monotonic() + 60.0
        # the link is up: we see its output publisher (so it has made everything but
        # the input, which nothing of ours can have opened yet)
        while not node.count_publishers("/cmd_vel") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert node.count_publishers("/cmd_vel") == 1, link.log_text()
        assert publisher.get_subscription_count() == 0  # no input before its output is heard
        assert "input open" not in link.log_text()
        best_effort = make_qos("best_effort", 10)  # as the link's output offers
        node.create_subscription(
            Twist, "/cmd_vel", lambda m: twists.append(m.linear.x), best_effort
        )
        node.create_subscription(
            Float64MultiArray,
            "/wifi/latency",
            lambda m: records.append(PacketRecord.from_data(list(m.data)).seq),  # type: ignore[union-attr]
            qos_profile(LATENCY_QOS),
        )
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert publisher.get_subscription_count() == 1, link.log_text()
        # the log line follows the subscription (the process's output reaches its log
        # file after DDS has matched us): wait for it, it says why the input opened
        opened = "cmd: input open, outputs matched"
        while opened not in link.log_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert opened in link.log_text(), link.log_text()
        # the input's match means our subscriptions are matched: the first message arrives
        message = Twist()
        message.linear.x = 0.25
        publisher.publish(message)
        while (not twists or not records) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert twists == [0.25] and records == [0], link.log_text()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
