"""The one ``main`` loop shared by every node of wifi-nmpc (ROS layer, imports rclpy).

A node module defines its node class and ``main(args=None)`` as::

    def main(args: list[str] | None = None) -> None:
        run_node(PlantNode, args)

so Ctrl-C, SIGTERM, an external shutdown and a bad parameter end the process
the same way in every node: a bad parameter logs one line naming it and exits
with 2; a signal ends the spin loop between two callbacks and exits with 0; a
:class:`~wifi_nmpc_common.errors.RunFailedError` (a clock jump) or a node's own
``exit_code`` attribute set non-zero (lockstep timeouts) exits with 1. A node
ends its own run by setting its ``run_complete`` attribute true (the plant at its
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
from collections.abc import Callable
from types import FrameType

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import (
    ExternalShutdownException,
    ShutdownException,
    SingleThreadedExecutor,
    TimeoutException,
)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from wifi_nmpc_common.errors import EXIT_BAD_INPUT, RunFailedError, WifiNmpcError

EXIT_RUN_FAILED = 1

SPIN_SLICE = 0.05  # [s] longest wait of one spin: the latency of a stop request
DRAIN_LIMIT = 10_000  # most callbacks run after a stop request (a flood cannot hold it up)
ACK_TIMEOUT = 2.0  # [s] longest wait, over all publishers, for the last acknowledgements
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def run_node(node_factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """Initialise rclpy, build the node, spin until a signal or shutdown and clean up."""
    stop = threading.Event()

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in STOP_SIGNALS}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    exit_code = 0
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # a node may end the run itself (run_complete) or shut the context down
        while not stop.is_set() and rclpy.ok() and not getattr(node, "run_complete", False):
            executor.spin_once(timeout_sec=SPIN_SLICE)
        _drain(executor)
        _wait_for_acknowledgements(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RunFailedError as error:
        name = getattr(node, "get_name", lambda: "node")()
        print(f"[{name}] run failed: {error}", file=sys.stderr, flush=True)
        exit_code = EXIT_RUN_FAILED
    except (WifiNmpcError, ParameterException, OSError) as error:
        # a bad parameter: ours (ConfigError), rclpy's range/type checks, an unusable path
        name = getattr(node, "get_name", lambda: "node")()
        text = " ".join(str(error).split())
        print(f"[{name}] refusing to start: {text}", file=sys.stderr, flush=True)
        exit_code = EXIT_BAD_INPUT
    finally:
        if node is not None:
            exit_code = exit_code or int(getattr(node, "exit_code", 0))
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if exit_code:
        sys.exit(exit_code)


def _drain(executor: SingleThreadedExecutor) -> None:
    """Run the callbacks whose messages have already arrived (no waiting for new ones)."""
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
