"""The lockstep's send instants: when each packet into the link emulator was sent (wire, pure).

In simulated time the link emulator stamps a packet's arrival with the simulated instant
it was sent at; the latency model draws its fate for that instant (the TWT phase). The
plant's lockstep knows that instant (it stops the clock there: a command's send time from
the controller's status, a feedback message's publication), the link does not: the
``/clock`` update that released the packet reaches it on another DDS reader than the
packet, in no guaranteed order. So the lockstep tells it. On ``lockstep/send_instants``
(``std_msgs/msg/Int64MultiArray``, :data:`SEND_INSTANTS_QOS`) each message carries one
or more :class:`SendInstant` triples ``[link_index, count, time_ns]``: packet ``count``
(0, 1, ... in the order they are sent) of link ``link_index`` left at ``time_ns`` [ns].
The link holds a packet of an announced link until its announcement is in, then stamps
it (``wifi6_link_emulator.announced``); the plant waits for the link's record before the
clock moves on, so the arrival is known, not guessed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from wifi_nmpc_common.qos import QosSpec

SEND_INSTANTS_TOPIC = "lockstep/send_instants"  # plant (lockstep) -> link emulator
SEND_INSTANTS_TYPE = "std_msgs/msg/Int64MultiArray"
SEND_INSTANTS_QOS = QosSpec("reliable", 1000)  # every one arrives, in order
_FIELDS = 3


@dataclass(frozen=True)
class SendInstant:
    """Packet ``count`` of link ``link_index`` was sent at ``time_ns`` [ns] (simulated)."""

    link_index: int
    count: int
    time_ns: int

    def __post_init__(self) -> None:
        if self.link_index < 0 or self.count < 0 or self.time_ns < 0:
            raise ValueError(f"send instant fields must be >= 0, got {self}")


def to_data(instants: Sequence[SendInstant]) -> list[int]:
    """The ``Int64MultiArray.data`` of ``instants``: their triples, one after the other."""
    return [value for s in instants for value in (s.link_index, s.count, s.time_ns)]


def from_data(data: Sequence[int]) -> list[SendInstant]:
    """Decode ``Int64MultiArray.data``.

    Raises:
        ValueError: not a whole number of triples, or a negative field.
    """
    values = [int(v) for v in data]
    if len(values) % _FIELDS:
        raise ValueError(f"send instants: {len(values)} values, not triples")
    return [SendInstant(*values[i : i + _FIELDS]) for i in range(0, len(values), _FIELDS)]
