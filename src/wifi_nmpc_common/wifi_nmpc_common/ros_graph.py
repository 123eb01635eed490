"""Looking at a running ROS 2 graph from outside (ROS layer, imports rclpy)."""

from __future__ import annotations

import time
from collections.abc import Iterable

import rclpy
from rclpy.context import Context
from rclpy.node import Node

from wifi_nmpc_common.ros_types import qos_spec_of
from wifi_nmpc_common.wire import qos_compatible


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


def receives(node: Node, topic: str, subscriber: str) -> bool:
    """Whether node ``subscriber`` subscribes to ``topic`` with a QoS its publishers serve.

    ``topic`` is a resolved name (``node.resolve_topic_name``); a subscription
    whose request no publisher of the topic can meet (e.g. reliable against a
    best-effort publisher) does not count: it would receive nothing.
    """
    return receiving_subscriptions(node, topic, subscriber) > 0


def receiving_subscriptions(node: Node, topic: str, subscriber: str) -> int:
    """How many subscriptions node ``subscriber`` has on ``topic`` that its publishers serve.

    As :func:`receives`, counted: a node on simulated time has two ``/clock``
    subscriptions (rclpy's time source, best effort, and maybe its own), each of
    which a publisher must match.
    """
    offered = [qos_spec_of(i.qos_profile) for i in node.get_publishers_info_by_topic(topic)]
    return sum(
        1
        for info in node.get_subscriptions_info_by_topic(topic)
        if info.node_name == subscriber
        and all(qos_compatible(o, qos_spec_of(info.qos_profile)) for o in offered)
    )


def reached(node: Node, topic: str) -> int | None:
    """Subscriptions matched by ``node``'s publisher(s) on resolved ``topic`` (None: none).

    A match is what a publisher sends to: a message published before a
    subscription is matched never reaches it (volatile durability).
    """
    counts = [p.get_subscription_count() for p in node.publishers if p.topic_name == topic]
    return sum(counts) if counts else None


def heard(node: Node, topic: str) -> int:
    """Publishers matched by ``node``'s subscription(s) on resolved ``topic`` (0: none)."""
    return sum(s.get_publisher_count() for s in node.subscriptions if s.topic_name == topic)
