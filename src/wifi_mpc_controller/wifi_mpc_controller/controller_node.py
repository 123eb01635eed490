"""ROS 2 node ``controller`` (thin: parameters in, core calls, messages out)."""

from __future__ import annotations

from rclpy.node import Node

from wifi_nmpc_common.ros_node import run_node


class ControllerNode(Node):
    """Placeholder node: joins the graph under the name ``controller``."""

    def __init__(self) -> None:
        super().__init__("controller")
        self.get_logger().info("started")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi_mpc_controller controller_node``."""
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
