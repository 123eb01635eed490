"""QoS profiles as plain values and the DDS request-offer rules (pure).

The graph's profiles themselves (``LATCHED_QOS``, ``STATUS_QOS``, ...) are part of the
wire contract, :mod:`wifi_nmpc_common.wire`, which re-exports everything here;
``wifi_nmpc_common.ros_types`` turns a :class:`QosSpec` into an ``rclpy`` profile.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

RELIABILITY_CHOICES = ("reliable", "best_effort")
DURABILITY_CHOICES = ("volatile", "transient_local")
# rclpy executors a node's process can spin on (wifi_nmpc_common.ros_node.EXECUTORS):
# rclpy's SingleThreadedExecutor, or rclpy.experimental's EventsExecutor
EXECUTOR_CHOICES = ("single", "events")


@dataclass(frozen=True)
class QosSpec:
    """A keep-last QoS profile as plain values (``ros_types.qos_profile`` builds it)."""

    reliability: str = "reliable"  # one of RELIABILITY_CHOICES
    depth: int = 10
    durability: str = "volatile"  # one of DURABILITY_CHOICES


def qos_compatible(offered: QosSpec, requested: QosSpec) -> bool:
    """Whether a subscription requesting ``requested`` receives from a publisher offering
    ``offered`` (the DDS request-offer rule for reliability and durability)."""
    if requested.reliability == "reliable" and offered.reliability != "reliable":
        return False
    return not (
        requested.durability == "transient_local" and offered.durability != "transient_local"
    )


def recording_qos(offered: Sequence[QosSpec], depth: int = 100) -> QosSpec:
    """The QoS a recorder requests for a topic with publishers ``offered`` (rosbag2's rule).

    As ``ros2 bag record`` (rosbag2_transport ``adapt_request_to_offers``):
    reliable when every publisher offers reliable, else best effort (which
    matches every publisher); transient-local when every publisher offers it,
    else volatile. With no publisher known yet: reliable, volatile (rosbag2's
    default request), which a recorder must re-adapt once publishers appear.
    """
    if not offered:
        return QosSpec("reliable", depth, "volatile")
    reliable = all(q.reliability == "reliable" for q in offered)
    transient = all(q.durability == "transient_local" for q in offered)
    return QosSpec(
        "reliable" if reliable else "best_effort",
        depth,
        "transient_local" if transient else "volatile",
    )
