"""The one ``main`` loop shared by every node of wifi-nmpc (ROS layer, imports rclpy).

A node module defines its node class and ``main(args=None)`` as::

    def main(args: list[str] | None = None) -> None:
        run_node(PlantNode, args)

so Ctrl-C, an external shutdown and a bad parameter end the process the same
way in every node: a bad parameter logs one line naming it and exits with 2.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """Initialise rclpy, build the node, spin until shutdown and clean up."""
    rclpy.init(args=args)
    node: Node | None = None
    exit_code = 0
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except WifiNmpcError as error:
        name = getattr(node, "get_name", lambda: "node")()
        print(f"[{name}] refusing to start: {error}", file=sys.stderr, flush=True)
        exit_code = EXIT_BAD_INPUT
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if exit_code:
        sys.exit(exit_code)
