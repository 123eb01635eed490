"""The link emulator's input subscriptions (ROS layer, imports rclpy).

:class:`ExecutorInputs` (simulated time): raw subscriptions spun by the node's executor.
:class:`RawInputThread` (real time): raw subscriptions taken on a thread of their own.

The link emulator's real-time input (``link_emulator_node``) and the receiver of
``scripts/bench_link_emulator.py``: the subscriptions are made on the node (its
namespace and remappings apply) but not registered with it, so no executor spins
them; one thread waits for them in a wait set of its own and takes every message
as serialized bytes **with its message info**, which rclpy 7.1.5's EventsExecutor
cannot pass (``SystemError: null argument to internal routine``) and rclpy's
SingleThreadedExecutor passes at ~0.5 ms of Python per callback (it rebuilds the
wait set of every entity of the node for each one). Each message goes to
``on_message(index, data, received_ns, sender_seq)``:

* ``received_ns``: the instant Fast DDS received the sample in this process (the
  info's ``received_timestamp``, system clock [ns]), not the later instant this
  thread woke up and took it; ``time.time_ns()`` at the take when the rmw gives
  none. Per subscription it never goes backwards (a sample taken later is not
  stamped earlier than the one before it).
* ``sender_seq``: the sender's DDS publication sequence number as the rmw gives it
  (None if absent): what the link's input-overflow count reads (``delay_line``).

The subscriptions use rclpy's own binding (``_rclpy.Subscription``, ``_rclpy.WaitSet``,
as ``rclpy.wait_for_message`` does) because rclpy has no public API for a
subscription that no executor takes from.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.type_support import check_is_valid_msg_type

OnMessage = Callable[[int, bytes, int, "int | None"], None]
WAIT_SLICE_NS = 200_000_000  # [ns] longest wait: the latency of a stop request
# the input, release and executor threads share the GIL: Python's default 5 ms hand-over
# between threads would be the delivery jitter
GIL_SWITCH_INTERVAL = 0.0001  # [s]


class ExecutorInputs:
    """Raw subscriptions of ``node`` spun by its executor (simulated time).

    ``on_message(index, data, info)``; ``info`` False: rclpy's EventsExecutor (7.1.5)
    cannot pass the message info, the callback gets an empty one.
    """

    def __init__(
        self, node: Node, on_message: Callable[[int, bytes, dict[str, int]], None], info: bool
    ) -> None:
        self._node, self._on_message, self._info = node, on_message, info

    def add(self, index: int, message_type: type, topic: str, qos: QoSProfile) -> None:
        """Subscribe to ``topic`` (serialized bytes) as input ``index``."""
        on: Callable[..., None] = partial(self._on_message, index)  # (data, info)
        if not self._info:  # rclpy passes the info to a callback of two arguments
            on = lambda data: self._on_message(index, data, {})  # noqa: E731
        self._node.create_subscription(message_type, topic, on, qos, raw=True)

    def stop(self) -> None:
        """Nothing to stop: the node destroys its subscriptions."""


class Warmers:
    """Per hop, a publisher of the hop's type on a hidden topic no one subscribes to
    (``~/_warmup_<hop>``), for the release thread to warm the publish path before a
    release after idle (``delay_line.Releaser``, ``warm``): an empty message goes through
    rclpy, rcl, the rmw and Fast DDS's writer, and no packet moves or leaves early."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._publishers: dict[int, tuple[Publisher, bytes]] = {}

    def add(self, index: int, message_type: type, name: str) -> None:
        """A warm-up publisher for hop ``index`` (``name``) carrying ``message_type``."""
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        publisher = self._node.create_publisher(message_type, f"~/_warmup_{name}", qos)
        self._publishers[index] = (publisher, serialize_message(message_type()))

    def warm(self, index: int) -> None:
        """Publish hop ``index``'s empty message on its warm-up topic (none: nothing)."""
        entry = self._publishers.get(index)
        if entry is not None:
            entry[0].publish(entry[1])


@dataclass
class _Input:
    index: int
    message_type: type
    handle: Any  # _rclpy.Subscription
    last_ns: int = 0  # the latest received instant handed on [ns]


class RawInputThread:
    """Raw subscriptions of ``node`` taken by one thread (see the module docstring).

    Args:
        node: the node the subscriptions belong to (never spun for them).
        on_message: called in the thread for each message, in take order per input.
        priority: SCHED_FIFO priority of the thread (0: normal scheduling). The link's
            release thread needs the GIL this thread holds while it handles a packet:
            at normal priority a preempted holder would stall a SCHED_FIFO release.
    """

    def __init__(self, node: Node, on_message: OnMessage, priority: int = 0) -> None:
        self._node = node
        self._on_message = on_message
        self._priority = priority
        self._inputs: list[_Input] = []
        self._lock = threading.Lock()
        self._running = True
        self._wake = _rclpy.GuardCondition(node.context.handle)
        self._thread = threading.Thread(target=self._loop, name="raw-input", daemon=True)
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)

    def add(self, index: int, message_type: type, topic: str, qos: QoSProfile) -> None:
        """Subscribe to ``topic`` (``message_type``'s serialized bytes) as input ``index``."""
        check_is_valid_msg_type(message_type)  # imports its type support
        with self._node.handle:
            handle = _rclpy.Subscription(
                self._node.handle, message_type, topic, qos.get_c_qos_profile()
            )
        with self._lock:
            self._inputs.append(_Input(index, message_type, handle))
        if not self._thread.is_alive():
            self._thread.start()
        self._wake.trigger_guard_condition()

    def _loop(self) -> None:
        if self._priority > 0:  # where not permitted: normal scheduling (the releaser says so)
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._priority))
        context = self._node.context
        while self._running:
            with self._lock:
                inputs = list(self._inputs)
            wait_set = _rclpy.WaitSet(len(inputs), 1, 0, 0, 0, 0, context.handle)
            while self._running:
                with self._lock:
                    if len(self._inputs) != len(inputs):
                        break  # an input was added: a new wait set
                wait_set.clear_entities()
                for each in inputs:
                    wait_set.add_subscription(each.handle)
                wait_set.add_guard_condition(self._wake)
                try:
                    wait_set.wait(WAIT_SLICE_NS)
                except Exception:  # the context was shut down under us
                    self._running = False
                    break
                for each in inputs:
                    self._take_all(each)
        for each in self._inputs:  # what had already arrived when the stop came
            self._take_all(each)

    def _take_all(self, source: _Input) -> None:
        while True:
            try:
                with source.handle:
                    taken = source.handle.take_message(source.message_type, True)
            except Exception:  # destroyed or shut down: nothing more to take
                return
            if taken is None:
                return
            data, info = taken
            now_ns = time.time_ns()
            received = int(info.get("received_timestamp", 0))
            received = received if 0 < received <= now_ns else now_ns
            source.last_ns = max(source.last_ns, received)
            seq = info.get("publication_sequence_number")  # unknown values: delay_line
            self._on_message(source.index, data, source.last_ns, None if seq is None else int(seq))

    def stop(self) -> None:
        """Take what has arrived, end the thread and destroy the subscriptions."""
        self._running = False
        self._wake.trigger_guard_condition()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        with self._lock:
            for each in self._inputs:
                each.handle.destroy_when_not_in_use()
            self._inputs.clear()
        self._wake.destroy_when_not_in_use()
