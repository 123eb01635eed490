"""The link emulator's delay line and node settings, without ROS (pure).

:class:`DelayLine` holds the packets in flight of every emulated hop: a packet
arrives at a node-clock instant [ns], the hop's scheduler gives its fate at
that instant on the model timeline (node clock minus ``origin_ns``), and the
line answers with the packet's :class:`~wifi_nmpc_common.wire.PacketRecord`
and whether to publish it at once; later packets wait in a heap, released in
due order (ties: arrival order) by :meth:`DelayLine.pop_due`. A packet is
dropped when the model drops it, when its delay is not finite, or when
``max_queue`` packets are already in flight. The node only moves bytes and
clocks around it (``link_emulator_node``).

Input overflow: a packet can also be lost before the line sees it, in the
node's DDS input history (keep-last ``depth``: overwritten when the node falls
behind; Fast DDS reports no sample-lost event for it). The node passes each
arrival's ``sender_seq``, the DDS publication sequence number the sender's
writer stamped on it (1, 2, ...; rclpy's message info), and a gap in it is a
packet the sender published and the link never saw: one record per missing
packet, reason ``INPUT_OVERFLOW``, arrival time = when the gap was seen, before
the arrival's own record. The first arrival of a hop sets the base (what the
sender published before it is counted apart, ``leading``, not as overflow: it
may predate the link's subscription); a sequence that does not increase means
several senders (or a restarted one) on the input: gaps are no longer counted
for that hop (``ambiguous``).

:class:`Releaser` puts a lock in front of the line and releases its packets
either from a clock callback (simulated time: exactly when the clock reaches
them) or from a thread on the wall clock (real time: it sleeps until a learnt
margin before a due time, ``wall_clock.SleepMargin``, and spins the rest,
measuring the lateness of each hand-over; after idle it warms the path first).
"""

from __future__ import annotations

import heapq
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from wifi6_link_emulator.node_settings import HopConfig, LinkNodeConfig, hop_defaults
from wifi6_link_emulator.wall_clock import SleepMargin, lateness_report, set_timer_slack
from wifi_nmpc_common.cpu_latency import CPU_LATENCY_DEVICE, request_cpu_latency
from wifi_nmpc_common.wire import (
    DropReason,
    PacketRecord,
    ns_to_seconds,
    seconds_to_ns,
)

# the node's settings live in node_settings and are importable from here as before
__all__ = [
    "Arrival",
    "DelayLine",
    "Hop",
    "HopConfig",
    "LinkNodeConfig",
    "Outcome",
    "Releaser",
    "Scheduler",
    "hop_defaults",
    "lateness_report",
]


class Outcome(Protocol):
    """What a scheduler says of one packet (``scheduler.PacketOutcome``)."""

    @property
    def delivered(self) -> bool: ...

    @property
    def delay(self) -> float: ...


class Scheduler(Protocol):
    """The latency model of one hop (``scheduler.LinkScheduler``)."""

    def transmit(self, arrival_time: float) -> Outcome: ...


_UNKNOWN_SEQ = 2**64 - 1  # rmw's RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED


@dataclass
class Hop:
    """One hop's model and counters (``scheduler`` None: the ideal link)."""

    index: int
    name: str
    scheduler: Scheduler | None
    seq: int = 0  # packets in (every arrival)
    delivered: int = 0
    dropped: int = 0  # every drop, whatever the reason
    dropped_by: dict[DropReason, int] = field(default_factory=dict)  # drops per reason
    sender_seq: int | None = None  # the last sender sequence number seen (None: none yet)
    leading: int = 0  # packets the sender published before the first arrival (not in)
    ambiguous: bool = False  # the sender sequence went back: gaps no longer counted

    def count_drop(self, reason: DropReason) -> None:
        """Count one dropped packet of ``reason``."""
        self.dropped += 1
        self.dropped_by[reason] = self.dropped_by.get(reason, 0) + 1


