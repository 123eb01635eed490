"""A recorded run's commands as the controller side saw them: sends, echoes, ticks.

What a real deployment has without the emulator's records (``design --from-bag``'s
default, source ``feedback``):

* the controller's own sends, from its status of each tick: the command (``v``,
  ``omega``, written to 9 digits) and when it left: in simulated time (the bag has
  ``/clock``) its ``send_time`` (the command waits for it, and the clock waits for
  the solve); in real time ``max(send_time, tick_time + solve_time)`` (it leaves
  when the solve is done, ``send_time`` being the tick);
* the robot's echo of each command it received (``plant/cmd_received``,
  TwistStamped stamped at the arrival, node clock), matched to the send by the
  command's values as the controller node does (compared to the status's 9 digits;
  of two equal commands in flight the older counts as lost);
* the controller's ticks (the status's ``tick_time``).

Not the recorder's receipt of the commands on ``wifi/cmd_vel_tx``: the recorder runs
at a lower priority and, in simulated time, stamps a command with the clock it reads
when the message reaches it (on an S3 graph bag: 4.8 ms late on average, up to ~25 ms).
Packetized runs (``graph.command: plan``): the plant echoes a plan by its first slot,
the command the controller applies first (``u = predicted_inputs[0]``, bit for bit).

All times [s] on the node clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_bringup.bags.bagfile import bag_namespace, bag_topics, read_messages
from wifi_nmpc_common.errors import BagError
from wifi_nmpc_common.wire import (
    CLOCK_TOPIC,
    CMD_RECEIVED_TOPIC,
    NS,
    STATUS_TOPIC,
    StatusKey,
    resolve_topic,
    stamp_to_ns,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CommandLog:
    """Sends, arrivals (NaN: no echo) and ticks of a run's commands [s]."""

    sends: FloatArray
    arrivals: FloatArray
    ticks: FloatArray


def _twist_values(message: object) -> tuple[float, float]:
    twist = getattr(message, "twist", message)  # TwistStamped or Twist
    return float(twist.linear.x), float(twist.angular.z)  # type: ignore[attr-defined]


def _digits(value: float) -> float:
    """``value`` as the status writes it (9 significant digits)."""
    return float(f"{value:.9g}")


def match_echoes(
    sends: list[tuple[float, tuple[float, float]]], echoes: list[tuple[float, tuple[float, float]]]
) -> FloatArray:
    """Arrival time of each send (NaN: lost) from echoes matched by value [s].

    An echo belongs to the newest send of its values before the echo's arrival not
    matched yet; older sends of the same values still waiting are lost.
    """
    arrivals = np.full(len(sends), math.nan)
    waiting: dict[tuple[float, float], int] = {}
    events = [(t, 0, i) for i, (t, _) in enumerate(sends)]
    events += [(t, 1, i) for i, (t, _) in enumerate(echoes)]
    for _, kind, index in sorted(events):
        if kind == 0:
            waiting[sends[index][1]] = index
        else:
            arrival, values = echoes[index]
            seq = waiting.pop(values, None)
            if seq is not None:
                arrivals[seq] = arrival
    return arrivals


def feedback_commands(path: Path) -> CommandLog:
    """The run's commands from its sends and the robot's echoes (module docstring).

    Raises:
        BagError: the bag has no echoes or no statuses (names what is missing).
    """
    topics = bag_topics(path)
    namespace = bag_namespace(topics)
    echo, status = (resolve_topic(name, namespace) for name in (CMD_RECEIVED_TOPIC, STATUS_TOPIC))
    simulated = CLOCK_TOPIC in topics  # the graph's clock: recorded in simulated time only
    if echo not in topics:
        raise BagError(
            f"{path}: no robot echoes ({echo}; a packetized run has none): "
            "use --oracle for the emulator's records"
        )
    echoes: list[tuple[float, tuple[float, float]]] = []
    sends: list[tuple[float, tuple[float, float]]] = []
    ticks: list[float] = []
    for item in read_messages(path, [echo, status]):
        if item.topic == echo:
            v, omega = _twist_values(item.message)
            arrival = stamp_to_ns(item.message.header.stamp) / NS
            echoes.append((arrival, (_digits(v), _digits(omega))))
            continue
        for entry in item.message.status:
            values = {kv.key: kv.value for kv in entry.values}
            try:
                tick = float(values[StatusKey.TICK_TIME])
                left = float(values[StatusKey.SEND_TIME])
                if not simulated:
                    left = max(left, tick + float(values[StatusKey.SOLVE_TIME]))
                command = (float(values[StatusKey.V]), float(values[StatusKey.OMEGA]))
            except (KeyError, ValueError):
                continue  # the monitor's status, or a forged one
            ticks.append(tick)
            sends.append((left, command))
    if not sends:
        raise BagError(f"{path}: needs the controller's statuses ({status}) with tick times")
    sends.sort(key=lambda s: s[0])
    arrivals = match_echoes(sends, echoes)
    times = np.array([t for t, _ in sends], dtype=float)
    return CommandLog(times, arrivals, np.array(sorted(ticks)))
