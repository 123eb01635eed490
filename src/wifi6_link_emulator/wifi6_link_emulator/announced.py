"""Simulated time: each packet of an announced link stamped at its announced send instant (pure).

The plant's lockstep announces when each packet into the link emulator is sent
(:mod:`wifi_nmpc_common.send_instants`: packet ``count`` of link ``link_index`` left at
``time_ns``). :class:`AnnouncedArrivals` pairs the packets of those links, in the order
they arrive, with the announcements, in whichever order the two come in: a packet
waits until its announcement is in, an announcement until its packet is. Only then is
the arrival stamped (and the latency model asked for the packet's fate), at the
announced instant: never at a ``/clock`` that may not have reached the link yet.

A link not announced is not held (:meth:`AnnouncedArrivals.announced` is false): the
node stamps its packets with its own clock.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

from wifi_nmpc_common.errors import ClockJumpError
from wifi_nmpc_common.send_instants import SendInstant
from wifi_nmpc_common.wire import ns_to_seconds


@dataclass(frozen=True)
class Stamped:
    """A packet ready to enter the delay line at ``time_ns`` [ns], its send instant."""

    link_index: int
    payload: bytes
    sender_seq: int | None
    time_ns: int


class AnnouncedArrivals:
    """The packets and announcements of the announced links, paired by their number.

    Args:
        links: the indices of the links whose send instants are announced.
    """

    def __init__(self, links: Iterable[int]) -> None:
        self._held: dict[int, deque[tuple[bytes, int | None]]] = {i: deque() for i in links}
        self._instants: dict[int, dict[int, int]] = {i: {} for i in self._held}
        self._stamped: dict[int, int] = dict.fromkeys(self._held, 0)  # packets stamped so far
        self._last_ns: dict[int, int] = dict.fromkeys(self._held, 0)  # last instant stamped
        self.ignored = 0  # announcements of links not announced here, or already used

    def announced(self, link_index: int) -> bool:
        """Whether link ``link_index``'s packets wait for their announced send instant."""
        return link_index in self._held

    @property
    def held(self) -> int:
        """Packets waiting for their announcement."""
        return sum(len(queue) for queue in self._held.values())

    @property
    def waiting(self) -> int:
        """Announcements waiting for their packet."""
        return sum(len(instants) for instants in self._instants.values())

    def on_packet(self, link_index: int, payload: bytes, sender_seq: int | None) -> list[Stamped]:
        """Packet of the announced link ``link_index`` arrived: what can be stamped now."""
        self._held[link_index].append((payload, sender_seq))
        return self._ready(link_index)

    def on_announcement(self, instant: SendInstant) -> list[Stamped]:
        """An announcement arrived: what can be stamped now."""
        index = instant.link_index
        if index not in self._held or instant.count < self._stamped[index]:
            self.ignored += 1
            return []
        self._instants[index][instant.count] = instant.time_ns
        return self._ready(index)

    def _ready(self, index: int) -> list[Stamped]:
        """The packets of link ``index`` whose announcement is in, in order.

        Raises:
            ClockJumpError: a send instant before the one of the packet before it (the
                latency model's timeline never goes back).
        """
        held, instants, out = self._held[index], self._instants[index], []
        while held and self._stamped[index] in instants:
            count = self._stamped[index]
            time_ns = instants.pop(count)
            if time_ns < self._last_ns[index]:
                raise ClockJumpError(
                    f"send instant {ns_to_seconds(time_ns):.6f} s of packet {count} on link "
                    f"{index} is before the previous packet's, "
                    f"{ns_to_seconds(self._last_ns[index]):.6f} s"
                )
            payload, sender_seq = held.popleft()
            self._stamped[index], self._last_ns[index] = count + 1, time_ns
            out.append(Stamped(index, payload, sender_seq, time_ns))
        return out

    def summary(self) -> str:
        """One line for the node's exit report."""
        return (
            f"send instants: {sum(self._stamped.values())} packets stamped at their announced "
            f"instant, {self.held} held without one, {self.waiting} announced without a "
            f"packet, {self.ignored} announcements ignored"
        )
