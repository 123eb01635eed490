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
  the discs' state of k h); once every feedback flow is accounted for (below), the
  tick's manifest (:class:`~unicycle_sim.actions.PublishManifest`: the newest odometry
  and disc-state stamps delivered by k h and the echoes published; the controller
  solves the tick only once it holds them); wait for the controller's status of
  tick k (it reports a tick it skips without odometry too). Before the first tick
  the clock stays at 0 and the odometry, clock and manifest of 0 are repeated every
  ``handshake_period`` until the controller answers tick 0 (the handshake; with
  odometry over the link only the clock and the manifest: a repeat through the link
  would draw from its stream);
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
delivered message. At a tick it waits for the records of the tick's own messages and,
if one is delivered at the tick itself (zero delay), until the plant sees it, before
the manifest: a message delivered at ``k h`` is seen by tick k (the batch loop's rule,
``arrival <= t_k``).

Each wait ends after ``timeout`` (``handshake_timeout``) wall seconds with a
:class:`Warn`: a lost message cannot hang the run.
"""

from __future__ import annotations

import bisect

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    AnnounceSend,
    Finish,
    LogProgress,
    PublishClock,
    PublishManifest,
    PublishObstacles,
    PublishOdometry,
    Start,
    Warn,
)
from unicycle_sim.flows import FeedbackFlows
from unicycle_sim.lockstep_config import LockstepConfig, Wait
from wifi_nmpc_common.tick_manifest import TickManifest
from wifi_nmpc_common.wire import CMD_LINK, ODOM_LINK, ns_to_seconds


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
        self._echoes = 0  # command echoes the plant published (the robot's reports)
        # feedback flows over the link, by link index (odometry: link 1)
        links = [ODOM_LINK] if config.odom_through_link else []
        self._flows = FeedbackFlows(links + [i for i in [config.obstacles_link] if i is not None])
        self._manifest_tick: int | None = None  # the tick whose manifest is still to come
        self._manifest_zero: PublishManifest | None = None  # tick 0's (the handshake repeats)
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

    def on_command(self, echoed: bool = False) -> None:
        """A Twist reached the plant (applied or rejected; ``echoed``: its echo was published
        before the step that follows, the manifest counts it)."""
        self._cmds_received += 1
        self._echoes += int(echoed)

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
            actions += [self._manifest_zero] if self._manifest_zero is not None else []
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
        if self._manifest_tick is not None:  # the tick's feedback is out: its manifest next
            return actions + self._manifest_step(wall)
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
        else:
            actions += [*self._odometry(0), PublishClock(0)]
        self._handshake_next = wall + self.config.handshake_period
        if self.config.moving_obstacles:
            actions += self._obstacles(0)
        self._next_tick = 1
        self._next_odom_ns = self.config.odom_period_ns
        self._manifest_tick = 0
        return actions + self._manifest_step(wall)

    def _manifest_step(self, wall: float) -> list[Action]:
        """After tick k's feedback went out: wait until every flow is accounted for (records
        in; a delivery at the tick itself seen), then the manifest; then wait for the status.
        """
        tick = self._manifest_tick
        assert tick is not None
        timeout = self.config.handshake_timeout if tick == 0 else self.config.timeout
        self._set_deadline(wall, timeout)
        if not self._flows.settled():
            self._waiting = Wait("flow_record", self._flows.published)
            return []
        if self._flows.take_due(self._now_ns):  # zero delay: seen by the tick (arrival <= t_k)
            self._waiting = Wait("flow_delivery", self._flows.due)
            return []
        self._manifest_tick = None
        config = self.config
        odometry = (
            self._flows.newest_delivered(ODOM_LINK) if config.odom_through_link else self._now_ns
        )
        obstacles = None
        if config.moving_obstacles:
            link = config.obstacles_link
            obstacles = self._now_ns if link is None else self._flows.newest_delivered(link)
        manifest = TickManifest(self._now_ns, odometry, obstacles, self._echoes)
        action = PublishManifest(manifest)
        if tick == 0:
            self._manifest_zero = action  # the handshake repeats it with the clock
        self._waiting = Wait("status", tick)
        return [action]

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
        return [] if link_index is None else [self._flows.publish(link_index, time_ns)]

    def _wait_done(self) -> bool:
        waiting = self._waiting
        if waiting is None:
            return True
        if waiting.kind == "status":
            return self._last_status_tick >= waiting.value and self._flows.settled()
        if waiting.kind == "record":
            return self._records_seen >= waiting.value
        if waiting.kind in ("flow_record", "flow_delivery"):
            return self._flows.settled()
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
            self._flows.give_up()

    def _next_event(self, wall: float) -> list[Action]:
        config = self.config
        tick_ns = self._next_tick * config.dt_ns
        send = self._pending_send
        candidates = [tick_ns, self._next_odom_ns]
        if send is not None:
            candidates.append(send[0])
        if self._deliveries:
            candidates.append(self._deliveries[0])
        flow_due = self._flows.next_due()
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
            self._flows.take_due(event_ns)
            actions.append(PublishClock(event_ns))
            self._waiting = Wait("flow_delivery", self._flows.due)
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
            if self._next_tick % config.progress_every == 0:
                actions.append(LogProgress())
            # the tick's manifest, then its status (the controller answers every tick, a
            # tick it skips too)
            self._manifest_tick = self._next_tick
            self._next_tick += 1
            return actions + self._manifest_step(wall)
        if self._flows:
            # know when the link delivers what was published before the clock moves on
            self._waiting = Wait("flow_record", self._flows.published)
        return actions

    def _advance(self, time_ns: int) -> AdvanceTo:
        self._now_ns = time_ns
        return AdvanceTo(time_ns)