@dataclass(order=True)
class _Pending:
    due_ns: int
    order: int
    hop: int = field(compare=False)
    payload: bytes = field(compare=False)


@dataclass(frozen=True)
class Arrival:
    """What the line decided for one packet: its record, and whether it leaves now."""

    record: PacketRecord
    send_now: bool
    overflow: tuple[PacketRecord, ...] = ()  # input-overflow records of a sequence gap before it


class DelayLine:
    """Packets in flight over the hops; see the module docstring (not thread-safe).

    Args:
        hops: the hops, ``hops[i].index == i`` (the records' ``link_index``).
        max_queue: packets in flight before a new one is dropped.
        origin_ns: node-clock time of the model timeline's 0 [ns].
    """

    def __init__(self, hops: Sequence[Hop], max_queue: int, origin_ns: int = 0) -> None:
        self.hops = list(hops)
        self.max_queue = max_queue
        self.origin_ns = origin_ns
        self._queue: list[_Pending] = []
        self._order = 0

    def arrive(
        self, hop_index: int, payload: bytes, now_ns: int, sender_seq: int | None = None
    ) -> Arrival:
        """A packet enters hop ``hop_index`` at node time ``now_ns`` [ns].

        ``sender_seq``: its sender's sequence number (see the module; None, 0 or
        ``2**64 - 1``: unknown).
        """
        hop = self.hops[hop_index]
        arrival = ns_to_seconds(now_ns - self.origin_ns)
        overflow = self._overflow(hop, sender_seq, arrival)
        seq = hop.seq
        hop.seq += 1
        if hop.scheduler is None:
            delivered, delay = True, 0.0
        else:
            outcome = hop.scheduler.transmit(arrival)
            delivered, delay = bool(outcome.delivered), float(outcome.delay)
        reason = DropReason.NONE if delivered else DropReason.MODEL
        if delivered and not math.isfinite(delay):
            delivered, reason = False, DropReason.MODEL
        if delivered and len(self._queue) >= self.max_queue:
            delivered, reason = False, DropReason.QUEUE_CAP
        due_ns = now_ns + seconds_to_ns(delay) if delivered else now_ns
        record = PacketRecord(
            link_index=hop.index,
            seq=seq,
            arrival_time=arrival,
            delay=delay if delivered else math.nan,
            dropped=not delivered,
            delivery_time=ns_to_seconds(due_ns - self.origin_ns) if delivered else math.nan,
            clock_origin=ns_to_seconds(self.origin_ns),
            reason=reason,
        )
        if not delivered:
            hop.count_drop(reason)
            return Arrival(record, False, overflow)
        if due_ns <= now_ns:
            hop.delivered += 1
            return Arrival(record, True, overflow)
        heapq.heappush(self._queue, _Pending(due_ns, self._order, hop.index, bytes(payload)))
        self._order += 1
        return Arrival(record, False, overflow)

    def _overflow(
        self, hop: Hop, sender_seq: int | None, arrival: float
    ) -> tuple[PacketRecord, ...]:
        """Count and record the packets of a gap in the sender's sequence (see the module)."""
        if sender_seq is None or not 0 < sender_seq < _UNKNOWN_SEQ or hop.ambiguous:
            return ()  # unknown (rmw: 0 or RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED)
        last, hop.sender_seq = hop.sender_seq, sender_seq
        if last is None:
            hop.leading = max(0, sender_seq - 1)
            return ()
        if sender_seq <= last:
            hop.ambiguous = True
            return ()
        records = []
        for _ in range(sender_seq - last - 1):
            records.append(
                PacketRecord(
                    link_index=hop.index,
                    seq=hop.seq,
                    arrival_time=arrival,
                    delay=math.nan,
                    dropped=True,
                    delivery_time=math.nan,
                    clock_origin=ns_to_seconds(self.origin_ns),
                    reason=DropReason.INPUT_OVERFLOW,
                )
            )
            hop.seq += 1
            hop.count_drop(DropReason.INPUT_OVERFLOW)
        return tuple(records)

    def next_due_ns(self) -> int | None:
        """Due time of the next packet in flight [ns]; None when none is."""
        return self._queue[0].due_ns if self._queue else None

    def next_hop(self) -> int | None:
        """Hop index of the next packet in flight; None when none is."""
        return self._queue[0].hop if self._queue else None

    def pop_due(self, now_ns: int) -> list[tuple[int, bytes, int]]:
        """Every packet due at ``now_ns`` [ns], in due order: ``(hop index, payload, due_ns)``."""
        out = []
        while self._queue and self._queue[0].due_ns <= now_ns:
            item = heapq.heappop(self._queue)
            self.hops[item.hop].delivered += 1
            out.append((item.hop, item.payload, item.due_ns))
        return out

    @property
    def in_flight(self) -> int:
        """Packets waiting for their due time."""
        return len(self._queue)

    def in_flight_of(self, hop_index: int) -> int:
        """Packets of hop ``hop_index`` waiting for their due time."""
        return sum(1 for item in self._queue if item.hop == hop_index)

    def reconciles(self) -> bool:
        """Every hop: in = delivered + dropped (by reason) + in flight."""
        return all(
            h.seq == h.delivered + sum(h.dropped_by.values()) + self.in_flight_of(h.index)
            and h.dropped == sum(h.dropped_by.values())
            for h in self.hops
        )

    def summary(self) -> list[str]:
        """One line of counters per hop: in = delivered + dropped by reason + in flight."""
        lines = []
        for h in self.hops:
            reasons = ", ".join(
                f"{h.dropped_by.get(r, 0)} {r.name.lower()}" for r in DropReason if r
            )
            sender = (
                "; sender sequence ambiguous (several senders): input overflow not counted"
                if h.ambiguous
                else f"; {h.leading} sent before the first arrival"
            )
            lines.append(
                f"{h.name}: {h.seq} in = {h.delivered} delivered + {h.dropped} dropped "
                f"({reasons}) + {self.in_flight_of(h.index)} in flight at exit{sender}"
            )
        return lines


