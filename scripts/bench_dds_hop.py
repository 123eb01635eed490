#!/usr/bin/env python3
"""The bare DDS hop between two rclpy processes, no link emulator (``make bench``).

The floor under ``bench_link_emulator.py``'s receiver-side figure: this process
publishes ``std_msgs/Header`` messages (the index in ``frame_id``) at a rate;
a child process takes them as the link and the bench's receiver do
(``ros_realtime.RawInputThread``: a wait set of its own, serialized bytes with
their message info, no executor) and splits each message's latency [us] into:

* **call**: the sender's ``publish()`` call, whole;
* **to writer**: the instant before ``publish()`` -> the sample's ``source_timestamp``
  (Fast DDS's writer stamps it: rclpy (with ``message``: its conversion and
  serialization), rcl and the rmw before it);
* **transport**: ``source_timestamp`` -> ``received_timestamp`` (the rest of the
  writer, the transport, the receiver's Fast DDS listener thread waking);
* **take**: ``received_timestamp`` -> the receiving Python thread took it;
* **hop**: the instant before ``publish()`` -> ``received_timestamp`` (what the emulator bench's
  ``rx DDS`` adds to the node's own lateness).

Modes, in the same run: ``message`` (a message object: rclpy converts and
serializes it), ``serialized`` (the bytes, as the link emulator sends), and
``warm`` (serialized, after a warm-up publish 1 ms before on a hidden topic no one
subscribes to, as the link's release thread does after idle: ``delay_line.Releaser``).
``--transports`` runs them with the shipped Fast DDS profile
(``fastdds_loopback.xml``: UDP on 127.0.0.1 and shared memory) and with variants of
it: shared memory only, UDP only.

    python scripts/bench_dds_hop.py                 # 10 Hz x 300 and 1 kHz x 3000
    python scripts/bench_dds_hop.py --quick         # 10 Hz x 50 and 1 kHz x 500
    python scripts/bench_dds_hop.py --transports    # the same per transport profile
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.type_support import check_is_valid_msg_type
from std_msgs.msg import Header

TOPIC, WARM_TOPIC = "/bench_hop/data", "/bench_hop/_warmup"
WARM_LEAD = 0.001  # [s] the warm-up publish before the send (delay_line.WARM_LEAD_NS)
MODES = ("message", "serialized", "warm")
SHIPPED_PROFILE = Path(__file__).resolve().parents[1] / (
    "src/wifi_nmpc_common/config/fastdds_loopback.xml"
)
BOTH = (
    "<transport_id>wifi_nmpc_udp_loopback</transport_id>\n"
    "          <transport_id>wifi_nmpc_shm</transport_id>"
)


def _qos() -> QoSProfile:
    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def receive(count: int, timeout: float) -> list[list[int]]:
    """The child: take ``count`` messages; per message [index, source, received, taken] [ns].

    The take path of ``ros_realtime.RawInputThread`` (a subscription no executor spins,
    a wait set of its own, serialized bytes with the message info), with the info's
    ``source_timestamp`` kept as well.
    """
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_hop_rx", context=context)
    check_is_valid_msg_type(Header)
    with node.handle:
        subscription = _rclpy.Subscription(node.handle, Header, TOPIC, _qos().get_c_qos_profile())
    wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)
    rows: list[list[int]] = []
    deadline = time.monotonic() + timeout
    while len(rows) < count and time.monotonic() < deadline:
        wait_set.clear_entities()
        wait_set.add_subscription(subscription)
        wait_set.wait(200_000_000)
        while (taken := subscription.take_message(Header, True)) is not None:
            data, info = taken
            now = time.time_ns()
            index = int(deserialize_message(data, Header).frame_id)
            rows.append(
                [index, int(info["source_timestamp"]), int(info["received_timestamp"]), now]
            )
    subscription.destroy_when_not_in_use()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return rows


def send(rate: float, count: int, mode: str, env: dict[str, str]) -> dict[str, float]:
    """Publish ``count`` messages at ``rate`` [Hz] in ``mode`` to a child; the figures [us]."""
    child = subprocess.Popen(
        [sys.executable, __file__, "--role", "receive", "--count", str(count)],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    context = Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    calls: list[int] = []
    sent = np.zeros(count, dtype=np.int64)  # the instant before each publish() [ns]
    try:
        node = Node("bench_hop_tx", context=context)
        publisher = node.create_publisher(Header, TOPIC, _qos())
        warmer = node.create_publisher(Header, WARM_TOPIC, _qos())
        empty = serialize_message(Header())
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # the reader's side of the match
        start = time.monotonic() + 0.1
        for index in range(count):
            due = start + index / rate
            if mode == "warm":
                _sleep_until(due - WARM_LEAD)
                warmer.publish(empty)
            _sleep_until(due)
            message = Header(frame_id=str(index))
            payload = message if mode == "message" else serialize_message(message)
            sent[index] = time.time_ns()
            publisher.publish(payload)
            calls.append(time.time_ns() - sent[index])
        out, _ = child.communicate(timeout=60.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if child.poll() is None:
            child.kill()
    rows = np.array(json.loads(out or "[]"), dtype=np.int64).reshape(-1, 4)
    figures = {"received": float(len(rows)), "sent": float(count)}
    figures.update(_percentiles("call", np.array(calls, dtype=np.float64) / 1e3))
    if len(rows):
        got, source, received, taken = rows.T
        figures.update(_percentiles("to writer", (source - sent[got]) / 1e3))
        figures.update(_percentiles("transport", (received - source) / 1e3))
        figures.update(_percentiles("take", (taken - received) / 1e3))
        figures.update(_percentiles("hop", (received - sent[got]) / 1e3))
    return figures


def _sleep_until(instant: float) -> None:
    pause = instant - time.monotonic()
    if pause > 0:
        time.sleep(pause)


def _percentiles(name: str, values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {f"{name} P50": float("nan"), f"{name} P99": float("nan")}
    return {
        f"{name} P50": float(np.percentile(values, 50)),
        f"{name} P99": float(np.percentile(values, 99)),
    }


def _profiles(directory: Path, variants: bool) -> dict[str, Path]:
    """The shipped profile and, with ``variants``, its shared-memory-only and UDP-only forms."""
    profiles = {"loopback + shm (shipped)": SHIPPED_PROFILE}
    if variants:
        text = SHIPPED_PROFILE.read_text()
        assert BOTH in text, "the shipped profile's transports changed"
        for label, keep in (("shm only", "wifi_nmpc_shm"), ("udp only", "wifi_nmpc_udp_loopback")):
            path = directory / f"{keep}.xml"
            path.write_text(text.replace(BOTH, f"<transport_id>{keep}</transport_id>"))
            profiles[label] = path
    return profiles


def main(argv: list[str] | None = None) -> int:
    """Run the hop in each mode, rate (and transport profile) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="50 and 500 messages")
    parser.add_argument("--transports", action="store_true", help="also shm only, udp only")
    parser.add_argument("--domain-id", type=int, default=160 + os.getpid() % 30)
    parser.add_argument("--role", choices=("send", "receive"), default="send")
    parser.add_argument("--count", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "receive":
        print(json.dumps(receive(args.count, timeout=120.0)))
        return 0
    slow, fast = (50, 500) if args.quick else (300, 3000)
    print("bare DDS hop between two rclpy processes (no emulator), latency [us] P50 / P99")
    header = f"{'profile':26s} {'rate':>7s} {'mode':10s} {'rx':>9s}"
    parts = ("call", "to writer", "transport", "take", "hop")
    print(header + "".join(f" | {p:>15s}" for p in parts))
    results: dict[tuple[str, float, str], dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as scratch:
        for label, profile in _profiles(Path(scratch), args.transports).items():
            env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain_id)}
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(
                profile
            )
            for rate, count in ((10.0, slow), (1000.0, fast)):
                for mode in MODES:
                    f = send(rate, count, mode, env)
                    results[(label, rate, mode)] = f
                    got = f"{f['received']:.0f}/{f['sent']:.0f}"
                    cells = "".join(
                        f" | {f.get(p + ' P50', float('nan')):7.0f} "
                        f"{f.get(p + ' P99', float('nan')):7.0f}"
                        for p in parts
                    )
                    print(f"{label:26s} {rate:5.0f}Hz {mode:10s} {got:>9s}{cells}", flush=True)
    shipped = "loopback + shm (shipped)"
    cold, warm = results[(shipped, 10.0, "serialized")], results[(shipped, 10.0, "warm")]
    hot = results[(shipped, 1000.0, "serialized")]
    print(
        f"hop P50 at 10 Hz / at 1 kHz (same run, serialized): {cold['hop P50']:.0f} / "
        f"{hot['hop P50']:.0f} us = {cold['hop P50'] / hot['hop P50']:.2f}x (the cost of idle); "
        f"with the warm-up at 10 Hz: {warm['hop P50']:.0f} us "
        f"({warm['hop P50'] / cold['hop P50']:.2f}x), P99 {warm['hop P99']:.0f} against "
        f"{cold['hop P99']:.0f} us"
    )
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
