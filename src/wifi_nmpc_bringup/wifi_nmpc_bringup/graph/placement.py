"""CPU placement of the graph's processes: the controller on a core of its own.

::

    orchestrate S2 --cpu-placement auto      # controller on the last CPU, the rest elsewhere
    orchestrate S2 --cpu-placement 1:0       # controller on CPU 1, the other nodes on CPU 0
    orchestrate S2 --one-process --cpu-placement auto   # per thread (see below)
    ros2 launch wifi_nmpc_bringup scenario.launch.py cpu_placement:=auto
    python -m wifi_nmpc_bringup.graph.placement 1 -- COMMAND ...  # exec COMMAND on CPU 1

The real-time practice this follows: a control task gets a core that nothing else
of the system is scheduled on (on a dedicated machine, ``isolcpus=``/cpusets keep
the rest of the machine off it as well), so between two ticks its caches are not
refilled by the other nodes' work and no other node preempts a solve. The spec is
one string, the one home of the rule (:func:`parse_placement`):

* ``off`` (the default): no affinity is set; the scheduler places every thread.
* ``auto``: the controller on the highest-numbered CPU this process may use, every
  other node on the remaining ones (needs at least 2 CPUs).
* ``CONTROLLER[:OTHERS]``: CPU lists as ``taskset -c`` writes them (``1``,
  ``2-3``, ``0,2``); ``OTHERS`` defaults to every other CPU this process may use.

Separate processes: each node's process is started with its CPU set (every thread
it creates inherits it). One process (``graph_nodes``, every node on one executor
thread): per thread, since the controller shares its executor thread with the other
nodes' callbacks. The threads the middleware starts while the nodes are built
(Fast DDS's receive and event threads) and every other thread there is then (the
BLAS pool's) get the others' CPUs, and the executor thread, which runs every
callback and the solve, gets the controller's (:func:`split_threads`; the
executor's own helper threads, started after, stay with it).

Off by default: on this 2-core VM the placement made the solve no faster and the
simulated-time graph slower (docs/performance.md, "The solve inside the graph").
This module does not import rclpy.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Collection, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

from wifi_nmpc_common.errors import EXIT_BAD_INPUT, ConfigError

OFF = "off"
AUTO = "auto"
FIELD = "cpu_placement"
CONTROLLER_PROCESSES = frozenset({"controller"})
"""Process names (orchestrate's) that get the controller's CPUs."""
ONE_PROCESS_NAME = "nodes"
"""orchestrate's name of the ``graph_nodes`` process (its threads are placed inside it)."""


@dataclass(frozen=True)
class Placement:
    """CPU sets of the graph's processes.

    Attributes:
        controller: the controller's CPUs (its process, or the executor thread of
            ``graph_nodes``).
        others: the other nodes' CPUs (recorder, link emulator, plant; the
            middleware's threads of ``graph_nodes``).
    """

    controller: frozenset[int]
    others: frozenset[int]

    def cpus_of(self, process: str) -> frozenset[int]:
        """The CPUs of orchestrate's process ``process`` (``graph_nodes``: both sets; it
        places its own threads)."""
        if process == ONE_PROCESS_NAME:
            return self.controller | self.others
        return self.controller if process in CONTROLLER_PROCESSES else self.others

    def spec(self) -> str:
        """The spec string of this placement (``CONTROLLER:OTHERS``)."""
        return f"{format_cpus(self.controller)}:{format_cpus(self.others)}"


def available_cpus() -> frozenset[int]:
    """The CPUs this process may run on."""
    return frozenset(os.sched_getaffinity(0))


def format_cpus(cpus: Collection[int]) -> str:
    """``cpus`` as a CPU list (``0-2,5``)."""
    ordered = sorted(cpus)
    parts: list[str] = []
    start = previous = ordered[0] if ordered else -1
    for cpu in [*ordered[1:], None]:
        if cpu is not None and cpu == previous + 1:
            previous = cpu
            continue
        parts.append(str(start) if start == previous else f"{start}-{previous}")
        if cpu is not None:
            start = previous = cpu
    return ",".join(parts) if ordered else ""


def parse_cpus(text: str, available: Collection[int], field: str = FIELD) -> frozenset[int]:
    """A CPU list (``1``, ``2-3``, ``0,2``) of CPUs in ``available``.

    Raises:
        ConfigError: malformed, empty, or a CPU this process may not use (names it and
            the CPUs there are).
    """
    allowed = f"CPUs of this machine (that this process may use): {format_cpus(available)}"
    cpus: set[int] = set()
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        if not low.isdigit() or (dash and not high.isdigit()):
            raise ConfigError(field, f"must be a CPU list like 1, 2-3 or 0,2; got {text!r}")
        first, last = int(low), int(high) if dash else int(low)
        if last < first:
            raise ConfigError(field, f"CPU range {part.strip()!r} is empty; {allowed}")
        cpus.update(range(first, last + 1))
    missing = sorted(cpus - set(available))
    if missing:
        raise ConfigError(field, f"CPU {missing[0]} does not exist here; {allowed}")
    return frozenset(cpus)


def parse_placement(
    text: str | None, available: Collection[int] | None = None, field: str = FIELD
) -> Placement | None:
    """The placement a spec names (module docstring), or None for ``off``/empty.

    Raises:
        ConfigError: malformed, a CPU that does not exist, ``auto`` on one CPU, or a
            CPU given to both the controller and the others.
    """
    spec = (text or "").strip().lower()
    if spec in ("", OFF):
        return None
    cpus = frozenset(available_cpus() if available is None else available)
    if spec == AUTO:
        if len(cpus) < 2:
            raise ConfigError(field, f"auto needs at least 2 CPUs, this process has {len(cpus)}")
        last = max(cpus)
        return Placement(controller=frozenset({last}), others=cpus - {last})
    head, colon, tail = spec.partition(":")
    controller = parse_cpus(head, cpus, f"{field} (controller)")
    others = parse_cpus(tail, cpus, f"{field} (others)") if colon else cpus - controller
    if not others:
        raise ConfigError(field, f"no CPU left for the other nodes (controller on {head})")
    if controller & others:
        shared = format_cpus(controller & others)
        raise ConfigError(field, f"CPU {shared} given to the controller and to the others")
    return Placement(controller=controller, others=others)


def pin_thread(cpus: Collection[int]) -> None:
    """Run the calling thread (and the threads it starts from now on) on ``cpus``."""
    os.sched_setaffinity(0, set(cpus))  # Linux: pid 0 is the calling thread


def pin_other_threads(cpus: Collection[int]) -> int:
    """Run every thread of this process but the calling one on ``cpus``; how many."""
    me = threading.get_native_id()
    moved = 0
    for name in os.listdir("/proc/self/task"):
        if name.isdigit() and int(name) != me:
            with contextlib.suppress(ProcessLookupError):  # ended meanwhile
                os.sched_setaffinity(int(name), set(cpus))
                moved += 1
    return moved


def take_controller_cpus(placement: Placement) -> None:
    """The calling thread (the executor's) on the controller's CPUs, every other thread of
    the process on the others'."""
    pin_other_threads(placement.others)
    pin_thread(placement.controller)


@contextmanager
def split_threads(placement: Placement | None) -> Iterator[None]:
    """Threads started inside the block run on ``placement.others``; then the calling
    thread takes the controller's CPUs (:func:`take_controller_cpus`). None: nothing
    changes."""
    if placement is None:
        yield
        return
    pin_thread(placement.others)
    yield
    take_controller_cpus(placement)


def exec_placed(cpus: Collection[int], command: Sequence[str]) -> None:
    """Replace this process by ``command`` running on ``cpus`` (the launch file's prefix)."""
    pin_thread(cpus)
    os.execvp(command[0], list(command))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m wifi_nmpc_bringup.graph.placement CPUS -- COMMAND ...``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 3 or args[1] != "--":
        print("placement: usage: CPUS -- COMMAND [ARG ...]", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        cpus = parse_cpus(args[0], available_cpus())
    except ConfigError as error:
        print(f"placement: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    exec_placed(cpus, args[2:])
    return 0  # not reached: exec replaces the process


if __name__ == "__main__":
    sys.exit(main())