SPIN_WINDOW_NS = 300_000  # the release thread spins at most the last 0.3 ms before a due time
RT_SPIN_WINDOW_NS = 20_000  # ... and at least 20 us with SCHED_FIFO, 50 us without (wall_clock)
MAX_LATENESS_SAMPLES = 1_000_000
# after WARM_IDLE_NS without a release the publish path is cold (docs/performance.md): the
# thread runs ``warm(hop)`` WARM_LEAD_NS before the due time (if WARM_MIN_NS are left)
WARM_IDLE_NS = 10_000_000
WARM_LEAD_NS = 1_000_000
WARM_MIN_NS = 500_000


class Releaser:
    """A thread-safe :class:`DelayLine` whose packets leave through ``send(hop, payload)``.

    Args:
        line: the delay line.
        send: hands a due packet to the transport (the node's publisher).
        measure: record each release's lateness ``time.time_ns() - due`` [ns]
            (real time, where the node clock is the system clock).
        warm: called with the hop's index before a release after idle (real time; it
            must send nothing on the hop's output); None: no warm-up.
    """

    def __init__(
        self,
        line: DelayLine,
        send: Callable[[int, bytes], None],
        measure: bool = False,
        warm: Callable[[int], None] | None = None,
    ) -> None:
        self.line = line
        self._send = send
        self._measure = measure
        self._warm = warm
        self._last_release_ns = 0  # the release thread's last hand-over [ns]
        self.warmups = 0  # warm-up calls made
        self._latency_fd: int | None = None  # the CPU latency request held (wall_clock)
        self.lateness_ns: list[int] = []
        self._lock = threading.Condition()
        self._running = True
        self._thread: threading.Thread | None = None
        self.margin = SleepMargin(high_ns=SPIN_WINDOW_NS)  # the release thread's (wall_clock)

    def arrive(
        self, hop_index: int, payload: bytes, now_ns: int, sender_seq: int | None = None
    ) -> Arrival:
        """:meth:`DelayLine.arrive` under the lock (wakes the release thread)."""
        with self._lock:
            head = self.line.next_due_ns()
            arrival = self.line.arrive(hop_index, payload, now_ns, sender_seq)
            if self.line.next_due_ns() != head:  # due before the one the thread waits for
                self._lock.notify()
        return arrival

    @property
    def lock(self) -> threading.Condition:
        """The line's lock: hold it to change a hop's scheduler while packets arrive."""
        return self._lock

    def release(self, now_ns: int) -> None:
        """Send every packet due at ``now_ns`` [ns] (the clock callback calls it)."""
        with self._lock:
            due = self.line.pop_due(now_ns)
        for hop_index, payload, due_ns in due:
            now = time.time_ns()
            if self._measure and len(self.lateness_ns) < MAX_LATENESS_SAMPLES:
                # the release instant: the hand-over to the transport
                self.lateness_ns.append(now - due_ns)
            self._last_release_ns = now
            self._send(hop_index, payload)

    def start(
        self, priority: int = 0, warn: Callable[[str], None] = print, cpu_latency: int = -1
    ) -> None:
        """Release on the wall clock from a thread (SCHED_FIFO ``priority`` if > 0), holding a
        CPU wake-up latency request of ``cpu_latency`` [us] until :meth:`stop` (>= 0)."""
        if cpu_latency >= 0:
            self._latency_fd = request_cpu_latency(cpu_latency)
            if self._latency_fd is None:
                warn(f"cpu_latency not applied: {CPU_LATENCY_DEVICE} not writable")
        self._thread = threading.Thread(target=self._loop, args=(priority, warn), daemon=True)
        self._thread.start()

    def _loop(self, priority: int, warn: Callable[[str], None]) -> None:
        # time.time_ns() is the node's clock in real time (cheaper than Clock.now()).
        margin = self.margin
        set_timer_slack()
        if priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                margin.low_ns = RT_SPIN_WINDOW_NS
            except (PermissionError, OSError) as error:
                warn(f"realtime_priority not applied: {error}")
        warmed_for = -1  # the due time of the last warm-up [ns]
        while self._running:
            warm_hop: int | None = None
            with self._lock:
                while self._running and self.line.next_due_ns() is None:
                    self._lock.wait(0.5)
                due_ns = self.line.next_due_ns()
                if not self._running or due_ns is None:
                    return
                now = time.time_ns()
                cold = now - self._last_release_ns > WARM_IDLE_NS and warmed_for != due_ns
                if self._warm is not None and cold and due_ns - now >= WARM_MIN_NS:
                    if due_ns - WARM_LEAD_NS > now:  # sleep to the warm-up (or a sooner packet)
                        self._lock.wait(ns_to_seconds(due_ns - WARM_LEAD_NS - now))
                        continue
                    warm_hop, warmed_for = self.line.next_hop(), due_ns
                else:
                    wake_ns = due_ns - margin.ns
                    if wake_ns > now:
                        # sleep until the margin (woken early by a packet due sooner)
                        if not self._lock.wait(ns_to_seconds(wake_ns - now)):
                            margin.observe(time.time_ns() - wake_ns)
                        continue
            if warm_hop is not None and self._warm is not None:
                self._warm(warm_hop)  # outside the lock: arrivals go on
                self.warmups += 1
                continue
            while time.time_ns() < due_ns:
                pass
            self.release(time.time_ns())

    def stop(self) -> list[str]:
        """Stop the thread; the lateness report (if measured) and the hops' counters."""
        self._running = False
        with self._lock:
            self._lock.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._latency_fd is not None:  # drop the CPU latency request
            os.close(self._latency_fd)
            self._latency_fd = None
        report = [lateness_report(self.lateness_ns)] if self.lateness_ns else []
        if self._thread is not None:
            report.append(f"{self.margin.report()}; {self.warmups} warm-ups")
        return report + self.line.summary()
