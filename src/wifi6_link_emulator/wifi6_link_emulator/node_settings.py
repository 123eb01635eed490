"""Parameters of the ``link_emulator`` node and of each of its hops (pure).

:class:`LinkNodeConfig` (the node) and :class:`HopConfig` (``<name>.*`` of each hop,
defaults from :func:`hop_defaults`), declared as ROS parameters by the node
(``ros_params.declare_section``); ``delay_line`` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.qos import EXECUTOR_CHOICES
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.wire import (
    CMD_TX_TOPIC,
    CMD_VEL_TOPIC,
    LATENCY_TOPIC,
    ODOM_RX_TOPIC,
    ODOM_TOPIC,
    RELIABILITY_CHOICES,
)


@dataclass(frozen=True)
class LinkNodeConfig(Section):
    """Parameters of the ``link_emulator`` node (each hop adds :class:`HopConfig`)."""

    rollout: int = setting(0, "rollout index selecting the random stream", low=0, high=1_000_000)
    links: tuple[str, ...] = setting(
        ("cmd",), "names of the links to emulate (each has <name>.* parameters)"
    )
    record_topic: str = setting(LATENCY_TOPIC, "topic of the per-packet records")
    wait_for_record_subscribers: int = setting(
        0, "no hop takes input before the records' publisher matched this many", low=0, high=100
    )
    max_queue: int = setting(
        10_000, "packets in flight before new ones drop", low=1, high=10_000_000
    )
    lockstep_links: tuple[str, ...] = setting(
        (),
        "simulated time: the links whose send instants the plant's lockstep announces "
        "(lockstep/send_instants); each packet is stamped at its announced instant",
    )
    sim_settle: float = setting(
        0.002,
        "simulated time, links not in lockstep_links: wall time a packet waits, taking "
        "/clock updates, before it is stamped with the clock (a guess at the update that "
        "released it)",
        "s",
        low=0.0,
        high=1.0,
    )
    max_clock_step: float = setting(
        1.0,
        "simulated time: largest forward step of /clock between two messages; a larger "
        "step or any step backwards ends the node (the run fails)",
        "s",
        low=0.001,
        high=3600.0,
    )
    follow_twt_advice: bool = setting(
        False,
        "renegotiate the command link's TWT schedule to the controller's advice "
        "(scenario monitor.apply_advice)",
    )
    advice_tolerance: float = setting(
        0.002, "ignore advice this close to the schedule in force", "s", low=0.0, high=1.0
    )
    realtime_priority: int = setting(
        0,
        "real time: SCHED_FIFO priority of the delivery and input threads (0: normal "
        "scheduling; needs CAP_SYS_NICE); with it the learnt spin margin may go down to 20 us",
        low=0,
        high=99,
    )
    cpu_latency: int = setting(
        -1,
        "real time: hold a PM QoS request for this CPU wake-up latency while running "
        "(/dev/cpu_dma_latency; -1: none; 0: idle CPUs poll instead of halting, so a thread "
        "woken by a packet or a timer runs at once; machine-wide, needs root; wall_clock)",
        "us",
        low=-1,
        high=1_000_000,
    )
    warm_tables: bool = setting(
        False,
        "real time: build every access table of the command link before the inputs open "
        "(S2: 102 tables, ~0.1 s each; otherwise a packet at a new TWT offset waits for its "
        "table: a jittered 1 kHz stream falls seconds behind); draws unchanged (warmup)",
    )
    executor: str = setting(
        "single",
        "real time: the node's rclpy executor (single: SingleThreadedExecutor; events: "
        "rclpy's EventsExecutor, ~10x less work per callback, but in rclpy 7.1.5 it cannot "
        "deliver the message info the input-overflow count reads)",
        choices=EXECUTOR_CHOICES,
    )

    def check(self, field: str) -> None:
        """At least one link; the announced links are among them."""
        if not self.links:
            raise ConfigError(f"{field}.links", "must name at least one link")
        for name in self.lockstep_links:
            if name not in self.links:
                raise ConfigError(
                    f"{field}.lockstep_links", f"{name!r} is not one of links {list(self.links)}"
                )


@dataclass(frozen=True)
class HopConfig(Section):
    """Parameters ``<name>.*`` of one emulated hop (defaults: :func:`hop_defaults`)."""

    input_topic: str = setting("", "topic into the link")
    output_topic: str = setting("", "topic out of the link")
    message_type: str = setting("", "pkg/msg/Type carried; empty: taken from the graph")
    reliability: str = setting(
        "best_effort", "QoS reliability of the link's output", choices=RELIABILITY_CHOICES
    )
    input_reliability: str = setting(
        "reliable", "QoS reliability of the link's input subscription", choices=RELIABILITY_CHOICES
    )
    wait_for_subscribers: int = setting(
        0, "no input subscription before the output matched this many", low=0, high=100
    )
    depth: int = setting(
        1000,
        "QoS history depth of the input and output (deep: at 10 the input lost 16 % of a "
        "1 kHz stream in DDS history overwrites; each is recorded as input_overflow)",
        low=1,
        high=10_000,
    )


def hop_defaults(name: str) -> dict[str, str]:
    """Default topics and type of hop ``name``: ``cmd`` and ``odom`` are known, others generic."""
    known = {
        "cmd": (CMD_TX_TOPIC, CMD_VEL_TOPIC, "geometry_msgs/msg/Twist"),
        "odom": (ODOM_TOPIC, ODOM_RX_TOPIC, "nav_msgs/msg/Odometry"),
    }
    source, sink, kind = known.get(name, (f"wifi/{name}_tx", f"wifi/{name}_rx", ""))
    return {"input_topic": source, "output_topic": sink, "message_type": kind}
