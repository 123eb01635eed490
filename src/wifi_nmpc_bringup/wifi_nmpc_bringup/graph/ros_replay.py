"""``replay``: republish a bag's topics at real or scaled speed (what ``ros2 bag play`` does).

::

    replay results/graph/S2_sim_.../bag                       # recorded speed
    replay <bag> --rate 4 --topics /odom /reference_path      # 4x, two topics
    replay <bag> --exclude /cmd_vel /clock --clock 100        # own /clock from bag time at 100 Hz
    replay <bag> --subscribers 2 --delay 30      # play once each topic has 2 matched subscribers

Each topic is published with its recorded type and the QoS its publishers
offered (reliability, durability, depth), as serialized CDR bytes, so any
message type plays back unchanged. Message ``i`` leaves at
``start + (t_i - t_first) / rate`` on the wall clock. ``--clock HZ`` publishes
the bag's time on ``/clock`` (scaled with ``rate``) and skips a recorded
``/clock``, so nodes started with ``use_sim_time:=true`` run on recorded time.
Playing starts ``--delay`` seconds after the publishers are made, or, with
``--subscribers N``, as soon as every publisher has matched N subscriptions
(refused after ``--delay`` seconds): a message published before a
subscription is matched never reaches it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from wifi_nmpc_bringup.bags.bagfile import read_raw
from wifi_nmpc_common import cli
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError
from wifi_nmpc_common.ros_types import (
    make_qos,
    message_class,
    qos_from_dict,
    qos_profile,
    time_msg,
)
from wifi_nmpc_common.wire import CLOCK_TOPIC, QosSpec, ns_to_seconds, seconds_to_ns

_ACK_TIMEOUT = 2.0  # [s] longest wait for the subscribers' acknowledgements at the end


@dataclass(frozen=True)
class ReplayResult:
    """What a replay published."""

    messages: int
    topics: int
    bag_duration: float  # [s] span of the replayed messages in bag time
    wall_time: float  # [s]
    max_lateness: float  # [s] largest (actual - planned) publish time


def _qos_for(profiles: list[dict[str, object]]) -> QoSProfile:
    if not profiles:
        return make_qos("reliable", 10)
    qos = qos_from_dict(profiles[0])
    qos.depth = max(qos.depth, 10)
    return qos


def replay_bag(
    path: Path,
    rate: float = 1.0,
    topics: Sequence[str] | None = None,
    exclude: Sequence[str] = (),
    clock_hz: float = 0.0,
    delay: float = 1.0,
    on_message: Callable[[str, int], None] | None = None,
    subscribers: int = 0,
) -> ReplayResult:
    """Republish bag ``path``; see the module docstring.

    Args:
        rate: speed factor (> 0), 1 = as recorded.
        topics: only these topics (all when None).
        exclude: never these topics.
        clock_hz: publish bag time on ``/clock`` at this rate [Hz] (0: no).
        delay: wall time between creating the publishers and the first message [s]
            (discovery); with ``subscribers`` the longest such wait.
        subscribers: start as soon as every publisher has matched this many
            subscriptions (a message published before a subscription is matched
            never reaches it); 0: after ``delay``.

    Raises:
        WifiNmpcError: bad arguments, or fewer than ``subscribers`` matched after ``delay``.
    """
    if not rate > 0.0:
        raise WifiNmpcError(f"rate must be in (0, inf), got {rate}")
    if clock_hz < 0.0:
        raise WifiNmpcError(f"clock must be in [0, inf) Hz, got {clock_hz}")
    if subscribers < 0:
        raise WifiNmpcError(f"subscribers must be in [0, inf), got {subscribers}")
    infos, messages = read_raw(Path(path))
    wanted = set(topics) if topics else None
    skipped = set(exclude) | ({CLOCK_TOPIC} if clock_hz > 0.0 else set())
    selected = [i for i in infos if (wanted is None or i.name in wanted) and i.name not in skipped]
    names = {i.name for i in selected}
    messages = [m for m in messages if m[0] in names]
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("replay", context=context)
        publishers = {
            i.name: node.create_publisher(
                message_class(i.msgtype, field=f"type of {i.name}"),
                i.name,
                _qos_for(i.offered_qos_profiles),
            )
            for i in selected
        }
        clock_pub = (
            node.create_publisher(Clock, CLOCK_TOPIC, qos_profile(QosSpec()))
            if clock_hz > 0.0
            else None
        )
        everyone = [*publishers.values(), *([clock_pub] if clock_pub is not None else [])]
        _wait_for_subscribers(everyone, subscribers, delay)
        if not messages:
            return ReplayResult(0, len(selected), 0.0, 0.0, 0.0)
        first = messages[0][1]
        start = time.monotonic()
        next_clock = start
        lateness = 0.0
        for topic, stamp, data in messages:
            planned = start + ns_to_seconds(stamp - first) / rate
            while True:
                now = time.monotonic()
                if clock_pub is not None and now >= next_clock:
                    bag_ns = first + seconds_to_ns((now - start) * rate)
                    clock = Clock()
                    clock.clock = time_msg(bag_ns)
                    clock_pub.publish(clock)
                    next_clock += 1.0 / clock_hz
                if now >= planned:
                    break
                wake = planned if clock_pub is None else min(planned, next_clock)
                time.sleep(max(0.0, min(wake - now, 0.05)))
            publishers[topic].publish(data)
            lateness = max(lateness, time.monotonic() - planned)
            if on_message is not None:
                on_message(topic, stamp)
        wall = time.monotonic() - start
        # A reliable writer destroyed right after its last publish can take the last
        # samples with it (not yet acknowledged): wait for the acknowledgements first.
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT))
        node.destroy_node()
        return ReplayResult(
            messages=len(messages),
            topics=len(selected),
            bag_duration=ns_to_seconds(messages[-1][1] - first),
            wall_time=wall,
            max_lateness=lateness,
        )
    finally:
        rclpy.try_shutdown(context=context)


def _wait_for_subscribers(publishers: Sequence[Publisher], count: int, timeout: float) -> None:
    """Wait until each publisher matched ``count`` subscriptions (0: wait ``timeout`` [s])."""
    if count == 0:
        time.sleep(max(0.0, timeout))  # no one to wait for: the discovery time asked for
        return
    deadline = time.monotonic() + timeout
    while True:
        matched = min((p.get_subscription_count() for p in publishers), default=count)
        if matched >= count:
            return
        if time.monotonic() > deadline:
            raise WifiNmpcError(
                f"only {matched} of {count} subscribers matched after {timeout:g} s (--delay)"
            )
        time.sleep(0.01)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line and replay the bag."""
    parser = cli.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory (metadata.yaml + .mcap)")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor, > 0")
    parser.add_argument("--topics", nargs="*", default=None, help="only these topics")
    parser.add_argument("--exclude", nargs="*", default=[], help="not these topics")
    parser.add_argument("--clock", type=float, default=0.0, help="publish /clock at HZ")
    parser.add_argument("--delay", type=float, default=1.0, help="wait before playing [s]")
    parser.add_argument(
        "--subscribers",
        type=int,
        default=0,
        help="play once each topic has this many matched subscribers (at most --delay s)",
    )
    args = parser.parse_args(argv)
    try:
        result = replay_bag(
            args.bag,
            args.rate,
            args.topics,
            args.exclude,
            args.clock,
            args.delay,
            subscribers=args.subscribers,
        )
    except KeyboardInterrupt:
        return 0
    except WifiNmpcError as error:
        print(f"replay: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"replayed {result.messages} messages on {result.topics} topics: "
        f"{result.bag_duration:.2f} s of bag time in {result.wall_time:.2f} s "
        f"(rate {args.rate:g}), max lateness {1e3 * result.max_lateness:.2f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
