"""Parameters of the ``controller`` node (:class:`ControllerNodeConfig`, a declarative
:class:`~wifi_nmpc_common.schema.Section`): their one home, read by the node, the
:class:`~wifi_mpc_controller.control_loop.ControlLoop` and the graph's parameter files."""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.wire import (
    COMMAND_KINDS,
    MOVING_OBSTACLES_TOPIC,
    ODOM_TOPIC,
    RELIABILITY_CHOICES,
)


@dataclass(frozen=True)
class ControllerNodeConfig(Section):
    """Parameters of the ``controller`` node."""

    max_odom_age: float = setting(
        0.05,
        "odometry older than this is waited for; still older after the wait: brake",
        "s",
        low=0.0,
        high=10.0,
        dynamic=True,
    )
    odom_wait_timeout: float = setting(
        0.05, "wall time to wait for fresh odometry", "s", low=0.0, high=60.0, dynamic=True
    )
    max_obstacle_age: float = setting(
        0.05,
        "moving-obstacle state older than this at a tick is waited for",
        "s",
        low=0.0,
        high=10.0,
    )
    skip_without_odometry: bool = setting(
        False, "tick 0 at t0 and a status for each tick skipped without odometry (batch rule)"
    )
    send_offset: float = setting(
        0.0, "send the command this long after the tick", "s", low=0.0, high=1.0
    )
    wait_for_cmd_subscribers: int = setting(
        0,
        "no tick before the command publisher has matched this many subscriptions",
        low=0,
        high=100,
    )
    wait_for_status_subscribers: int = setting(
        0,
        "no tick before the status publisher has matched this many subscriptions",
        low=0,
        high=100,
    )
    odom_topic: str = setting(ODOM_TOPIC, "odometry in")
    odom_reliability: str = setting(
        "reliable", "QoS of the odometry in", choices=RELIABILITY_CHOICES
    )
    obstacles_topic: str = setting(MOVING_OBSTACLES_TOPIC, "moving discs' state in")
    obstacles_reliability: str = setting(
        "reliable", "QoS of the moving discs' state in", choices=RELIABILITY_CHOICES
    )
    cmd_reliability: str = setting(
        "reliable", "QoS of the command out", choices=RELIABILITY_CHOICES
    )
    command_kind: str = setting(
        "twist",
        "what the controller sends: twist, twist_stamped or plan (wire.COMMAND_KINDS)",
        choices=COMMAND_KINDS,
    )
    tick_manifest: bool = setting(
        False,
        "simulated time: solve a tick once the lockstep's manifest of it is in and every "
        "message it names is held (wifi_nmpc_common.tick_manifest)",
    )
    manifest_timeout: float = setting(
        1.0,
        "wall time a tick waits for its manifest and what it names; then it solves with "
        "what it holds and logs what was missing",
        "s",
        low=0.0,
        high=60.0,
    )
