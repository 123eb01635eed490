"""One feedback flow over an emulated link, as the lockstep follows it (pure).

With ``graph.link_odom`` the odometry, with ``world.perception_link`` the moving
discs' state crosses a flow of the link emulator on its way to the controller.
The lockstep stops the clock at each message's publication until the link's
record of it says when it is delivered (or that it is dropped), and at each
delivery until the plant itself sees the delivered message on the link's output:
the controller then has it too before its next tick (it takes every message
already delivered before it ticks). :class:`FeedbackFlow` keeps that account for
one flow; messages are known by their header stamp [ns]. :class:`FeedbackFlows` holds the
lockstep's flows by link index, and says which message of each the tick's manifest names
(the newest stamp delivered: :mod:`wifi_nmpc_common.tick_manifest`).
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Iterable

from unicycle_sim.actions import AnnounceSend


class FeedbackFlow:
    """The account of one flow: published, recorded, due and seen-delivered messages."""

    def __init__(self) -> None:
        self._stamps: list[int] = []  # stamp [ns] of each message published; index = seq
        self._unrecorded: set[int] = set()  # seqs published, no record yet
        self._deliveries: list[tuple[int, int]] = []  # (due [ns], stamp [ns]), sorted
        self._awaited: Counter[int] = Counter()  # stamps due, not yet seen delivered
        self._early: Counter[int] = Counter()  # stamps seen delivered before they were due
        self.due = 0  # deliveries that came due so far
        self.newest_delivered: int | None = None  # the newest stamp [ns] that came due

    @property
    def published(self) -> int:
        """Messages published on the flow so far."""
        return len(self._stamps)

    def publish(self, stamp_ns: int) -> None:
        """A message stamped ``stamp_ns`` [ns] went into the link (its record is awaited)."""
        self._unrecorded.add(len(self._stamps))
        self._stamps.append(stamp_ns)

    def on_record(self, seq: int, delivery_ns: int | None, now_ns: int) -> None:
        """The link's record of message ``seq``: delivered at ``delivery_ns`` (None: dropped)."""
        self._unrecorded.discard(seq)
        if delivery_ns is None or not 0 <= seq < len(self._stamps):
            return
        if delivery_ns >= now_ns:
            # due now (zero delay) too: the link published it, the plant waits to see it
            bisect.insort(self._deliveries, (delivery_ns, self._stamps[seq]))

    def on_delivered(self, stamp_ns: int) -> None:
        """The plant saw the message stamped ``stamp_ns`` on the link's output."""
        if self._awaited[stamp_ns] > 0:
            self._awaited[stamp_ns] -= 1
        else:
            self._early[stamp_ns] += 1

    def next_due(self) -> int | None:
        """The next delivery instant [ns] (None: none announced)."""
        return self._deliveries[0][0] if self._deliveries else None

    def take_due(self, event_ns: int) -> int:
        """The deliveries at ``event_ns`` come due (the plant must see them); how many."""
        count = 0
        while self._deliveries and self._deliveries[0][0] == event_ns:
            stamp = self._deliveries.pop(0)[1]
            if self.newest_delivered is None or stamp > self.newest_delivered:
                self.newest_delivered = stamp
            if self._early[stamp] > 0:
                self._early[stamp] -= 1
            else:
                self._awaited[stamp] += 1
            count += 1
        self.due += count
        return count

    def settled(self) -> bool:
        """Every message published is recorded, every one due is seen delivered."""
        return not self._unrecorded and self._awaited.total() == 0

    def give_up(self) -> None:
        """After a timeout: count what did not come as come."""
        self._unrecorded.clear()
        self._awaited.clear()


class FeedbackFlows:
    """The lockstep's feedback flows by link index (odometry: link 1; the discs' state)."""

    def __init__(self, links: Iterable[int]) -> None:
        self._flows = {index: FeedbackFlow() for index in links}

    def __bool__(self) -> bool:
        return bool(self._flows)

    def get(self, link_index: int) -> FeedbackFlow | None:
        """The flow over link ``link_index`` (None: not a flow)."""
        return self._flows.get(link_index)

    def publish(self, link_index: int, time_ns: int) -> AnnounceSend:
        """A message of ``time_ns`` [ns] goes into flow ``link_index``: its send instant."""
        flow = self._flows[link_index]
        count = flow.published
        flow.publish(time_ns)
        return AnnounceSend(link_index, count, time_ns)

    @property
    def published(self) -> int:
        """Messages published on every flow so far."""
        return sum(flow.published for flow in self._flows.values())

    @property
    def due(self) -> int:
        """Deliveries that came due on every flow so far."""
        return sum(flow.due for flow in self._flows.values())

    def settled(self) -> bool:
        """Every message published is recorded, every one due is seen delivered."""
        return all(flow.settled() for flow in self._flows.values())

    def give_up(self) -> None:
        """After a timeout: count what did not come as come."""
        for flow in self._flows.values():
            flow.give_up()

    def next_due(self) -> list[int]:
        """The next delivery instant [ns] of each flow that has one announced."""
        return [due for flow in self._flows.values() if (due := flow.next_due()) is not None]

    def take_due(self, event_ns: int) -> int:
        """The deliveries at ``event_ns`` [ns] come due on every flow; how many."""
        return sum(flow.take_due(event_ns) for flow in self._flows.values())

    def newest_delivered(self, link_index: int | None) -> int | None:
        """The newest stamp [ns] delivered on flow ``link_index`` (None: none, or no flow)."""
        flow = None if link_index is None else self._flows.get(link_index)
        return None if flow is None else flow.newest_delivered
