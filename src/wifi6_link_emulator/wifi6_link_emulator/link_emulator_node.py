"""ROS 2 node ``link_emulator``: an emulated 802.11ax hop for any message type.

Each link takes messages from ``<link>.input_topic`` as serialized bytes (the
type comes from ``<link>.message_type`` or, when empty, from the graph), asks
the latency model (:class:`wifi6_link_emulator.scheduler.LinkScheduler`) for
the packet's fate at its actual arrival time on the node's clock (so the TWT
phase is the real one), and republishes the same bytes on
``<link>.output_topic`` at ``arrival + delay``, or drops it. Messages are never
reordered except where the model's delays reorder them.

Every packet gives one record on ``record_topic`` (``std_msgs/Float64MultiArray``),
:class:`wifi_nmpc_common.wire.PacketRecord`::

    data = [link_index, seq, arrival_time, delay, dropped, delivery_time, clock_origin]
    # arrival_time, delivery_time [s] on the link's model timeline: the node's clock
    # minus clock_origin [s] (0 with use_sim_time, the node's start time in real time);
    # delay [s] (NaN if dropped); dropped 0/1; link_index: position in ``links``;
    # seq: 0, 1, ... per link

Timing: with ``use_sim_time`` deliveries happen in the ``/clock`` callback
when the clock reaches them (deterministic); in real time a delivery thread
sleeps until shortly before the due time and spins the rest (see
``scripts/bench_link_emulator.py`` for the measured accuracy).
"""

from __future__ import annotations

import heapq
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import (
    declare_config_file,
    declare_float,
    declare_int,
    declare_string,
    declare_string_list,
    use_sim_time,
)
from wifi_nmpc_common.ros_types import make_qos, message_class, qos_profile
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.wire import (
    CLOCK_QOS,
    CLOCK_TOPIC,
    CMD_TX_TOPIC,
    CMD_VEL_TOPIC,
    LATENCY_QOS,
    LATENCY_TOPIC,
    ODOM_RX_TOPIC,
    ODOM_TOPIC,
    PACKET_RECORD_FIELDS,
    RELIABILITY_CHOICES,
    PacketRecord,
    ns_to_seconds,
    seconds_to_ns,
    stamp_to_ns,
)

_GIL_SWITCH_INTERVAL = 0.0001  # [s]
_SPIN_WINDOW_NS = 1_000_000  # the delivery thread spins the last 1 ms before a due time
_RT_SPIN_WINDOW_NS = 100_000  # ... the last 0.1 ms when it runs with SCHED_FIFO
_LINK_DEFAULTS = {
    "cmd": (CMD_TX_TOPIC, CMD_VEL_TOPIC, "geometry_msgs/msg/Twist"),
    "odom": (ODOM_TOPIC, ODOM_RX_TOPIC, "nav_msgs/msg/Odometry"),
}


@dataclass(order=True)
class _Delivery:
    due_ns: int
    order: int
    link: Any = field(compare=False)
    data: bytes = field(compare=False)


class _Link:
    """One emulated hop: subscription, scheduler, publisher and counters."""

    def __init__(
        self, index: int, name: str, input_topic: str, output_topic: str, type_name: str
    ) -> None:
        self.index = index
        self.name = name
        self.input_topic = input_topic
        self.output_topic = output_topic
        self.type_name = type_name
        self.scheduler: LinkScheduler | None = None
        self.enabled = True
        self.publisher: Any = None
        self.subscription: Any = None
        self.output_qos: QoSProfile = make_qos("best_effort", 10)
        self.input_qos: QoSProfile = make_qos("reliable", 10)
        self.seq = 0
        self.delivered = 0
        self.dropped = 0


