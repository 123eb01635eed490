"""ROS 2 node ``link_emulator``: an emulated 802.11ax hop for any message type.

Each link takes messages from ``<link>.input_topic`` as serialized bytes (the type from
``<link>.message_type`` or, when empty, from the graph) and hands them to the
:class:`~wifi6_link_emulator.delay_line.DelayLine`, which asks the latency model for the
packet's fate at its actual arrival time on the node's clock (so the TWT phase
is the real one); the same bytes leave on ``<link>.output_topic`` at
``arrival + delay`` or are dropped; a PacketRecord (wire) per packet on ``record_topic``
(and per packet lost in the input's DDS history: ``INPUT_OVERFLOW``, see ``delay_line``).
The command link follows ``link_changes`` (:class:`~wifi6_link_emulator.schedule.ScheduledLink`)
and, with ``follow_twt_advice``, the controller's TWT advice on ``controller/status``.

Timing: with ``use_sim_time`` (:class:`~wifi6_link_emulator.ros_sim_input.SimTimeInput`) a packet
of a link in ``lockstep_links`` is stamped at the send instant the lockstep announces, and
deliveries happen in the ``/clock`` callback when the clock reaches them (deterministic).
Real time: inputs taken off the executor at their DDS reception (``ros_realtime``),
released by ``wall_clock``; ``executor`` (``scripts/bench_link_emulator.py``).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import Float64MultiArray

from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.delay_line import (
    DelayLine,
    Hop,
    HopConfig,
    LinkNodeConfig,
    Releaser,
    hop_defaults,
)
from wifi6_link_emulator.ros_realtime import ExecutorInputs, RawInputThread, Warmers
from wifi6_link_emulator.ros_sim_input import SimTimeInput
from wifi6_link_emulator.schedule import ScheduledLink, follow_advice, hop_schedulers
from wifi6_link_emulator.table_store import TableStore
from wifi6_link_emulator.warmup import WARM_WORKERS, warm_access_tables
from wifi_nmpc_common.ros_node import run_node
from wifi_nmpc_common.ros_params import declare_config_file, declare_section, use_sim_time
from wifi_nmpc_common.ros_types import (
    RecordBytes,
    make_qos,
    message_class,
    qos_profile,
    record_layout,
)
from wifi_nmpc_common.run import RunConfig
from wifi_nmpc_common.wire import LATENCY_QOS, STATUS_TOPIC


class LinkEmulatorNode(Node):
    """Carries messages over emulated 802.11ax links with model delays and losses."""

    def __init__(self) -> None:
        super().__init__("link_emulator")
        sections = declare_config_file(self, ("run", "link", "link_changes"))
        s = self.settings = declare_section(self, LinkNodeConfig)
        model = LinkConfig.from_dict(sections["link"], "link")
        self._sim_time = use_sim_time(self)
        self.executor_kind = s.executor  # run_node
        self._info = not self._sim_time or s.executor != "events"  # rclpy 7.1.5's: no info
        names = s.links  # the batch loop's streams: packet by packet the same
        self._hops = [declare_section(self, HopConfig, f"{n}.", hop_defaults(n)) for n in names]
        scenario_run = bool(self.get_parameter("config_file").value)  # not standalone defaults
        seed = RunConfig.of_node(sections["run"], draws=model.enabled and scenario_run).seed
        prebuild = s.warm_tables and not self._sim_time  # (from the cache's table store)
        store = TableStore.from_environment() if prebuild else None
        schedulers = hop_schedulers(model, sections["link_changes"], seed, s.rollout, names, store)
        warmed = warm_access_tables(schedulers, WARM_WORKERS) if prebuild else 0
        hops = [Hop(i, name, schedulers[i]) for i, name in enumerate(names)]
        self._origin_ns = 0 if self._sim_time else self.get_clock().now().nanoseconds
        line = DelayLine(hops, s.max_queue, self._origin_ns)
        self._cmd = hops[0].scheduler
        if s.follow_twt_advice and isinstance(self._cmd, ScheduledLink):
            self.create_subscription(DiagnosticArray, STATUS_TOPIC, self._on_status, 10)
        self._warmers = None if self._sim_time else Warmers(self)
        warm = None if self._warmers is None else self._warmers.warm
        self.releaser = Releaser(line, self._send, measure=not self._sim_time, warm=warm)
        self._outputs: list[Publisher | None] = [None] * len(hops)
        self._record_bytes = RecordBytes()
        self._types = [hop.message_type for hop in self._hops]
        records = (Float64MultiArray, s.record_topic, qos_profile(LATENCY_QOS))
        self._records = self.create_publisher(*records)
        self._layout = record_layout()
        self._closed: dict[int, type] = {}  # hop -> message class: input not open yet
        # simulated time: inputs on the executor, stamped at their announced send instants;
        # real time: taken off the executor at their DDS reception
        self._sim = SimTimeInput(self, s, self.releaser, self._arrive) if self._sim_time else None
        self._inputs: ExecutorInputs | RawInputThread = (
            ExecutorInputs(self, self._on_message, self._info)
            if self._sim_time
            else RawInputThread(self, self._arrive_now, s.realtime_priority)
        )
        steady = RosClock(clock_type=ClockType.STEADY_TIME)  # sim time: no /clock before us
        self._gate_timer = self.create_timer(0.02, self._open_inputs, clock=steady)
        for index, type_name in enumerate(self._types):
            if type_name:
                self._connect(index, type_name)
        if not all(self._types):
            self._graph_timer = self.create_timer(0.2, self._resolve_types, clock=steady)
        if not self._sim_time:
            self.releaser.start(s.realtime_priority, self.get_logger().warning, s.cpu_latency)
        hops_text = ", ".join(f"{h.input_topic} -> {h.output_topic}" for h in self._hops)
        state = ("enabled" if model.enabled else "ideal (disabled)") + f", {warmed} tables built"
        count = "" if self._info else "; input overflow not counted (EventsExecutor)"
        self.get_logger().info(f"ready; model {state}; {hops_text}; {self.executor_kind}{count}")

    def _on_status(self, message: DiagnosticArray) -> None:
        """The controller's TWT advice: renegotiate the command link's schedule."""
        named = {s.name: {kv.key: kv.value for kv in s.values} for s in message.status}
        now_ns, tolerance = self.get_clock().now().nanoseconds, self.settings.advice_tolerance
        with self.releaser.lock:  # the input thread calls the scheduler
            applied = follow_advice(self._cmd, named, now_ns, self._origin_ns, tolerance)
        if applied:
            self.get_logger().info(f"TWT renegotiated (interval, phase, duration): {applied}")

    def _connect(self, index: int, type_name: str) -> None:
        hop, name = self._hops[index], self.settings.links[index]
        cls = message_class(type_name, field=f"link_emulator.{name}.message_type")
        self._types[index] = type_name
        qos = make_qos(hop.reliability, hop.depth)
        self._outputs[index] = self.create_publisher(cls, hop.output_topic, qos)
        if self._warmers is not None:
            self._warmers.add(index, cls, name)
        self._closed[index] = cls
        self._open_inputs()

    def _open_inputs(self) -> None:
        """A hop's input opens once its output and the records matched ``wait_for_*subscribers``:
        nothing is lost to an unmatched subscriber, and a match of the input means heard outputs."""
        if self._records.get_subscription_count() < self.settings.wait_for_record_subscribers:
            return
        for index, cls in list(self._closed.items()):
            hop, output = self._hops[index], self._outputs[index]
            if output is None or output.get_subscription_count() < hop.wait_for_subscribers:
                continue
            del self._closed[index]
            qos = make_qos(hop.input_reliability, hop.depth)
            self._inputs.add(index, cls, hop.input_topic, qos)
            self.get_logger().info(f"{self.settings.links[index]}: input open, outputs matched")
        if not self._closed and all(self._types):
            self._gate_timer.cancel()

    def _resolve_types(self) -> None:
        topics = dict(self.get_topic_names_and_types())
        for index, hop in enumerate(self._hops):
            types = topics.get(self.resolve_topic_name(hop.input_topic))  # resolved
            if not self._types[index] and types:
                self._connect(index, types[0])
                self.get_logger().info(f"{self.settings.links[index]}: carrying {types[0]}")
        if all(self._types):
            self._graph_timer.cancel()

    def _on_message(self, index: int, data: bytes, info: dict[str, int]) -> None:
        """Simulated time (:class:`ExecutorInputs`): stamped at its send instant (or the clock)."""
        assert self._sim is not None
        self._sim.on_message(index, data, info.get("publication_sequence_number"))

    def _arrive(self, index: int, data: bytes, now_ns: int, sender_seq: int | None) -> None:
        """The packet enters the delay line at ``now_ns`` [ns]: its record; now or later out."""
        arrival = self.releaser.arrive(index, data, now_ns, sender_seq)
        for each in (*arrival.overflow, arrival.record):
            self._records.publish(Float64MultiArray(layout=self._layout, data=each.to_data()))
        if arrival.send_now:
            self._send(index, data)

    def _arrive_now(self, index: int, data: bytes, now_ns: int, sender_seq: int | None) -> None:
        """Real time: as :meth:`_arrive`, but a packet leaving at once goes before its records."""
        arrival = self.releaser.arrive(index, data, now_ns, sender_seq)
        if arrival.send_now:
            self._send(index, data)
        for each in (*arrival.overflow, arrival.record):
            self._records.publish(self._record_bytes.encode(each.to_data()))

    def _send(self, index: int, payload: bytes) -> None:
        output = self._outputs[index]
        assert output is not None, "a hop sends only once its type is known"
        output.publish(payload)

    def destroy_node(self) -> None:
        """Stop the input and release threads, report the counters, destroy the node."""
        self._inputs.stop()
        for line in self.releaser.stop() + (self._sim.summary() if self._sim else []):
            print(f"[link_emulator] {line}", flush=True)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi6_link_emulator link_emulator_node``."""
    run_node(LinkEmulatorNode, args)


if __name__ == "__main__":
    main()
