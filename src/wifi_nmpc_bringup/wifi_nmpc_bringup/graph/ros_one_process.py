"""``graph_nodes``: every node of a run in one process (``orchestrate --one-process``).

::

    graph_nodes --ros-args --params-file <run>/params.yaml   # orchestrate --one-process
    graph_nodes --executor single --ros-args ...             # SingleThreadedExecutor
    graph_nodes --cpu-placement 1:0 --ros-args ...           # executor thread on CPU 1

The link emulator, the controller, the plant and the recorder are the nodes
``ros2 run`` starts one by one (same classes, same parameters: each takes its own
section of the params file by its name), built in this order (:data:`NODES`) into
one context and spun by one executor (:func:`wifi_nmpc_common.ros_node.run_nodes`). The plant
ends the run by setting ``run_over`` instead of shutting the context down, so the
messages still queued (the recorder's last ones) are handled before the nodes
are destroyed and the bag closed.

Why: in simulated time each tick of the lockstep is a chain of messages (``/clock``
-> the controller's status -> ``/clock`` of the send -> the command -> the link's
record -> ``/clock`` of the delivery -> the command at the plant). Between processes
every hop is a DDS transport hop and the wake-up of another Python process on a
shared core; in one process Fast DDS delivers intra-process, inside the
publisher's call (the sample is in each subscriber's queue when ``publish``
returns), and the executor runs the next callback at once.

The executor is rclpy's ``EventsExecutor`` (``--executor events``, the default):
it runs the events in the order they arrived, from C++ (~45 us per callback
here), so the recorder's callbacks keep pace with the graph. rclpy's
``SingleThreadedExecutor`` rebuilds a wait set of every entity of the nodes
(their parameter services included) for each callback (~0.5 ms here), slower
than four processes, and the recorder falls behind its queues.
Timers on the simulated clock (the controller's tick) fire on each ``/clock``
jump past their due time under the EventsExecutor in this rclpy (tested:
``tests/graph/test_one_process.py``).

The link stamps each packet at the send instant the plant's lockstep announces
(``lockstep/send_instants``), as in four processes; ``sim_settle`` (the wait of a
packet of a link the lockstep does not announce) is set to 0 here (:data:`OVERRIDES`,
after the params file): the ``/clock`` of a send is in the link's queue (delivered in
the plant's ``publish``) before the controller is even called back with it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from rclpy.node import Node

from unicycle_sim.plant_node import PlantNode
from wifi6_link_emulator.link_emulator_node import LinkEmulatorNode
from wifi_mpc_controller.controller_node import ControllerNode
from wifi_nmpc_bringup.graph.placement import (
    Placement,
    parse_placement,
    pin_thread,
    take_controller_cpus,
)
from wifi_nmpc_bringup.graph.recorder_node import RecorderNode
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError
from wifi_nmpc_common.ros_node import EXECUTORS, run_nodes

# built in this order, all before the executor spins (nothing is published before): the
# recorder last, so it subscribes with the QoS its publishers offer and never subscribes
# anew (destroying a subscription under rclpy 7.1.5's EventsExecutor can leave an event
# of it queued: InvalidHandle)
NODES: tuple[Callable[[], Node], ...] = (LinkEmulatorNode, ControllerNode, PlantNode, RecorderNode)
OVERRIDES = ("sim_settle:=0.0",)  # [s] -p overrides for every node (only the link has it)


def arguments(argv: list[str]) -> tuple[str, list[str]]:
    """(executor name, rclpy's arguments) of the command line ``argv``.

    ``--executor NAME`` (before ``--ros-args``) picks the executor; :data:`OVERRIDES`
    are appended to the rest as a ``--ros-args`` section of their own.

    Raises:
        ConfigError: an unknown executor.
    """
    rest, executor = list(argv), "events"
    ros = rest.index("--ros-args") if "--ros-args" in rest else len(rest)
    if "--executor" in rest[:ros]:
        at = rest.index("--executor")
        value = rest[at + 1] if at + 1 < ros else ""
        if value not in EXECUTORS:
            raise ConfigError(
                "graph_nodes.--executor", f"must be one of {sorted(EXECUTORS)}, got {value!r}"
            )
        executor = value
        del rest[at : at + 2]
    # the link takes no message info on the EventsExecutor (rclpy 7.1.5 cannot pass it)
    overrides = (*OVERRIDES, f"executor:={executor}")
    extra = [word for override in overrides for word in ("-p", override)]
    return executor, [*rest, "--ros-args", *extra]


def placement_argument(argv: list[str]) -> tuple[Placement | None, list[str]]:
    """(the placement of ``--cpu-placement SPEC`` before ``--ros-args``, the rest).

    Raises:
        ConfigError: a bad spec (:func:`~wifi_nmpc_bringup.graph.placement.parse_placement`).
    """
    rest = list(argv)
    ros = rest.index("--ros-args") if "--ros-args" in rest else len(rest)
    if "--cpu-placement" not in rest[:ros]:
        return None, rest
    at = rest.index("--cpu-placement")
    value = rest[at + 1] if at + 1 < ros else ""
    del rest[at : at + 2]
    return parse_placement(value, field="graph_nodes.--cpu-placement"), rest


def placed_nodes(placement: Placement | None) -> tuple[Callable[[], Node], ...]:
    """:data:`NODES`, the last one's factory moving the calling thread (the executor's) to
    the controller's CPUs once every node is built, and every other thread (the
    middleware's, started while they are built) to the others'."""
    if placement is None:
        return NODES
    *first, last = NODES

    def last_then_pin() -> Node:
        node = last()
        take_controller_cpus(placement)
        return node

    return (*first, last_then_pin)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wifi_nmpc_bringup graph_nodes``."""
    try:
        placement, rest = placement_argument(list(sys.argv if args is None else args))
        executor, ros_args = arguments(rest)
    except ConfigError as error:
        print(f"graph_nodes: {error}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    if placement is not None:
        pin_thread(placement.others)  # rclpy's and Fast DDS's threads inherit it
    run_nodes(placed_nodes(placement), ros_args, executor)


if __name__ == "__main__":
    main()
