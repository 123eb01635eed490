"""Parameters of the ``plant`` node (:class:`PlantNodeConfig`, a declarative
:class:`~wifi_nmpc_common.schema.Section`): its one home, read by the node, the
:class:`~unicycle_sim.plant_driver.PlantDriver` and the graph's parameter files."""

from __future__ import annotations

from dataclasses import dataclass

from unicycle_sim.lockstep_config import LockstepConfig
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.wire import (
    COMMAND_KINDS,
    MOVING_OBSTACLES_RX_TOPIC,
    NS,
    ODOM_RX_TOPIC,
    RELIABILITY_CHOICES,
    link_names,
)


@dataclass(frozen=True)
class PlantNodeConfig(Section):
    """Parameters of the ``plant`` node."""

    rollout: int = setting(0, "rollout index (random stream)", low=0, high=1_000_000)
    odom_rate: float = setting(50.0, "odometry publish rate", "Hz", low=0.1, high=1000.0)
    marker_period: float = setting(
        1.0, "obstacles/path republish period", "s", low=0.05, high=3600.0
    )
    end_time: float = setting(
        0.0, "stop after this plant time; 0: run until stopped", "s", low=0.0, high=1e6
    )
    publish_clock: bool = setting(False, "own /clock: simulated time in lockstep")
    lockstep_timeout: float = setting(
        2.0, "wall time to wait for an event", "s", low=0.01, high=60.0
    )
    odom_through_link: bool = setting(
        False, "lockstep: the odometry goes through link 1; wait for its record and delivery"
    )
    clock_at_odometry: bool = setting(
        False, "lockstep: /clock also at odometry instants between events (nobody waits there)"
    )
    odom_link_topic: str = setting(
        ODOM_RX_TOPIC,
        "lockstep with odom_through_link: link 1's odometry output, watched for deliveries",
    )
    obstacles_through_link: bool = setting(
        False, "lockstep: the moving discs' state crosses the perception link; wait for it"
    )
    obstacles_link_topic: str = setting(
        MOVING_OBSTACLES_RX_TOPIC,
        "lockstep with obstacles_through_link: the perception link's output, watched",
    )
    wait_for_subscribers: int = setting(1, "odometry subscribers needed to start", low=0, high=100)
    required_subscribers: tuple[str, ...] = setting(
        (), "'topic=node' entries: the run starts once each node subscribes to that topic"
    )
    max_linear_speed: float = setting(
        5.0, "largest accepted |linear.x|", "m/s", low=0.0, high=100.0, dynamic=True
    )
    max_angular_speed: float = setting(
        10.0, "largest accepted |angular.z|", "rad/s", low=0.0, high=100.0, dynamic=True
    )
    cmd_reliability: str = setting("best_effort", "QoS of /cmd_vel", choices=RELIABILITY_CHOICES)
    command_kind: str = setting(
        "twist",
        "what arrives from the link: twist, twist_stamped (stale ones discarded) or plan "
        "(wire.COMMAND_KINDS)",
        choices=COMMAND_KINDS,
    )
    odom_reliability: str = setting("reliable", "QoS of /odom", choices=RELIABILITY_CHOICES)
    frame_id: str = setting("odom", "fixed frame")
    child_frame_id: str = setting("base_link", "robot frame")

    def check(self, field: str) -> None:
        """Every required subscriber is ``topic=node``."""
        self.required_pairs(field)

    def required_pairs(self, field: str = "plant") -> list[tuple[str, str]]:
        """``required_subscribers`` as ``(topic, node)`` pairs."""
        pairs = []
        for entry in self.required_subscribers:
            topic, sep, node_name = entry.partition("=")
            if not sep or not topic or not node_name:
                raise ConfigError(
                    f"{field}.required_subscribers", f"entries are 'topic=node', got {entry!r}"
                )
            pairs.append((topic, node_name))
        return pairs

    def lockstep_config(self, dt_ns: int, moving: bool = False) -> LockstepConfig:
        """The lockstep's timing for control period ``dt_ns`` [ns] (``moving``: discs)."""
        links = link_names(self.odom_through_link, self.obstacles_through_link)
        return LockstepConfig(
            dt_ns=dt_ns,
            odom_period_ns=max(1, round(NS / self.odom_rate)),
            end_ns=round(self.end_time * NS) if self.end_time > 0.0 else None,
            timeout=self.lockstep_timeout,
            odom_through_link=self.odom_through_link,
            moving_obstacles=moving,
            obstacles_link=links.index("obstacles") if "obstacles" in links else None,
            clock_at_odometry=self.clock_at_odometry,
        )
