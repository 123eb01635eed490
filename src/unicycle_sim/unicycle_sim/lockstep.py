"""The lockstep of simulated time (pure core): which instant comes next, what to wait for.

In simulated time the plant node owns ``/clock``. :class:`Lockstep` decides, event by
event, when the clock moves and where it stops (the graph never outruns the controller
or the link emulator). The node tells it what
arrived (``on_status``, ``on_record``, ``on_command``, ``on_odometry_delivered``), then
calls :meth:`Lockstep.step` with the wall time while :meth:`Lockstep.due` (and from a
slow timer for the start and deadlines); a step returns the actions to carry out
(:mod:`unicycle_sim.actions`), in order, or nothing while it waits.

The instants, on the simulated clock (every time an integer in [ns]):
- **tick** k (k h): odometry and ``/clock`` at k h; wait for the controller's
  status of tick k. Before the first tick the clock stays at 0 and the
  odometry and clock of 0 are repeated every ``handshake_period`` until the
  controller answers tick 0 (the handshake);
- **send** (the status's ``send_time``): ``/clock``; wait for the link's record
  of every command sent so far (one per status);
- **delivery** of a command (the record's ``delivery_time``): ``/clock``; wait
  for the Twist to reach the plant;
- **odometry** instants (every ``odom_period``): odometry, and ``/clock`` only with
  ``clock_at_odometry`` or odometry over the link (nobody waits at an odometry
  instant: without, the clock jumps from event to event); further links'
  deliveries: ``/clock`` only.

With ``odom_through_link`` the odometry crosses link 1 before it reaches the
controller. Then the clock stops at each odometry instant until link 1's
record of it arrives (delivered at ``delivery_time``, or dropped), and at each
odometry delivery until the plant itself sees the delivered odometry on the
link's output; it moves past a tick only once every odometry published so far
is accounted for. The handshake runs at the delivery of the odometry of t0
(the controller's tick 0 comes with it): the clock stays there until the
controller answers tick 0. If it does not within ``handshake_period`` (the
link dropped that odometry, or it was lost because the controller had not yet
discovered the link's output), the odometry of t0 is published again at the
current time, and the clock moves on only up to its delivery; each repeat waits
twice as long as the one before (a slow discovery must cost few repeats). No
wait for a tick's status before the controller's first status (without odometry
it skips its ticks).

Each wait ends after ``timeout`` (``handshake_timeout``) wall seconds with a
:class:`Warn`: a lost message cannot hang the run.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass
from typing import Literal

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    Finish,
    LogProgress,
    PublishClock,
    PublishOdometry,
    Start,
    Warn,
)
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.wire import CMD_LINK, ODOM_LINK, ns_to_seconds

WaitKind = Literal["status", "record", "delivery", "odom_record", "odom_delivery", "handshake"]


@dataclass(frozen=True)
class LockstepConfig:
    """Timing of the lockstep.

    Attributes:
        dt_ns: control period h [ns] (ticks at k h).
        odom_period_ns: odometry period [ns].
        end_ns: end of the run [ns] on the simulated clock; None: never.
        timeout: wall time one wait may last before the lockstep goes on [s].
        odom_through_link: the odometry reaches the controller over link 1.
        handshake_period: wall time between the handshake's repeats [s].
        handshake_timeout: wall time the start may wait for the controller [s].
        progress_every: a :class:`LogProgress` every this many ticks.
        clock_at_odometry: also publish ``/clock`` at odometry instants between events.
    """

    dt_ns: int
    odom_period_ns: int
    end_ns: int | None = None
    timeout: float = 2.0
    odom_through_link: bool = False
    handshake_period: float = 0.2
    handshake_timeout: float = 30.0
    progress_every: int = 20
    clock_at_odometry: bool = False

    def __post_init__(self) -> None:
        if self.dt_ns <= 0:
            raise ConfigError("lockstep.dt_ns", f"must be in (0, inf) ns, got {self.dt_ns}")
        if self.odom_period_ns <= 0:
            raise ConfigError(
                "lockstep.odom_period_ns", f"must be in (0, inf) ns, got {self.odom_period_ns}"
            )
        if self.end_ns is not None and self.end_ns <= 0:
            raise ConfigError("lockstep.end_ns", f"must be in (0, inf) ns, got {self.end_ns}")
        for name in ("timeout", "handshake_period", "handshake_timeout"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"lockstep.{name}", f"must be in (0, inf) s, got {value:g}")
        if self.progress_every < 1:
            raise ConfigError(
                "lockstep.progress_every", f"must be in [1, inf), got {self.progress_every}"
            )


@dataclass(frozen=True)
class Wait:
    """What the lockstep waits for before the clock moves on.

    ``status``: the controller's status of tick ``value``; ``record``: the
    command link's records of ``value`` commands; ``delivery``: ``value``
    Twists at the plant; ``odom_record`` / ``odom_delivery``: every odometry
    published so far recorded by link 1 and every one due so far delivered
    (``value``: odometry published / deliveries due, for the log);
    ``handshake``: the controller's first status, odometry over the link.
    """

    kind: WaitKind
    value: int

    def __str__(self) -> str:
        return f"({self.kind!r}, {self.value})"


class Lockstep:
    """Event-by-event simulated time for the plant node (see the module docstring)."""

    def __init__(self, config: LockstepConfig) -> None:
        self.config = config
        self._started = False
        self._finished = False
        self._now_ns = 0
        self._last_odom_ns: int | None = None
        # controller
        self._last_status_tick = -1
        self._status_send_ns: dict[int, int] = {}
        self._statuses_seen = 0
        # command link (link 0)
        self._records_seen = 0
        self._cmds_received = 0
        self._deliveries: list[int] = []  # due times [ns] of announced command deliveries
        self._deliveries_passed = 0
        # odometry link (link 1, odom_through_link)
        self._odom_stamps: list[int] = []  # stamps [ns] of the odometry published; index = seq
        self._odom_unrecorded: set[int] = set()  # seqs published, no record yet
        self._odom_deliveries: list[tuple[int, int]] = []  # (due [ns], stamp [ns]), sorted
        self._odom_awaited: Counter[int] = Counter()  # stamps due, not yet seen delivered
        self._odom_early: Counter[int] = Counter()  # stamps seen delivered before due
        self._odom_deliveries_due = 0
        self._odom_delivered_any = False
        self._handshake_deadline = 0.0
        self._handshake_abandoned = False
        self._handshake_repeats = 0
        # further links: stop the clock at their deliveries, wait for nobody
        self._other_deliveries: list[int] = []
        # schedule
        self._next_tick = 0
        self._next_odom_ns = 0
        self._waiting: Wait | None = None
        self._wait_timeout = config.timeout
        self._wait_deadline = self._handshake_next = 0.0
        self.timeouts = 0  # waits that ended by their timeout (the run is not lockstep then)
        self._pending_send: tuple[int, int] | None = None  # (send time [ns], tick)

    @property
    def started(self) -> bool:
        """The run has started (plant time 0 = simulated time 0)."""
        return self._started

    @property
    def finished(self) -> bool:
        """The run is over."""
        return self._finished

    @property
    def now_ns(self) -> int:
        """The simulated time [ns] the plant has been advanced to."""
        return self._now_ns

    @property
    def waiting(self) -> Wait | None:
        """What the lockstep waits for (None: nothing, the next poll moves on)."""
        return self._waiting

    def on_status(self, tick: int, send_ns: int | None) -> None:
        """The controller reported tick ``tick``, its command leaving at ``send_ns`` [ns]."""
        self._statuses_seen += 1  # one status per command sent
        self._last_status_tick = max(self._last_status_tick, tick)
        if send_ns is not None:
            self._status_send_ns[tick] = send_ns

    def on_record(self, link_index: int, seq: int, delivery_ns: int | None) -> list[Action]:
        """A per-packet record of link ``link_index`` (``/wifi/latency``).

        Args:
            link_index: the record's link (0: commands, 1: odometry).
            seq: the packet's number on its link (0, 1, ... in arrival order).
            delivery_ns: when the link delivers the packet [ns]; None: dropped.

        Returns:
            a :class:`Warn` when a command's delivery is announced for a time
            the clock has already passed.
        """
        if link_index == CMD_LINK:
            self._records_seen += 1
            if delivery_ns is None:
                return []
            if delivery_ns < self._now_ns:
                return [Warn(f"delivery at {ns_to_seconds(delivery_ns):.6f} s announced too late")]
            # zero delay (due now) too: the lockstep waits for that Twist before going on
            bisect.insort(self._deliveries, delivery_ns)
            return []
        if link_index == ODOM_LINK and self.config.odom_through_link:
            self._odom_unrecorded.discard(seq)
            if delivery_ns is None or not 0 <= seq < len(self._odom_stamps):
                return []
            if delivery_ns >= self._now_ns:
                # due now (zero delay) too: the link published it, the plant waits to see it
                bisect.insort(self._odom_deliveries, (delivery_ns, self._odom_stamps[seq]))
            return []
        if delivery_ns is not None and delivery_ns >= self._now_ns:
            bisect.insort(self._other_deliveries, delivery_ns)
        return []

    def on_command(self) -> None:
        """A Twist reached the plant (applied or rejected)."""
        self._cmds_received += 1

    def on_odometry_delivered(self, stamp_ns: int) -> None:
        """The plant saw the odometry stamped ``stamp_ns`` [ns] on link 1's output."""
        if not self.config.odom_through_link:
            return
        if self._odom_awaited[stamp_ns] > 0:
            self._odom_awaited[stamp_ns] -= 1
        else:
            self._odom_early[stamp_ns] += 1

    def due(self, wall: float) -> bool:
        """After the start: a :meth:`step` at wall time ``wall`` [s] acts (no need to poll)."""
        if not self._started or self._finished:
            return False
        return self._wait_done() or wall >= self._wait_deadline or self._repeat_due(wall)

    def _repeat_due(self, wall: float) -> bool:
        """The handshake publishes clock and odometry 0 again (the controller has not answered)."""
        return (
            not self.config.odom_through_link
            and self._waiting == Wait("status", 0)
            and self._last_status_tick < 0
            and wall >= self._handshake_next
        )

    def step(self, wall: float, ready: bool = True) -> list[Action]:
        """What to do now.

        Args:
            wall: the node's monotonic wall time [s].
            ready: the graph is connected and the run may start (read only
                before the start).

        Returns:
            the actions to carry out, in order; empty while waiting.
        """
        actions: list[Action] = []
        if not self._started:
            if not ready:
                return actions
            actions += self._start(wall)
        if self._finished:
            return actions
        if self._repeat_due(wall):
            # handshake: keep clock 0 and odometry 0 coming until the controller answered tick 0
            actions += [self._odometry(0), PublishClock(0)]
            self._handshake_next = wall + self.config.handshake_period
        if not self._wait_done():
            if wall < self._wait_deadline:
                return actions
            if self._waiting == Wait("handshake", 0) and wall < self._handshake_deadline:
                # no answer to the odometry of t0: publish it again, now
                self._odom_awaited.clear()
                self._handshake_repeats += 1
                actions.append(self._odometry(0))
                self._waiting = Wait("odom_record", len(self._odom_stamps))
                self._set_deadline(wall, self.config.timeout)
                return actions
            self.timeouts += 1
            actions.append(
                Warn(
                    f"lockstep: no {self._waiting} within {self._wait_timeout:g} s at "
                    f"t = {ns_to_seconds(self._now_ns):.3f} s; going on"
                )
            )
            self._give_up()
        if self._waiting is not None and self._waiting.kind == "status":
            # the tick was answered: its command leaves at the announced send time
            tick = self._waiting.value
            send_ns = self._status_send_ns.pop(tick, self._now_ns)
            self._pending_send = (max(send_ns, self._now_ns), tick)
        elif (
            self.config.odom_through_link
            and self._pending_send is None
            and 0 in self._status_send_ns
        ):
            # the handshake's answer, tick 0 (whenever it came): its command leaves then
            send_ns = self._status_send_ns.pop(0)
            self._pending_send = (max(send_ns, self._now_ns), 0)
        self._waiting = None
        actions += self._next_event(wall)
        return actions

    def _start(self, wall: float) -> list[Action]:
        self._started = True
        self._now_ns = 0
        actions: list[Action] = [Start(0)]
        if self.config.odom_through_link:
            # the controller sees odometry only once the link delivers it, i.e. once the
            # clock moves: the clock starts at once, the handshake waits at the delivery
            actions += [PublishClock(0), self._odometry(0)]
            self._waiting = Wait("odom_record", len(self._odom_stamps))
        else:
            self._waiting = Wait("status", 0)
        self._set_deadline(wall, self.config.handshake_timeout)
        self._handshake_deadline = wall + self.config.handshake_timeout
        self._next_tick = 1
        self._next_odom_ns = self.config.odom_period_ns
        return actions

    def _set_deadline(self, wall: float, timeout: float) -> None:
        self._wait_timeout = timeout
        self._wait_deadline = wall + timeout

    def _wait_handshake(self, wall: float) -> None:
        # each repeat waits twice as long as the one before: a slow discovery of the
        # link's output by the controller costs few repeats (each moves the clock on)
        self._waiting = Wait("handshake", 0)
        self._wait_timeout = self.config.handshake_timeout
        period = self.config.handshake_period * 2.0 ** min(self._handshake_repeats, 16)
        self._wait_deadline = min(wall + period, self._handshake_deadline)

    def _odometry(self, time_ns: int) -> PublishOdometry:
        self._last_odom_ns = time_ns
        if self.config.odom_through_link:
            self._odom_unrecorded.add(len(self._odom_stamps))
            self._odom_stamps.append(time_ns)
        return PublishOdometry(time_ns)

    def _odom_settled(self) -> bool:
        """Every odometry published is recorded by link 1, every one due is delivered."""
        return not self._odom_unrecorded and self._odom_awaited.total() == 0

    def _in_handshake(self) -> bool:
        """Odometry over the link, and the controller has not answered yet."""
        return (
            self.config.odom_through_link
            and self._last_status_tick < 0
            and not self._handshake_abandoned
        )

    def _expect_status(self) -> bool:
        """Odometry over the link: the controller has a state, so it answers every tick."""
        if self._last_status_tick >= 0:
            return True
        return self._handshake_abandoned and self._odom_delivered_any

    def _wait_done(self) -> bool:
        waiting = self._waiting
        if waiting is None:
            return True
        if waiting.kind in ("status", "handshake"):
            odom_known = not self.config.odom_through_link or self._odom_settled()
            return self._last_status_tick >= waiting.value and odom_known
        if waiting.kind == "record":
            return self._records_seen >= waiting.value
        if waiting.kind in ("odom_record", "odom_delivery"):
            return self._odom_settled()
        return self._cmds_received >= waiting.value  # "delivery"

    def _give_up(self) -> None:
        """After a timeout: count what did not come as come (later waits do not stall)."""
        waiting = self._waiting
        if waiting is None:
            return
        if waiting.kind == "delivery":
            self._cmds_received = max(self._cmds_received, waiting.value)
        if waiting.kind == "handshake":
            self._handshake_abandoned = True
        if self.config.odom_through_link and waiting.kind != "record":
            self._odom_unrecorded.clear()
            self._odom_awaited.clear()

    def _next_event(self, wall: float) -> list[Action]:
        config = self.config
        if self._in_handshake() and all(stamp != 0 for _, stamp in self._odom_deliveries):
            # no odometry of t0 on its way to the controller: hold the clock (the
            # handshake publishes it again)
            self._wait_handshake(wall)
            return []
        tick_ns = self._next_tick * config.dt_ns
        send = self._pending_send
        candidates = [tick_ns, self._next_odom_ns]
        if send is not None:
            candidates.append(send[0])
        if self._deliveries:
            candidates.append(self._deliveries[0])
        if self._odom_deliveries:
            candidates.append(self._odom_deliveries[0][0])
        while self._other_deliveries and self._other_deliveries[0] <= self._now_ns:
            self._other_deliveries.pop(0)
        if self._other_deliveries:
            candidates.append(self._other_deliveries[0])
        event_ns = min(candidates)
        end_ns = config.end_ns
        if end_ns is not None and event_ns >= end_ns:
            actions: list[Action] = [self._advance(end_ns)]
            if self._last_odom_ns != end_ns:
                # the last sample; no /clock at end_time, so no tick happens there
                # (ticks 0 .. steps-1, as in the batch loop)
                actions.append(self._odometry(end_ns))
            self._finished = True
            actions.append(Finish())
            return actions
        actions = [self._advance(event_ns)]
        self._set_deadline(wall, config.timeout)
        if self._deliveries and self._deliveries[0] == event_ns:
            # deliveries first: the link publishes when it sees the clock reach them
            count = 0
            while self._deliveries and self._deliveries[0] == event_ns:
                self._deliveries.pop(0)
                count += 1
            self._deliveries_passed += count
            actions.append(PublishClock(event_ns))
            self._waiting = Wait("delivery", self._deliveries_passed)
            return actions
        if self._odom_deliveries and self._odom_deliveries[0][0] == event_ns:
            # the link publishes these odometry messages when it sees this clock: the clock
            # stays until the plant sees them too (the controller then has them as well)
            stamps = []
            while self._odom_deliveries and self._odom_deliveries[0][0] == event_ns:
                stamps.append(self._odom_deliveries.pop(0)[1])
            for stamp in stamps:
                if self._odom_early[stamp] > 0:
                    self._odom_early[stamp] -= 1
                else:
                    self._odom_awaited[stamp] += 1
            self._odom_deliveries_due += len(stamps)
            self._odom_delivered_any = True
            actions.append(PublishClock(event_ns))
            if 0 in stamps and self._in_handshake():
                # the odometry of t0: the controller's tick 0 comes with it
                self._wait_handshake(wall)
            else:
                self._waiting = Wait("odom_delivery", self._odom_deliveries_due)
            return actions
        if self._other_deliveries and self._other_deliveries[0] == event_ns:
            self._other_deliveries.pop(0)
            if event_ns not in (tick_ns, self._next_odom_ns) and not (
                send is not None and send[0] == event_ns
            ):
                actions.append(PublishClock(event_ns))
                return actions
        if send is not None and send[0] == event_ns:
            self._pending_send = None
            actions.append(PublishClock(event_ns))
            # the link's record of every command sent so far (one per status)
            self._waiting = Wait("record", self._statuses_seen)
            return actions
        if event_ns in (self._next_odom_ns, tick_ns):
            if config.odom_through_link:  # the clock first: the link stamps the arrival with it
                actions += [PublishClock(event_ns), self._odometry(event_ns)]
            elif event_ns == tick_ns or config.clock_at_odometry:
                actions += [self._odometry(event_ns), PublishClock(event_ns)]
            else:  # an odometry instant alone: nobody waits for the clock there
                actions.append(self._odometry(event_ns))
            while self._next_odom_ns <= event_ns:
                self._next_odom_ns += config.odom_period_ns
        else:
            actions.append(PublishClock(event_ns))
        if config.odom_through_link and (event_ns != tick_ns or not self._expect_status()):
            # know when the link delivers this odometry before the clock moves on; at a
            # tick before the controller's first status it has no state and skips the
            # tick: no status to wait for
            self._waiting = Wait("odom_record", len(self._odom_stamps))
        elif event_ns == tick_ns:
            self._waiting = Wait("status", self._next_tick)
        if event_ns == tick_ns:
            if self._next_tick % config.progress_every == 0:
                actions.append(LogProgress())
            self._next_tick += 1
        return actions

    def _advance(self, time_ns: int) -> AdvanceTo:
        self._now_ns = time_ns
        return AdvanceTo(time_ns)
