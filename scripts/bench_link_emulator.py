#!/usr/bin/env python3
"""Timing accuracy of the link emulator node in real time (``make bench``).

Starts ``link_emulator_node`` (the executable ``ros2 run`` starts) on the wall
clock with a link model, publishes ``std_msgs/Header`` packets through it at
10 Hz and at 1 kHz from this process, and compares, per delivered packet, the
time this process receives it with the intended delivery time the node
announced on ``/wifi/latency`` (``clock_origin + delivery_time``). The error
therefore includes the DDS hop from the node to the receiver and this
process's own executor latency; the ideal-link run (model disabled: zero delay,
immediate republish) measures that transport floor in the same conditions.

Figures: P50 / P99 / max of |actual - intended| [ms], and the lag trend at
1 kHz (median error of the last fifth minus the first fifth: a growing lag
would show here). Target: P99 <= 1 ms at 10 Hz; no growing lag at 1 kHz.

    python scripts/bench_link_emulator.py            # 30 s at 10 Hz, 10 s at 1 kHz
    python scripts/bench_link_emulator.py --quick    # 10 s and 3 s
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, Header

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
    p50_ms: float = float("nan")
    p99_ms: float = float("nan")
    max_ms: float = float("nan")
    mean_delay_ms: float = float("nan")
    cpu_percent: float = float("nan")  # the node's CPU time / wall time while sending [%]
    lag_trend_ms: float = float("nan")
    node_p50_ms: float = float("nan")
    node_p99_ms: float = float("nan")
    node_max_ms: float = float("nan")
    node_trend_ms: float = float("nan")
    receiver: bool = True  # measure at the receiver too (10 Hz only: Python cannot take 2 kHz)
    priority: int = 0  # realtime_priority of the node's delivery thread
    executor: str = "events"  # the node's rclpy executor (parameter executor)


def _config_file(directory: Path, model: str) -> Path:
    """The link node's configuration file: S2's sections (``ideal``: the link disabled)."""
    sections = node_sections(load_scenario("S2"))["link_emulator"]
    if model == "ideal":
        sections["link"]["enabled"] = False
    path = directory / f"link_{model}.yaml"
    path.write_text(yaml.safe_dump(sections))
    return path


def run_condition(condition: Condition, domain_id: int, directory: Path) -> Condition:
    """Start the node, send packets at the condition's rate, measure delivery errors."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "PYTHONUNBUFFERED": "1"}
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
    ]
    if condition.receiver:  # the node's input opens once its outputs have matched us
        command += ["-p", "cmd.wait_for_subscribers:=1", "-p", "wait_for_record_subscribers:=1"]
    log = directory / f"link_{condition.label}.log"
    process = start_process("link_emulator", command, env=env, log_path=log)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    received: dict[int, int] = {}
    intended: dict[int, int] = {}
    delays: list[float] = []
    records: list[int] = []
    try:
        deadline = time.monotonic() + 60.0
        while "ready;" not in process.log_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        node = Node("bench_link_emulator", context=context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

        def on_out(message: Header) -> None:
            received[int(message.frame_id)] = time.time_ns()

        def on_record(message: Float64MultiArray) -> None:
            record = PacketRecord.from_data(list(message.data))
            records.append(0 if record is None else record.seq)
            due_ns = None if record is None else record.delivery_ns()
            if record is not None and due_ns is not None:
                intended[record.seq] = due_ns
                delays.append(record.delay)

        if condition.receiver:
            node.create_subscription(Header, "/bench/out", on_out, qos)
            node.create_subscription(Float64MultiArray, LATENCY_TOPIC, on_record, qos)
        publisher = node.create_publisher(Header, "/bench/in", qos)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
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
        if condition.receiver:  # every record in, every delivered packet received
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and (
                len(records) < count or not set(intended) <= set(received)
            ):
                time.sleep(0.05)
        else:
            time.sleep(1.0)  # the packets still in flight leave (no figure waits on them)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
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
    condition.delivered = len(received)
    condition.matched = len(common)
    if errors.size:
        magnitude = np.abs(errors)
        condition.p50_ms = float(np.percentile(magnitude, 50))
        condition.p99_ms = float(np.percentile(magnitude, 99))
        condition.max_ms = float(np.max(magnitude))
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
    args = parser.parse_args(argv)
    slow, fast = (10.0, 3.0) if args.quick else (30.0, 10.0)
    conditions = [
        Condition("10 Hz, S2 link model", 10.0, slow, "model"),
        Condition("10 Hz, ideal link (transport floor)", 10.0, slow, "ideal"),
        Condition("1 kHz, S2 link model", 1000.0, fast, "model", receiver=False),
        Condition("10 Hz, S2 model, SCHED_FIFO 50", 10.0, slow, "model", priority=50),
        Condition(
            "1 kHz, S2 model, SCHED_FIFO 50", 1000.0, fast, "model", receiver=False, priority=50
        ),
        # the baseline of the same run: the node on rclpy's SingleThreadedExecutor
        Condition("10 Hz, S2 model, single executor", 10.0, slow, "model", executor="single"),
        Condition(
            "1 kHz, S2 model, single executor",
            1000.0,
            fast,
            "model",
            receiver=False,
            executor="single",
        ),
    ]
    with tempfile.TemporaryDirectory() as scratch:
        for condition in conditions:
            run_condition(condition, args.domain_id, Path(scratch))
    print("link emulator timing in real time, |actual - intended delivery time| [ms]")
    print("  node: the node's publish instant; receiver: arrival in this process (+ DDS hop)")
    print(
        f"{'condition':37s} {'sent':>5s} {'rx':>5s} | {'node P50':>8s} {'P99':>6s} "
        f"{'max':>6s} {'trend':>7s} | {'rx P50':>6s} {'P99':>6s} {'max':>6s} | {'CPU %':>5s}"
    )
    for c in conditions:
        print(
            f"{c.label:37s} {c.sent:5d} {c.matched:5d} | {c.node_p50_ms:8.3f} "
            f"{c.node_p99_ms:6.3f} {c.node_max_ms:6.3f} {c.node_trend_ms:+7.3f} | "
            f"{c.p50_ms:6.3f} {c.p99_ms:6.3f} {c.max_ms:6.3f} | {c.cpu_percent:5.1f}"
        )
    for slow_run, fast_run in ((conditions[0], conditions[2]), (conditions[3], conditions[4])):
        scheduling = "SCHED_FIFO 50" if slow_run.priority else "normal scheduling"
        verdict = "met" if slow_run.node_p99_ms <= 1.0 else "NOT met"
        print(
            f"{scheduling}: P99 at 10 Hz {slow_run.node_p99_ms:.3f} ms (target <= 1 ms: "
            f"{verdict}); lag trend at 1 kHz (median lateness, last fifth - first fifth) "
            f"{fast_run.node_trend_ms:+.3f} ms"
        )
    rx_verdict = "met" if conditions[0].p99_ms <= 1.0 else "NOT met"
    cpu_verdict = "met" if conditions[2].cpu_percent < 50.0 else "NOT met"
    print(
        f"receiver side: P99 at 10 Hz {conditions[0].p99_ms:.3f} ms (target <= 1 ms: "
        f"{rx_verdict}), transport floor P50 {conditions[1].p50_ms:.3f} ms; node CPU at "
        f"1 kHz {conditions[2].cpu_percent:.1f} % of a core (target < 50 %: {cpu_verdict})"
    )
    events, single = (conditions[0], conditions[2]), (conditions[5], conditions[6])
    cpu_ratio = events[1].cpu_percent / single[1].cpu_percent
    print(
        f"EventsExecutor / SingleThreadedExecutor (same run): receiver P99 at 10 Hz "
        f"{events[0].p99_ms / single[0].p99_ms:.2f} ({events[0].p99_ms:.3f} / "
        f"{single[0].p99_ms:.3f} ms), node P99 at 10 Hz {events[0].node_p99_ms:.3f} / "
        f"{single[0].node_p99_ms:.3f} ms, CPU at 1 kHz {cpu_ratio:.2f} "
        f"({events[1].cpu_percent:.1f} / {single[1].cpu_percent:.1f} %), lag trend at 1 kHz "
        f"{events[1].node_trend_ms:+.3f} / {single[1].node_trend_ms:+.3f} ms"
    )
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([asdict(c) for c in conditions], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
