"""The one ``main`` loop shared by every node of wifi-nmpc (ROS layer, imports rclpy).

A node module defines its node class and ``main(args=None)`` as::

    def main(args: list[str] | None = None) -> None:
        run_node(PlantNode, args)

so Ctrl-C, SIGTERM, an external shutdown and a bad parameter end the process
the same way in every node: a bad parameter logs one line naming it and exits
with 2; a signal ends the spin loop between two callbacks and exits with 0; a
:class:`~wifi_nmpc_common.errors.RunFailedError` (a clock jump) or a node's own
``exit_code`` attribute set non-zero (lockstep timeouts) exits with 1. A node
ends its own run by setting its ``run_over`` attribute true (the plant at its
end time): the loop stops as on a signal.

Signals: rclpy's own handler would shut the context down at once, under a
callback that may be publishing (``RCLError: publisher's context is invalid``)
or an executor building its wait set (``failed to initialize wait set``). Here
SIGINT and SIGTERM only ask the loop to stop; the loop spins in short slices,
sees the request between callbacks, takes what already waits in its
subscriptions (a recorder must not lose the last messages it was sent), waits
(at most ``ACK_TIMEOUT``) until its reliable publishers' last messages are
acknowledged by their subscribers (a writer destroyed with unacknowledged
samples takes them with it: the recorder would miss a stopped node's last
odometry or status), destroys the node while the context is still valid, and
only then shuts rclpy down.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
)
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from wifi_nmpc_common.errors import EXIT_BAD_INPUT, RunFailedError, WifiNmpcError

EXIT_RUN_FAILED = 1

SPIN_SLICE = 0.05  # [s] longest wait of one spin: the latency of a stop request
DRAIN_LIMIT = 10_000  # most callbacks run after a stop request (a flood cannot hold it up)
DRAIN_EVENTS = 1_000  # EventsExecutor: events run after a stop request
ACK_TIMEOUT = 2.0  # [s] longest wait, over all publishers, for the last acknowledgements
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# the executors by name (wifi_nmpc_common.qos.EXECUTOR_CHOICES): rclpy's wait-set executor,
# or its EventsExecutor (dispatches from C++; ~10x less work per callback here)
EXECUTORS: dict[str, Callable[[], Executor]] = {
    "single": SingleThreadedExecutor,
    "events": EventsExecutor,
}


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """Initialise rclpy, build the node, spin until a signal or shutdown and clean up.

    The executor is rclpy's ``SingleThreadedExecutor``, or its ``EventsExecutor`` when
    the node's ``executor_kind`` attribute says ``"events"`` (:data:`EXECUTORS`).
    """
    run_nodes((node_factory,), args)


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    executor: str | None = None,
) -> None:
    """:func:`run_node` for several nodes in one process: one context, one executor.

    The nodes are built in order and spin in one executor: ``executor`` (a name of
    :data:`EXECUTORS`), or when None the one every node's ``executor_kind`` names
    (``SingleThreadedExecutor`` unless all say ``"events"``). The process ends on a
    signal, when a node shuts the context down, or when a node sets its ``run_over``
    attribute (the plant at the end of its run): then the
    callbacks already due still run (the recorder stores the last messages) before
    the nodes are destroyed. Exits with the first non-zero ``exit_code`` of a node.
    """
    stop = threading.Event()

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in STOP_SIGNALS}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    exit_code = 0
    try:
        for factory in factories:
            nodes.append(factory())
        kinds = {getattr(node, "executor_kind", "single") for node in nodes}
        spinner = EXECUTORS[executor or ("events" if kinds == {"events"} else "single")]()
        for node in nodes:
            spinner.add_node(node)
        # a node may shut the context down itself, or end the run
        while not stop.is_set() and rclpy.ok() and not _run_over(nodes):
            spinner.spin_once(timeout_sec=SPIN_SLICE)
        _drain(spinner)
        for node in nodes:
            _wait_for_acknowledgements(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RunFailedError as error:
        print(f"[{_name(nodes)}] run failed: {error}", file=sys.stderr, flush=True)
        exit_code = EXIT_RUN_FAILED
    except (WifiNmpcError, ParameterException, OSError) as error:
        # a bad parameter: ours (ConfigError), rclpy's range/type checks, an unusable path
        text = " ".join(str(error).split())
        print(f"[{_name(nodes)}] refusing to start: {text}", file=sys.stderr, flush=True)
        exit_code = EXIT_BAD_INPUT
    finally:
        for node in nodes:
            exit_code = exit_code or int(getattr(node, "exit_code", 0))
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if exit_code:
        sys.exit(exit_code)


def take_pending(subscription: Subscription) -> list[Any]:
    """The messages already in ``subscription``'s queue, taken now (oldest first).

    rclpy's executor runs ready timers before subscriptions and takes one message per
    subscription per wait: a timer callback that must see every message already
    delivered (the controller's tick in simulated time) takes them itself.
    """
    taken: list[Any] = []
    while True:
        with subscription.handle:
            item = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if item is None:
            return taken
        taken.append(item[0])


def _run_over(nodes: Sequence[Node]) -> bool:
    """A node has ended the run (its ``run_over`` attribute: the plant at its end time)."""
    return any(getattr(node, "run_over", False) for node in nodes)


def _name(nodes: Sequence[Node]) -> str:
    """The running nodes' names ("node" while the first is being built)."""
    return ", ".join(node.get_name() for node in nodes) or "node"


def _drain(executor: Executor) -> None:
    """Run the callbacks whose messages have already arrived (no waiting for new ones)."""
    if not hasattr(executor, "wait_for_ready_callbacks"):
        # rclpy's EventsExecutor: no ready-callback query; run what is queued, briefly
        for _ in range(DRAIN_EVENTS):
            if not rclpy.ok():
                return
            executor.spin_once(timeout_sec=0.0)
        return
    for _ in range(DRAIN_LIMIT):
        if not rclpy.ok():
            return
        try:
            handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ShutdownException, ExternalShutdownException):
            return  # nothing is waiting any more
        handler()
        error = handler.exception()
        if error is not None:
            raise error


def _wait_for_acknowledgements(node: Node, timeout: float = ACK_TIMEOUT) -> None:
    """Wait until every reliable publisher's samples are acknowledged (``timeout`` [s] in all).

    A subscriber that went away unannounced (SIGKILL) never acknowledges: the
    wait ends at the deadline, and the node is destroyed anyway.
    """
    if not rclpy.ok():
        return  # the context is gone: its publishers can no longer be asked
    deadline = time.monotonic() + timeout
    for publisher in node.publishers:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
