#!/usr/bin/env python3
"""Timing accuracy of the link emulator node in real time (``make bench``).

Starts ``link_emulator_node`` (the executable ``ros2 run`` starts) on the wall
clock with a link model, publishes ``std_msgs/Header`` packets through it at
10 Hz and at 1 kHz from this process, and compares, per delivered packet, the
time this process receives it with the intended delivery time the node
announced on ``/wifi/latency`` (``clock_origin + delivery_time``). This
process receives both topics as the link does (``ros_realtime.RawInputThread``:
raw bytes with their message info, on a thread of its own, no executor) at two
instants: **rx DDS**, when Fast DDS received the sample in this process (the
info's ``received_timestamp``: the node's lateness plus the DDS hop), and **rx
take**, when the receiving Python thread woke and took it (plus this process's
own wake-up, which a receiver written in C++ or on a busy core would not pay).
The ideal-link run (model disabled: zero delay, immediate republish) measures
the transport floor in the same conditions.

Figures: P50 / P99 / max of |actual - intended| [ms], and the lag trend at
1 kHz (median error of the last fifth minus the first fifth: a growing lag
would show here). Targets: receiver-side P99 <= 1 ms at 10 Hz; at 1 kHz the
node under 50 % of a core and no growing lag. Every condition warms the access tables
first (``warm_tables``; ``--cold-tables``: not at 10 Hz, the node's default, where a
table built during the run stalls its packet ~0.1 s); the last two hold a PM QoS
request for polling idle CPUs (``cpu_latency`` 0: ``wall_clock.request_cpu_latency``).

    python scripts/bench_link_emulator.py            # 30 s at 10 Hz, 10 s at 1 kHz
    python scripts/bench_link_emulator.py --quick    # 10 s and 3 s
    python scripts/bench_link_emulator.py --only "ideal;1 kHz, S2 link"   # some rows
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, Header

from wifi6_link_emulator.ros_realtime import RawInputThread
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.params import node_sections
from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.processes import start_process, stop_process
from wifi_nmpc_common.wire import LATENCY_TOPIC, PacketRecord


@dataclass
class Condition:
    """One benchmark condition and its figures."""

    label: str
    rate_hz: float
    duration: float
    model: str
    sent: int = 0
    delivered: int = 0
    matched: int = 0
    p50_ms: float = float("nan")  # rx DDS: the reception instant in this process
    p99_ms: float = float("nan")
    max_ms: float = float("nan")
    take_p50_ms: float = float("nan")  # rx take: the receiving thread took it
    take_p99_ms: float = float("nan")
    mean_delay_ms: float = float("nan")
    cpu_percent: float = float("nan")  # the node's CPU time / wall time while sending [%]
    cpu_us_per_packet: float = float("nan")  # the node's CPU time per packet sent, to the end [us]
    lag_trend_ms: float = float("nan")
    node_p50_ms: float = float("nan")
    node_p99_ms: float = float("nan")
    node_max_ms: float = float("nan")
    node_trend_ms: float = float("nan")
    priority: int = 0  # realtime_priority of the node's delivery thread
    executor: str = "single"  # the node's rclpy executor (parameter executor; its default)
    warm: bool = True  # warm_tables: the access tables built before the inputs open
    cpu_latency: int = -1  # the node's PM QoS CPU wake-up latency request [us] (-1: none)
    worst: str = ""  # the packets of the three largest rx DDS errors: "index:error [ms]"


def _config_file(directory: Path, model: str) -> Path:
    """The link node's configuration file: S2's sections (``ideal``: the link disabled)."""
    sections = node_sections(load_scenario("S2"))["link_emulator"]
    if model == "ideal":
        sections["link"]["enabled"] = False
    path = directory / f"link_{model}.yaml"
    path.write_text(yaml.safe_dump(sections))
    return path


def run_condition(
    condition: Condition, domain_id: int, directory: Path, node_src: Path | None = None
) -> Condition:
    """Start the node, send packets at the condition's rate, measure delivery errors.

    ``node_src``: a source tree whose ``src/*`` packages the node runs (PYTHONPATH).
    """
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "PYTHONUNBUFFERED": "1"}
    if node_src is not None:
        paths = [str(p) for p in sorted((node_src / "src").iterdir()) if p.is_dir()]
        env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    command = [
        str(find_executable("wifi6_link_emulator", "link_emulator_node")),
        "--ros-args",
        "-p",
        f"config_file:={_config_file(directory, condition.model)}",
        "-p",
        "cmd.input_topic:=/bench/in",
        "-p",
        "cmd.output_topic:=/bench/out",
        "-p",
        "cmd.message_type:=std_msgs/msg/Header",
        "-p",
        "cmd.reliability:=reliable",
        "-p",
        "cmd.depth:=1000",
        "-p",
        f"realtime_priority:={condition.priority}",
        "-p",
        f"executor:={condition.executor}",
        "-p",
        f"warm_tables:={str(condition.warm).lower()}",
        "-p",
        f"cpu_latency:={condition.cpu_latency}",  # a node before it ignores it
        # the node's input opens once its outputs have matched us
        "-p",
        "cmd.wait_for_subscribers:=1",
        "-p",
        "wait_for_record_subscribers:=1",
    ]
    log = directory / f"link_{condition.label}.log"
    process = start_process("link_emulator", command, env=env, log_path=log)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    received: dict[int, int] = {}  # seq -> DDS reception instant [ns]
    taken: dict[int, int] = {}  # seq -> when the receiving thread took it [ns]
    intended: dict[int, int] = {}
    delays: list[float] = []
    records: list[int] = []
    try:
        deadline = time.monotonic() + 60.0
        while "ready;" not in process.log_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        node = Node("bench_link_emulator", context=context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

        def on_message(index: int, data: bytes, received_ns: int, _seq: int | None) -> None:
            if index == 0:  # /bench/out: the packet's index is in its frame_id
                seq = int(deserialize_message(data, Header).frame_id)
                received[seq], taken[seq] = received_ns, time.time_ns()
                return
            message = deserialize_message(data, Float64MultiArray)
            record = PacketRecord.from_data(list(message.data))
            records.append(0 if record is None else record.seq)
            due_ns = None if record is None else record.delivery_ns()
            if record is not None and due_ns is not None:
                intended[record.seq] = due_ns
                delays.append(record.delay)

        receiver = RawInputThread(node, on_message)  # no executor in this process
        receiver.add(0, Header, "/bench/out", qos)
        receiver.add(1, Float64MultiArray, LATENCY_TOPIC, qos)
        publisher = node.create_publisher(Header, "/bench/in", qos)
        # the node's input matched us; with a receiver it opened only once its output
        # and record publishers had matched our subscriptions (no packet lost to us)
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        period = 1.0 / condition.rate_hz
        count = round(condition.duration * condition.rate_hz)
        cpu_start = _cpu_seconds(process.popen.pid)
        start = time.monotonic()
        for index in range(count):
            target = start + index * period
            pause = target - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            message = Header()
            message.frame_id = str(index)
            publisher.publish(message)
        condition.sent = count
        condition.cpu_percent = (
            100.0 * (_cpu_seconds(process.popen.pid) - cpu_start) / (time.monotonic() - start)
        )
        deadline = time.monotonic() + 10.0  # every record in, every delivered packet received
        while time.monotonic() < deadline and (
            len(records) < count or not set(intended) <= set(received)
        ):
            time.sleep(0.05)
        condition.cpu_us_per_packet = 1e6 * (_cpu_seconds(process.popen.pid) - cpu_start) / count
        receiver.stop()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        stop_process(process)
    found = re.search(
        r"lateness .* P50 ([0-9.]+) ms, P99 ([0-9.]+) ms, max ([0-9.]+) ms, "
        r"trend ([-+0-9.]+) ms",
        process.log_text(),
    )
    if found:
        (
            condition.node_p50_ms,
            condition.node_p99_ms,
            condition.node_max_ms,
            condition.node_trend_ms,
        ) = (float(v) for v in found.groups())
    common = sorted(set(received) & set(intended))
    errors = np.array([(received[i] - intended[i]) / 1e6 for i in common])  # [ms]
    take_errors = np.array([(taken[i] - intended[i]) / 1e6 for i in common])  # [ms]
    condition.delivered = len(received)
    condition.matched = len(common)
    if errors.size:
        magnitude = np.abs(errors)
        condition.p50_ms = float(np.percentile(magnitude, 50))
        condition.p99_ms = float(np.percentile(magnitude, 99))
        condition.max_ms = float(np.max(magnitude))
        condition.take_p50_ms = float(np.percentile(np.abs(take_errors), 50))
        condition.take_p99_ms = float(np.percentile(np.abs(take_errors), 99))
        order = np.argsort(magnitude)[::-1][:3]
        condition.worst = " ".join(f"{common[i]}:{magnitude[i]:.2f}" for i in order)
        fifth = max(1, errors.size // 5)
        condition.lag_trend_ms = float(np.median(errors[-fifth:]) - np.median(errors[:fifth]))
    if delays:
        condition.mean_delay_ms = float(1e3 * np.mean(delays))
    return condition


def _cpu_seconds(pid: int) -> float:
    """CPU time (user + system) [s] of process ``pid`` so far, from /proc."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    """Run the conditions and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (10 s and 3 s)")
    default_domain = int(os.environ.get("ROS_DOMAIN_ID", 190 + os.getpid() % 30))
    parser.add_argument("--domain-id", type=int, default=default_domain)
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument(
        "--node-src",
        type=Path,
        default=None,
        help="run the node from this source tree's src/* (a before/after comparison)",
    )
    parser.add_argument(
        "--only",
        default="",
        help="run only the conditions whose label contains one of these ';'-separated texts "
        "(no verdicts)",
    )
    parser.add_argument(
        "--cold-tables",
        action="store_true",
        help="10 Hz rows without warm_tables (the node's default; a table built during the "
        "run stalls its packet ~0.1 s)",
    )
    args = parser.parse_args(argv)
    slow, fast = (10.0, 3.0) if args.quick else (30.0, 10.0)
    conditions = [
        Condition("10 Hz, S2 link model", 10.0, slow, "model"),
        Condition("10 Hz, ideal link (transport floor)", 10.0, slow, "ideal"),
        Condition("1 kHz, S2 link model", 1000.0, fast, "model"),
        Condition("10 Hz, S2 model, SCHED_FIFO 50", 10.0, slow, "model", priority=50),
        Condition("1 kHz, S2 model, SCHED_FIFO 50", 1000.0, fast, "model", priority=50),
        # the same node on rclpy's EventsExecutor (its inputs are off the executor either way)
        Condition("10 Hz, S2 model, events executor", 10.0, slow, "model", executor="events"),
        Condition("1 kHz, S2 model, events executor", 1000.0, fast, "model", executor="events"),
        # idle CPUs poll instead of halting while the node runs (cpu_latency 0, wall_clock)
        Condition(
            "10 Hz, S2 model, FIFO 50, idle poll", 10.0, slow, "model", priority=50, cpu_latency=0
        ),
        Condition("10 Hz, ideal link, idle poll", 10.0, slow, "ideal", cpu_latency=0),
    ]
    if args.only:
        wanted = [text.strip() for text in args.only.split(";")]
        conditions = [c for c in conditions if any(text in c.label for text in wanted)]
    if args.cold_tables:
        for c in conditions:
            c.warm = c.rate_hz > 100.0
    with tempfile.TemporaryDirectory() as scratch:
        for condition in conditions:
            run_condition(condition, args.domain_id, Path(scratch), args.node_src)
    print("link emulator timing in real time, |actual - intended delivery time| [ms]")
    print(
        "  node: the node's hand-over to DDS; rx DDS: reception in this process (DDS hop "
        "included); rx take: this process's thread took it"
    )
    print(
        f"{'condition':37s} {'sent':>5s} {'rx':>5s} | {'node P50':>8s} {'P99':>6s} "
        f"{'max':>6s} {'trend':>7s} | {'DDS P50':>7s} {'P99':>6s} {'max':>6s} {'trend':>7s} | "
        f"{'take P50':>8s} {'P99':>6s} | {'CPU %':>5s} {'us/pkt':>6s}"
    )
    for c in conditions:
        print(
            f"{c.label:37s} {c.sent:5d} {c.matched:5d} | {c.node_p50_ms:8.3f} "
            f"{c.node_p99_ms:6.3f} {c.node_max_ms:6.3f} {c.node_trend_ms:+7.3f} | "
            f"{c.p50_ms:7.3f} {c.p99_ms:6.3f} {c.max_ms:6.3f} {c.lag_trend_ms:+7.3f} | "
            f"{c.take_p50_ms:8.3f} {c.take_p99_ms:6.3f} | {c.cpu_percent:5.1f} "
            f"{c.cpu_us_per_packet:6.0f}"
        )

    if args.only:
        print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        _write_json(args.json, conditions)
        return 0

    def verdict(met: bool) -> str:
        return "met" if met else "NOT met"

    for slow_run, fast_run in ((conditions[0], conditions[2]), (conditions[3], conditions[4])):
        scheduling = "SCHED_FIFO 50" if slow_run.priority else "normal scheduling"
        print(
            f"{scheduling}: node P99 at 10 Hz {slow_run.node_p99_ms:.3f} ms (target <= 1 ms: "
            f"{verdict(slow_run.node_p99_ms <= 1.0)}); lag trend at 1 kHz (median lateness, "
            f"last fifth - first fifth) node {fast_run.node_trend_ms:+.3f} ms, "
            f"rx {fast_run.lag_trend_ms:+.3f} ms"
        )
    model, ideal, kilo, fifo = conditions[0], conditions[1], conditions[2], conditions[3]
    print(
        f"receiver side: P99 at 10 Hz {model.p99_ms:.3f} ms at the DDS reception (target "
        f"<= 1 ms: {verdict(model.p99_ms <= 1.0)}), {model.take_p99_ms:.3f} ms at the take "
        f"({verdict(model.take_p99_ms <= 1.0)}); with SCHED_FIFO 50 (orchestrate's real-time "
        f"setting) {fifo.p99_ms:.3f} ms ({verdict(fifo.p99_ms <= 1.0)}); transport floor P50 "
        f"{ideal.p50_ms:.3f} ms (take {ideal.take_p50_ms:.3f} ms)"
    )
    poll, poll_ideal = conditions[7], conditions[8]
    print(
        f"idle CPUs polling (cpu_latency 0, SCHED_FIFO 50): receiver P99 at 10 Hz "
        f"{poll.p99_ms:.3f} ms at the DDS reception (target <= 1 ms: "
        f"{verdict(poll.p99_ms <= 1.0)}), P50 {poll.p50_ms:.3f} against {fifo.p50_ms:.3f} ms "
        f"without ({poll.p50_ms / fifo.p50_ms:.2f}x, same run); transport floor P50 "
        f"{poll_ideal.p50_ms:.3f} against {ideal.p50_ms:.3f} ms "
        f"({poll_ideal.p50_ms / ideal.p50_ms:.2f}x)"
    )
    no_lag = abs(kilo.node_trend_ms) < 1.0 and abs(kilo.lag_trend_ms) < 1.0
    print(
        f"1 kHz: node CPU {kilo.cpu_percent:.1f} % of a core (target < 50 %: "
        f"{verdict(kilo.cpu_percent < 50.0)}; {kilo.cpu_us_per_packet:.0f} us per packet, "
        f"incl. the drain after sending); {kilo.matched} of {kilo.sent} received; lateness "
        f"P99 node {kilo.node_p99_ms:.3f} / rx {kilo.p99_ms:.3f} ms, trend node "
        f"{kilo.node_trend_ms:+.3f} / rx {kilo.lag_trend_ms:+.3f} ms (no growing lag, "
        f"|trend| < 1 ms at both: {verdict(no_lag)})"
    )
    events, single = (conditions[5], conditions[6]), (conditions[0], conditions[2])
    print(
        f"EventsExecutor / SingleThreadedExecutor (same run): receiver P99 at 10 Hz "
        f"{events[0].p99_ms / single[0].p99_ms:.2f} ({events[0].p99_ms:.3f} / "
        f"{single[0].p99_ms:.3f} ms), CPU at 1 kHz "
        f"{events[1].cpu_percent / single[1].cpu_percent:.2f} ({events[1].cpu_percent:.1f} / "
        f"{single[1].cpu_percent:.1f} %)"
    )
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    _write_json(args.json, conditions)
    return 0


def _write_json(path: Path | None, conditions: list[Condition]) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps([asdict(c) for c in conditions], indent=2))


if __name__ == "__main__":
    sys.exit(main())
