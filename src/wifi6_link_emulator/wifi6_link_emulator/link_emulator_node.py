"""ROS 2 node ``link_emulator`` (thin: parameters in, core calls, messages out)."""

from __future__ import annotations

from rclpy.node import Node

from wifi_nmpc_common.ros_node import run_node


class LinkEmulatorNode(Node):
    """Placeholder node: joins the graph under the name ``link_emulator``."""

    def __init__(self) -> None:
        super().__init__("link_emulator")
        self.get_logger().info("started")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi6_link_emulator link_emulator_node``."""
    run_node(LinkEmulatorNode, args)


if __name__ == "__main__":
    main()
