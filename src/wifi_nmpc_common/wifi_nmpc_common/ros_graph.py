"""Looking at a running ROS 2 graph from outside (ROS layer, imports rclpy)."""

from __future__ import annotations

import time
from collections.abc import Iterable

import rclpy
from rclpy.context import Context
from rclpy.node import Node


def wait_for_nodes(names: Iterable[str], domain_id: int, timeout: float = 20.0) -> set[str]:
    """Wait until every node in ``names`` is on the graph of ``domain_id``.

    Returns the set of node names seen; it lacks some of ``names`` when the
    timeout [s] expired first.
    """
    wanted = set(names)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    seen: set[str] = set()
    try:
        probe = Node("wifi_nmpc_graph_probe", context=context)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            seen = set(probe.get_node_names())
            if wanted <= seen:
                break
            time.sleep(0.1)
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return seen
