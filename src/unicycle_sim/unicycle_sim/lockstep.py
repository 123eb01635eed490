"""The lockstep of simulated time (pure core): which instant comes next, what to wait for.

In simulated time the plant node owns ``/clock``. :class:`Lockstep` decides, event by
event, when the clock moves and where it stops (the graph never outruns the controller
or the link emulator). The node tells it what
arrived (``on_status``, ``on_record``, ``on_command``, ``on_odometry_delivered``), then
calls :meth:`Lockstep.step` with the wall time while :meth:`Lockstep.due` (and from a
slow timer for the start and deadlines); a step returns the actions to carry out
(:mod:`unicycle_sim.actions`), in order, or nothing while it waits.

The instants, on the simulated clock (every time an integer in [ns]):
- **tick** k (k h): odometry and ``/clock`` at k h (then, with ``moving_obstacles``,
  the discs' state of k h); wait for the controller's status of tick k (it reports
  a tick it skips without odometry too). Before the first tick the clock stays at
  0 and the odometry and clock of 0 are repeated every ``handshake_period`` until
  the controller answers tick 0 (the handshake; with odometry over the link only
  the clock: a repeat through the link would draw from its stream);
- **send** (the status's ``send_time``): ``/clock``; wait for the link's record
  of every command sent so far (one per status);
- **delivery** of a command (the record's ``delivery_time``): ``/clock``; wait
  for the Twist to reach the plant;
- **odometry** instants (every ``odom_period``): odometry, and ``/clock`` only with
  ``clock_at_odometry`` or odometry over the link (nobody waits at an odometry
  instant: without, the clock jumps from event to event); further links'
  deliveries: ``/clock`` only.

With ``odom_through_link`` the odometry crosses link 1, with ``obstacles_link``
the discs' state that link, before it reaches the controller (the clock first at
an instant: the link stamps the arrival with it). Each is a
:class:`~unicycle_sim.flows.FeedbackFlow`: the clock stops at each publication
until the link's record arrives, and at each delivery until the plant sees the
delivered message; it moves past a tick only once every flow is accounted for.

Each wait ends after ``timeout`` (``handshake_timeout``) wall seconds with a
:class:`Warn`: a lost message cannot hang the run.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    AnnounceSend,
    Finish,
    LogProgress,
    PublishClock,
    PublishObstacles,
    PublishOdometry,
    Start,
    Warn,
)
from unicycle_sim.flows import FeedbackFlow
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.wire import CMD_LINK, ODOM_LINK, ns_to_seconds

WaitKind = Literal["status", "record", "delivery", "flow_record", "flow_delivery"]


@dataclass(frozen=True)
class LockstepConfig:
    """Timing of the lockstep.

    Attributes:
        dt_ns: control period h [ns] (ticks at k h).
        odom_period_ns: odometry period [ns].
        end_ns: end of the run [ns] on the simulated clock; None: never.
        timeout: wall time one wait may last before the lockstep goes on [s].
        odom_through_link: the odometry reaches the controller over link 1.
        moving_obstacles: publish the moving discs' state at each tick.
        obstacles_link: the link index their state crosses (None: none).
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
    moving_obstacles: bool = False
    obstacles_link: int | None = None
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
    Twists at the plant; ``flow_record`` / ``flow_delivery``: every feedback message
    published so far recorded by its link and every one due so far delivered
    (``value``: messages published / deliveries due, for the log).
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
        # feedback flows over the link: link index -> flow (odometry: link 1)
        self._flows: dict[int, FeedbackFlow] = {}
        if config.odom_through_link:
            self._flows[ODOM_LINK] = FeedbackFlow()
        if config.obstacles_link is not None:
            self._flows[config.obstacles_link] = FeedbackFlow()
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
        self._sends = 0  # commands sent so far (their send instants announced)
        self._given_up: set[int] = set()  # ticks whose status wait timed out
        self._late: list[Action] = []  # announcements of late commands, for the next step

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
        """The controller reported tick ``tick``, its command leaving at ``send_ns`` [ns]
        (None: a tick skipped without odometry, nothing sent).

        A status that comes after its wait timed out: its command leaves late, its send
        instant is announced at once (the link pairs packets and instants by number).
        """
        self._last_status_tick = max(self._last_status_tick, tick)
        if send_ns is None:
            return
        self._statuses_seen += 1  # one per command sent
        if tick in self._given_up:
            self._given_up.discard(tick)
            self._late.append(AnnounceSend(CMD_LINK, self._sends, max(send_ns, self._now_ns)))
            self._sends += 1
        else:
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
        flow = self._flows.get(link_index)
        if flow is not None:
            flow.on_record(seq, delivery_ns, self._now_ns)
            return []
        if delivery_ns is not None and delivery_ns >= self._now_ns:
            bisect.insort(self._other_deliveries, delivery_ns)
        return []

    def on_command(self) -> None:
        """A Twist reached the plant (applied or rejected)."""
        self._cmds_received += 1

    def on_odometry_delivered(self, stamp_ns: int) -> None:
        """The plant saw the odometry stamped ``stamp_ns`` [ns] on link 1's output."""
        if self.config.odom_through_link:
            self.on_delivered(ODOM_LINK, stamp_ns)

    def on_delivered(self, link_index: int, stamp_ns: int) -> None:
        """The plant saw the message stamped ``stamp_ns`` [ns] on link ``link_index``'s output."""
        flow = self._flows.get(link_index)
        if flow is not None:
            flow.on_delivered(stamp_ns)

    def due(self, wall: float) -> bool:
        """After the start: a :meth:`step` at wall time ``wall`` [s] acts (no need to poll)."""
        if not self._started or self._finished:
            return False
        done = self._wait_done() or bool(self._late)
        return done or wall >= self._wait_deadline or self._repeat_due(wall)

    def _repeat_due(self, wall: float) -> bool:
        """The handshake publishes clock and odometry 0 again (the controller has not answered)."""
        return (
            self._waiting == Wait("status", 0)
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
        actions, self._late = actions + self._late, []  # late commands' send instants
        if self._repeat_due(wall):
            # handshake: keep clock 0 (and odometry 0 unless it crosses the link: a repeat
            # would draw from its stream) coming until the controller answered tick 0
            link = self.config.odom_through_link
            actions += [PublishClock(0)] if link else [*self._odometry(0), PublishClock(0)]
            self._handshake_next = wall + self.config.handshake_period
        if not self._wait_done():
            if wall < self._wait_deadline:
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
            send_ns = self._status_send_ns.pop(tick, None)  # None: skipped, nothing sent
            if send_ns is not None:
                self._pending_send = (max(send_ns, self._now_ns), tick)
        self._waiting = None
        actions += self._next_event(wall)
        return actions

    def _start(self, wall: float) -> list[Action]:
        self._started = True
        self._now_ns = 0
        actions: list[Action] = [Start(0)]
        if self.config.odom_through_link:
            # once, the clock first (the link stamps the arrival with it); the handshake
            # repeats only the clock
            actions += [PublishClock(0), *self._odometry(0)]
            self._handshake_next = wall + self.config.handshake_period
        if self.config.moving_obstacles:
            actions += self._obstacles(0)
        self._waiting = Wait("status", 0)
        self._set_deadline(wall, self.config.handshake_timeout)
        self._next_tick = 1
        self._next_odom_ns = self.config.odom_period_ns
        return actions

    def _set_deadline(self, wall: float, timeout: float) -> None:
        self._wait_timeout = timeout
        self._wait_deadline = wall + timeout

    def _odometry(self, time_ns: int) -> list[Action]:
        """The odometry of ``time_ns`` (over the link: its send instant announced first)."""
        self._last_odom_ns = time_ns
        announce = self._publish_on(ODOM_LINK if self.config.odom_through_link else None, time_ns)
        return [*announce, PublishOdometry(time_ns)]

    def _obstacles(self, time_ns: int) -> list[Action]:
        """The discs' state of ``time_ns`` (over the link: its send instant announced first)."""
        return [*self._publish_on(self.config.obstacles_link, time_ns), PublishObstacles(time_ns)]

    def _publish_on(self, link_index: int | None, time_ns: int) -> list[Action]:
        """A feedback message of ``time_ns`` goes into flow ``link_index`` (None: no flow)."""
        if link_index is None:
            return []
        flow = self._flows[link_index]
        count = flow.published
        flow.publish(time_ns)
        return [AnnounceSend(link_index, count, time_ns)]

    def _flows_settled(self) -> bool:
        """Every feedback message published is recorded, every one due is delivered."""
        return all(flow.settled() for flow in self._flows.values())

    def _wait_done(self) -> bool:
        waiting = self._waiting
        if waiting is None:
            return True
        if waiting.kind == "status":
            return self._last_status_tick >= waiting.value and self._flows_settled()
        if waiting.kind == "record":
            return self._records_seen >= waiting.value
        if waiting.kind in ("flow_record", "flow_delivery"):
            return self._flows_settled()
        return self._cmds_received >= waiting.value  # "delivery"

    def _give_up(self) -> None:
        """After a timeout: count what did not come as come (later waits do not stall)."""
        waiting = self._waiting
        if waiting is None:
            return
        if waiting.kind == "delivery":
            self._cmds_received = max(self._cmds_received, waiting.value)
        if waiting.kind == "status" and self._last_status_tick < waiting.value:
            self._given_up.add(waiting.value)
        if waiting.kind != "record":
            for flow in self._flows.values():
                flow.give_up()

    def _next_event(self, wall: float) -> list[Action]:
        config = self.config
        tick_ns = self._next_tick * config.dt_ns
        send = self._pending_send
        candidates = [tick_ns, self._next_odom_ns]
        if send is not None:
            candidates.append(send[0])
        if self._deliveries:
            candidates.append(self._deliveries[0])
        flow_due = [due for flow in self._flows.values() if (due := flow.next_due()) is not None]
        candidates += flow_due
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
                actions += self._odometry(end_ns)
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
        if event_ns in flow_due:
            # the link publishes these messages when it sees this clock: the clock stays
            # until the plant sees them too (the controller then has them as well)
            for flow in self._flows.values():
                flow.take_due(event_ns)
            actions.append(PublishClock(event_ns))
            due = sum(flow.due for flow in self._flows.values())
            self._waiting = Wait("flow_delivery", due)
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
            # the link stamps the command with this instant (it may see the clock later)
            actions += [AnnounceSend(CMD_LINK, self._sends, event_ns), PublishClock(event_ns)]
            self._sends += 1
            # the link's record of every command sent so far (one per status)
            self._waiting = Wait("record", self._statuses_seen)
            return actions
        if event_ns in (self._next_odom_ns, tick_ns):
            if config.odom_through_link:  # the clock first: the link stamps the arrival with it
                actions += [PublishClock(event_ns), *self._odometry(event_ns)]
            elif event_ns == tick_ns or config.clock_at_odometry:
                actions += [*self._odometry(event_ns), PublishClock(event_ns)]
            else:  # an odometry instant alone: nobody waits for the clock there
                actions += self._odometry(event_ns)
            while self._next_odom_ns <= event_ns:
                self._next_odom_ns += config.odom_period_ns
        else:
            actions.append(PublishClock(event_ns))
        if event_ns == tick_ns:
            if config.moving_obstacles:
                actions += self._obstacles(event_ns)  # after the clock, as the odometry
            # the controller answers every tick (a status for a tick it skips too)
            self._waiting = Wait("status", self._next_tick)
        elif self._flows:
            # know when the link delivers what was published before the clock moves on
            self._waiting = Wait("flow_record", sum(f.published for f in self._flows.values()))
        if event_ns == tick_ns:
            if self._next_tick % config.progress_every == 0:
                actions.append(LogProgress())
            self._next_tick += 1
        return actions

    def _advance(self, time_ns: int) -> AdvanceTo:
        self._now_ns = time_ns
        return AdvanceTo(time_ns)