class LinkEmulatorNode(Node):
    """Carries messages over emulated 802.11ax links with model delays and losses."""

    def __init__(self) -> None:
        super().__init__("link_emulator")
        sections = declare_config_file(self, ("run", "link"))
        rollout = declare_int(
            self, "rollout", 0, 0, 1_000_000, "rollout index selecting the random stream"
        )
        link_names = declare_string_list(
            self, "links", ["cmd"], "names of the links to emulate (each has <name>.* parameters)"
        )
        record_topic = declare_string(
            self, "record_topic", LATENCY_TOPIC, "topic of the per-packet records"
        )
        self._max_queue = declare_int(
            self, "max_queue", 10_000, 1, 10_000_000, "packets in flight before new ones drop"
        )
        self._settle = declare_float(
            self,
            "sim_settle",
            0.002,
            0.0,
            1.0,
            "simulated time: wall time a packet waits, taking /clock updates, before its "
            "arrival is stamped (the update that released it is seen first) [s]",
        )
        self._realtime_priority = declare_int(
            self,
            "realtime_priority",
            0,
            0,
            99,
            "real time: SCHED_FIFO priority of the delivery thread (0: normal scheduling; "
            "needs CAP_SYS_NICE); with it the thread spins only the last 0.1 ms",
        )
        base_seed = RunConfig.from_dict(sections["run"], "run").seed
        config = LinkConfig.from_dict(sections["link"], "link")
        if not link_names:
            raise ConfigError("link_emulator.links", "must name at least one link")
        self._sim_time = use_sim_time(self)
        self._origin_ns = 0 if self._sim_time else self.get_clock().now().nanoseconds
        self._links: list[_Link] = []
        for index, name in enumerate(link_names):
            default_in, default_out, default_type = _LINK_DEFAULTS.get(
                name, (f"/wifi/{name}_tx", f"/wifi/{name}_rx", "")
            )
            link = _Link(
                index,
                name,
                declare_string(self, f"{name}.input_topic", default_in, "topic into the link"),
                declare_string(self, f"{name}.output_topic", default_out, "topic out of the link"),
                declare_string(
                    self,
                    f"{name}.message_type",
                    default_type,
                    "pkg/msg/Type carried; empty: taken from the graph",
                ),
            )
            reliability = declare_string(
                self,
                f"{name}.reliability",
                "best_effort",
                "QoS reliability of the link's output",
                RELIABILITY_CHOICES,
            )
            input_reliability = declare_string(
                self,
                f"{name}.input_reliability",
                "reliable",
                "QoS reliability of the link's input subscription",
                RELIABILITY_CHOICES,
            )
            depth = declare_int(self, f"{name}.depth", 10, 1, 10_000, "QoS history depth")
            link.enabled = bool(config.enabled)
            if link.enabled:
                # the batch loop's streams (wifi6_link_emulator.streams): a graph run
                # reproduces the batch rollout packet by packet
                link.scheduler = LinkScheduler(
                    config,
                    rollout_link_rng(base_seed, rollout, "link" if index == 0 else name),
                    contention_tables(config, base_seed),
                )
            self._links.append(link)
            link.output_qos = make_qos(reliability, depth)
            link.input_qos = make_qos(input_reliability, depth)
            if link.type_name:
                self._connect(link, link.type_name)
        self._record_publisher = self.create_publisher(
            Float64MultiArray, record_topic, qos_profile(LATENCY_QOS)
        )
        self._layout_dim = [
            MultiArrayDimension(
                label=",".join(PACKET_RECORD_FIELDS), size=len(PACKET_RECORD_FIELDS), stride=1
            )
        ]
        self._queue: list[_Delivery] = []
        self._lateness_ns: list[int] = []  # real time: publish instant - due time [ns]
        self._order = 0
        self._lock = threading.Condition()
        self._running = True
        self._thread: threading.Thread | None = None
        if any(not link.type_name for link in self._links):
            # a wall-clock timer: in simulated time no /clock may flow before we subscribe
            self._graph_timer = self.create_timer(
                0.2, self._resolve_types, clock=RosClock(clock_type=ClockType.STEADY_TIME)
            )
        self._sim_clock_ns = 0
        if self._sim_time:
            self._clock_sub = self.create_subscription(
                Clock, CLOCK_TOPIC, self._on_clock, qos_profile(CLOCK_QOS)
            )
        else:
            # The delivery thread shares the GIL with the executor; Python hands the
            # GIL over every 5 ms by default, which would be the delivery jitter.
            sys.setswitchinterval(_GIL_SWITCH_INTERVAL)
            self._thread = threading.Thread(target=self._deliver_loop, daemon=True)
            self._thread.start()
        summary = ", ".join(f"{k.name}: {k.input_topic} -> {k.output_topic}" for k in self._links)
        state = "enabled" if config.enabled else "ideal (disabled)"
        self.get_logger().info(f"ready; model {state}; {summary}")

    # -- set-up -------------------------------------------------------------------------
    def _connect(self, link: _Link, type_name: str) -> None:
        cls = message_class(type_name, field=f"link_emulator.{link.name}.message_type")
        link.type_name = type_name
        link.publisher = self.create_publisher(cls, link.output_topic, link.output_qos)
        link.subscription = self.create_subscription(
            cls,
            link.input_topic,
            lambda data, link=link: self._on_message(link, data),
            link.input_qos,
            raw=True,
        )

    def _resolve_types(self) -> None:
        topics = dict(self.get_topic_names_and_types())
        pending = [link for link in self._links if not link.type_name]
        for link in pending:
            types = topics.get(link.input_topic)
            if types:
                self._connect(link, types[0])
                self.get_logger().info(f"{link.name}: carrying {types[0]} (from the graph)")
        if all(link.type_name for link in self._links):
            self._graph_timer.cancel()

    # -- packets ----------------------------------------------------------------------
    def _on_message(self, link: _Link, data: bytes) -> None:
        if self._sim_time:
            # In simulated time the /clock update that released this packet may still
            # wait in our queue (or be a moment behind it on the wire): take every
            # pending /clock message for ``sim_settle`` wall seconds, then stamp.
            settle_end = time.monotonic() + self._settle
            self._drain_clock()
            while time.monotonic() < settle_end:
                time.sleep(0.0002)
                self._drain_clock()
            now_ns = max(self.get_clock().now().nanoseconds, self._sim_clock_ns)
        else:
            now_ns = self.get_clock().now().nanoseconds
        self._arrive(link, data, now_ns)

    def _drain_clock(self) -> None:
        """Take /clock updates that reached us but wait in the executor's queue."""
        while True:
            with self._clock_sub.handle:
                taken = self._clock_sub.handle.take_message(Clock, False)
            if taken is None:
                return
            self._on_clock(taken[0])

    def _arrive(self, link: _Link, data: bytes, now_ns: int) -> None:
        arrival = ns_to_seconds(now_ns - self._origin_ns)
        seq = link.seq
        link.seq += 1
        if link.scheduler is None:
            delivered, delay = True, 0.0
        else:
            outcome = link.scheduler.transmit(arrival)
            delivered, delay = bool(outcome.delivered), float(outcome.delay)
        if delivered and not math.isfinite(delay):
            delivered = False
        if delivered and len(self._queue) >= self._max_queue:
            delivered = False
        due_ns = now_ns + seconds_to_ns(delay) if delivered else now_ns
        self._publish_record(link, seq, now_ns, delay if delivered else math.nan, due_ns)
        if not delivered:
            link.dropped += 1
            return
        if due_ns <= now_ns:
            self._publish(link, data)
            return
        with self._lock:
            heapq.heappush(self._queue, _Delivery(due_ns, self._order, link, bytes(data)))
            self._order += 1
            self._lock.notify()

    def _publish_record(
        self, link: _Link, seq: int, arrival_ns: int, delay: float, due_ns: int
    ) -> None:
        record = Float64MultiArray()
        record.layout.dim = self._layout_dim
        dropped = not math.isfinite(delay)
        record.data = PacketRecord(
            link_index=link.index,
            seq=seq,
            arrival_time=ns_to_seconds(arrival_ns - self._origin_ns),
            delay=delay,
            dropped=dropped,
            delivery_time=math.nan if dropped else ns_to_seconds(due_ns - self._origin_ns),
            clock_origin=ns_to_seconds(self._origin_ns),
        ).to_data()
        self._record_publisher.publish(record)

    def _publish(self, link: _Link, data: bytes) -> None:
        link.publisher.publish(data)
        link.delivered += 1

    def _deliver_due(self, now_ns: int) -> None:
        while True:
            with self._lock:
                if not self._queue or self._queue[0].due_ns > now_ns:
                    return
                item = heapq.heappop(self._queue)
            if not self._sim_time and len(self._lateness_ns) < 1_000_000:
                # the delivery instant: the hand-over to DDS (the hop itself is transport)
                self._lateness_ns.append(time.time_ns() - item.due_ns)
            self._publish(item.link, item.data)

    def _on_clock(self, message: Clock) -> None:
        now_ns = stamp_to_ns(message.clock)
        self._sim_clock_ns = max(self._sim_clock_ns, now_ns)
        self._deliver_due(now_ns)

    def _deliver_loop(self) -> None:
        # Real time: the node's ROS clock is the system clock (time.time_ns), read here
        # directly because it is cheaper than Clock.now() in the final spin.
        spin_window = _SPIN_WINDOW_NS
        if self._realtime_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._realtime_priority))
                spin_window = _RT_SPIN_WINDOW_NS
            except (PermissionError, OSError) as error:
                self.get_logger().warning(f"realtime_priority not applied: {error}")
        while self._running:
            with self._lock:
                while self._running and not self._queue:
                    self._lock.wait(0.5)
                if not self._running:
                    return
                due_ns = self._queue[0].due_ns
                wait_ns = due_ns - time.time_ns()
                if wait_ns > spin_window:
                    # sleep most of it (woken early by a packet due sooner)
                    self._lock.wait(ns_to_seconds(wait_ns - spin_window))
                    continue
            while time.time_ns() < due_ns:
                pass
            self._deliver_due(time.time_ns())

    def destroy_node(self) -> None:
        """Stop the delivery thread, report the counters, destroy the node."""
        self._running = False
        with self._lock:
            self._lock.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._lateness_ns:
            series = list(self._lateness_ns)
            late = sorted(abs(v) for v in series)
            p50 = late[len(late) // 2] / 1e6
            p99 = late[min(len(late) - 1, int(0.99 * len(late)))] / 1e6
            fifth = max(1, len(series) // 5)
            # a growing lag: the last fifth's median lateness above the first fifth's
            trend = (sorted(series[-fifth:])[fifth // 2] - sorted(series[:fifth])[fifth // 2]) / 1e6
            print(
                f"[link_emulator] delivery lateness (hand-over to DDS - due) over "
                f"{len(late)} packets: P50 {p50:.3f} ms, P99 {p99:.3f} ms, "
                f"max {late[-1] / 1e6:.3f} ms, trend {trend:+.3f} ms",
                flush=True,
            )
        for link in self._links:
            print(
                f"[link_emulator] {link.name}: {link.seq} packets, {link.delivered} delivered, "
                f"{link.dropped} dropped, {len(self._queue)} in flight at exit",
                flush=True,
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi6_link_emulator link_emulator_node``."""
    run_node(LinkEmulatorNode, args)


if __name__ == "__main__":
    main()
