"""ROS 2 node ``plant`` (thin: parameters in, core calls, messages out)."""

from __future__ import annotations

from rclpy.node import Node

from wifi_nmpc_common.ros_node import run_node


class PlantNode(Node):
    """Placeholder node: joins the graph under the name ``plant``."""

    def __init__(self) -> None:
        super().__init__("plant")
        self.get_logger().info("started")


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run unicycle_sim plant_node``."""
    run_node(PlantNode, args)


if __name__ == "__main__":
    main()
