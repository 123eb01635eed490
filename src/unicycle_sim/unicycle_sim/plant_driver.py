"""The plant node's logic without ROS: commands and ticks in, actions out (pure).

:class:`PlantDriver` owns the :class:`~unicycle_sim.plant.UnicyclePlant` and
its time origin t0 (node time of plant time 0). It checks each Twist
(:func:`twist_problem`: finite, planar, within the speed limits) before the
plant applies it at its arrival time, and runs the clock in one of two modes:

- real time (:meth:`PlantDriver.on_realtime_tick`, at the odometry rate on the
  node clock): start once the graph is ready, advance the plant to now, publish
  odometry, log progress every 2 s, finish at ``end_time``;
- lockstep simulated time: the :class:`~unicycle_sim.lockstep.Lockstep`
  decides; the driver carries out its :class:`~unicycle_sim.lockstep.AdvanceTo`
  and passes the rest on. It steps after each event the lockstep waits for
  (``on_status``, ``on_record``, ``on_command``, ``on_delivered``)
  as long as a step acts, and from a slow timer (``PlantDriver.TIMER_PERIOD``,
  :meth:`PlantDriver.on_lockstep_timer`) for
  the start, the deadlines and the handshake's repeats: no polling.

The plant is integrated only up to where its state is needed (an odometry, a
command's arrival), not at every instant the clock stops: its segments, and so
its process-noise draws, are those of the batch loop. The odometry of one instant
is measured once (a repeat publishes the same measurement: no further noise draw).
With moving discs (``moving``) their true state at an instant is
:meth:`PlantDriver.obstacle_state` (published at each tick, in real time with each
odometry).

What is left for the node (publishing odometry, ``/clock``, the world, logging,
stopping) comes back as :mod:`unicycle_sim.actions`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    Finish,
    LogProgress,
    PublishObstacles,
    PublishOdometry,
    ReportCommand,
    Start,
    Warn,
)
from unicycle_sim.lockstep import Lockstep
from unicycle_sim.lockstep_config import Wait
from unicycle_sim.plan_buffer import PlanError, StampedPlan
from unicycle_sim.plant import FloatArray, UnicyclePlant
from unicycle_sim.plant_settings import PlantNodeConfig
from unicycle_sim.wait_profile import WaitProfile
from wifi_nmpc_common.wire import (
    LATENCY_TOPIC,
    NS,
    ODOM_TOPIC,
    STATUS_TOPIC,
    command_topics,
    ns_to_seconds,
    seconds_to_ns,
    stamp_to_ns,
)
from wifi_nmpc_common.world.moving import MovingObstacle, ObstacleObservation, observe
from wifi_nmpc_common.world.world import World

Twist6 = tuple[Sequence[float], Sequence[float]]
"""A Twist as (linear x/y/z, angular x/y/z)."""


def twist_vectors(message: Any) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(linear x/y/z, angular x/y/z) of a geometry_msgs/Twist (read duck-typed)."""
    linear, angular = message.linear, message.angular
    return (linear.x, linear.y, linear.z), (angular.x, angular.y, angular.z)


def plan_points(points: Sequence[Any]) -> tuple[list[float], list[Twist6]]:
    """(time_from_start [s], Twist) of a MultiDOFJointTrajectory's points (duck-typed;
    a point without velocities counts as a zero Twist)."""
    offsets = [stamp_to_ns(p.time_from_start) / NS for p in points]
    zero: Twist6 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    twists: list[Twist6] = [
        twist_vectors(p.velocities[0]) if p.velocities else zero for p in points
    ]
    return offsets, twists


PROGRESS_PERIOD = 2.0  # [s] plant time between progress lines in real time
_PLANAR_TOLERANCE = 1e-9


def twist_problem(
    linear: Sequence[float], angular: Sequence[float], max_linear: float, max_angular: float
) -> str:
    """Why a Twist (``linear``, ``angular`` x/y/z) cannot drive a unicycle, or "" if it can."""
    values = (*linear, *angular)
    if not all(math.isfinite(v) for v in values):
        return f"non-finite component in {values}"
    if any(abs(v) > _PLANAR_TOLERANCE for v in (linear[1], linear[2], angular[0], angular[1])):
        return "non-planar component (linear.y/z or angular.x/y not 0)"
    if abs(linear[0]) > max_linear:
        return f"linear.x = {linear[0]:g} m/s beyond max_linear_speed {max_linear:g}"
    if abs(angular[2]) > max_angular:
        return f"angular.z = {angular[2]:g} rad/s beyond max_angular_speed {max_angular:g}"
    return ""


def reference_poses(world: World, dt_ns: int, t0_ns: int) -> list[tuple[int, float, float, float]]:
    """One lap of the reference every ``dt_ns``: ``(stamp [ns], x [m], y [m], yaw [rad])``."""
    times = np.arange(0.0, float(world.config.reference.period) + 1e-9, ns_to_seconds(dt_ns))
    return [
        (t0_ns + seconds_to_ns(float(t)), float(s[0]), float(s[1]), float(s[2]))
        for t, s in zip(times, world.reference.states(times), strict=True)
    ]


class PlantDriver:
    """The plant node's decisions; see the module docstring.

    Args:
        plant: the unicycle plant (plant time 0 = node time t0).
        settings: the node's parameters.
        lockstep: the lockstep of simulated time (None: real time).
        moving: the moving discs (their state: :meth:`obstacle_state`).
    """

    TIMER_PERIOD: ClassVar[float] = 0.01  # [s] wall: lockstep start, deadlines, handshake

    def __init__(
        self,
        plant: UnicyclePlant,
        settings: PlantNodeConfig,
        lockstep: Lockstep | None,
        moving: Sequence[MovingObstacle] = (),
    ) -> None:
        self.plant = plant
        self.settings = settings
        self.lockstep = lockstep
        self.started = False
        self.finished = False
        self.t0_ns = 0
        self.commands = 0
        self.rejected = 0
        self.moving = tuple(moving)
        self._measured: tuple[int, FloatArray] | None = None  # (instant [ns], odometry)
        self.profile = WaitProfile()  # lockstep: where the run's wall time goes

    def obstacle_state(self, ns: int) -> ObstacleObservation:
        """The moving discs' true state at node time ``ns`` [ns]."""
        return observe(self.moving, self.plant_time(ns))

    def odometry_at(self, ns: int) -> tuple[FloatArray, FloatArray]:
        """``(true state, measurement)`` [m, m, rad] at node time ``ns`` [ns] (the plant
        advanced to it; one measurement per instant, a repeat gets the same)."""
        self.plant.advance_to(max(self.plant_time(ns), self.plant.time))
        if self._measured is None or self._measured[0] != ns:
            self._measured = (ns, self.plant.measure())
        return self.plant.state, self._measured[1]

    def plant_time(self, ns: int) -> float:
        """Plant time [s] of node time ``ns`` [ns]."""
        return ns_to_seconds(ns - self.t0_ns)

    def ready_to_start(
        self,
        reached: Callable[[str], int | None],
        heard: Callable[[str], int],
        subscriptions: Callable[[str, str], int],
    ) -> bool:
        """Whether the graph is up, counted on matched endpoints (never on time):

        - the odometry publisher matched ``wait_for_subscribers`` subscriptions;
        - every required ``(topic, node)``: ``node`` subscribes to ``topic`` with a QoS
          its publishers serve, and where the plant publishes ``topic`` its publisher
          has matched at least as many subscriptions as the required nodes hold there
          (a publisher sends only to the subscriptions it has matched: a message
          published before the match is lost to that subscriber);
        - the command subscription has matched its publisher (the link's best-effort
          output: both sides must match), and in lockstep so have the subscriptions the
          lockstep waits on (status, records; with ``odom_through_link`` /
          ``obstacles_through_link`` the link's odometry / perception output); none of
          this when waiting for no subscriber.

        Args: the node's graph queries on topic names as configured (the node resolves
        them against its namespace and remaps): ``reached(topic)``, the subscriptions
        the plant's publisher on ``topic`` has matched (None: no such publisher);
        ``heard(topic)``, the publishers its subscription on ``topic`` has matched;
        ``subscriptions(topic, node)``, the QoS-compatible subscriptions ``node`` has
        on ``topic`` in the graph.
        """
        s = self.settings
        if (reached(ODOM_TOPIC) or 0) < s.wait_for_subscribers:
            return False
        needed: dict[str, int] = {}
        for topic, node in dict.fromkeys(s.required_pairs()):
            count = subscriptions(topic, node)
            if count < 1:
                return False
            needed[topic] = needed.get(topic, 0) + count
        for topic, count in needed.items():
            matched = reached(topic)
            if matched is not None and matched < count:
                return False
        if s.wait_for_subscribers == 0:
            return True
        inputs = [command_topics(s.command_kind)[1]]
        if self.lockstep is not None:
            inputs += [STATUS_TOPIC, LATENCY_TOPIC]
            if s.odom_through_link:
                inputs.append(s.odom_link_topic)
            if s.obstacles_through_link:  # the perception link's output
                inputs.append(s.obstacles_link_topic)
        return all(heard(topic) >= 1 for topic in inputs)

    def on_command(
        self,
        linear: Sequence[float],
        angular: Sequence[float],
        now_ns: int,
        stamp_ns: int | None = None,
        wall: float = 0.0,
    ) -> list[Action]:
        """A Twist arrived at node time ``now_ns``: apply it now, or reject it with a warning.

        ``stamp_ns`` (TwistStamped): the command's order; one older than the command in
        effect is stale and discarded, as in the batch loop. In lockstep, then every
        step that is due at wall time ``wall`` [s] (:meth:`steps`).
        """
        s = self.settings
        problem = twist_problem(linear, angular, s.max_linear_speed, s.max_angular_speed)
        if problem:
            return self._reject(f"rejected {command_topics(s.command_kind)[1]}: {problem}", wall)
        if not self.started or self.finished:
            return []
        self.plant.advance_to(max(self.plant_time(now_ns), self.plant.time))
        order = self.commands if stamp_ns is None else stamp_ns
        self.plant.apply_now(order, float(linear[0]), float(angular[2]))
        # the robot's echo of the command it received (the latency monitor's feedback)
        return self._taken(wall, [ReportCommand(now_ns, float(linear[0]), float(angular[2]))])

    def on_plan(
        self,
        stamp_ns: int,
        offsets: Sequence[float],
        twists: Sequence[Twist6],
        now_ns: int,
        wall: float = 0.0,
    ) -> list[Action]:
        """A plan arrived at node time ``now_ns``: header stamp ``stamp_ns`` [ns] (its
        sequence number), slot j starting ``offsets[j]`` [s] after it with the Twist
        ``twists[j]`` = (linear, angular); offered to the plant's plan buffer."""
        s = self.settings
        try:
            inputs = []
            for linear, angular in twists:
                problem = twist_problem(linear, angular, s.max_linear_speed, s.max_angular_speed)
                if problem:
                    raise PlanError(problem)
                inputs.append((float(linear[0]), float(angular[2])))
            plan = StampedPlan.from_points(stamp_ns, self.plant_time(stamp_ns), offsets, inputs)
        except PlanError as error:
            text = f"rejected plan stamped {ns_to_seconds(stamp_ns):.3f} s: {error}"
            return self._reject(text, wall)
        if not self.started or self.finished:
            return []
        self.plant.advance_to(max(self.plant_time(now_ns), self.plant.time))
        self.plant.apply_plan_now(plan)
        # the echo of a plan is its first slot: the command the controller applies first
        return self._taken(wall, [ReportCommand(now_ns, *inputs[0])] if inputs else None)

    def on_plan_message(self, message: Any, now_ns: int, wall: float = 0.0) -> list[Action]:
        """:meth:`on_plan` of a trajectory_msgs/MultiDOFJointTrajectory (read duck-typed)."""
        offsets, twists = plan_points(message.points)
        return self.on_plan(stamp_to_ns(message.header.stamp), offsets, twists, now_ns, wall)

    def _reject(self, text: str, wall: float) -> list[Action]:
        self.rejected += 1
        if self.lockstep is None:
            return [Warn(text)]
        self.lockstep.on_command()
        return [Warn(text), *self.steps(wall)]

    def _taken(self, wall: float, echo: list[Action] | None = None) -> list[Action]:
        echo = echo or []
        self.commands += 1
        if self.lockstep is None:
            return echo
        self.lockstep.on_command(echoed=bool(echo))  # published before the steps' actions
        return [*echo, *self.steps(wall)]

    def on_realtime_tick(self, now_ns: int, ready: Callable[[], bool]) -> list[Action]:
        """Real time: the odometry timer fired at node time ``now_ns`` (``ready``: may start)."""
        actions: list[Action] = []
        if not self.started:
            if not ready():
                return []
            actions += self._carry_out([Start(now_ns)])
        t = self.plant_time(now_ns)
        if math.floor(t / PROGRESS_PERIOD) > math.floor(self.plant.time / PROGRESS_PERIOD):
            actions.append(LogProgress())
        self.plant.advance_to(max(t, self.plant.time))
        if self.moving:  # the discs' state with every odometry
            actions.append(PublishObstacles(now_ns))
        actions.append(PublishOdometry(now_ns))
        if self.settings.end_time > 0.0 and t >= self.settings.end_time:
            actions += self._carry_out([Finish()])
        return actions

    def on_lockstep_timer(self, wall: float, ready: Callable[[], bool]) -> list[Action]:
        """Lockstep: the slow timer at wall time ``wall`` [s] (``ready``: may start).

        One step (the start, a deadline, a handshake repeat), then every step
        that is due (:meth:`steps`).
        """
        lockstep = self.lockstep
        assert lockstep is not None
        acts = lockstep.due(wall) or not lockstep.started
        if acts:
            self.profile.end(wall)
        actions = self._carry_out(lockstep.step(wall, lockstep.started or ready()))
        if acts and lockstep.started:
            self._profile_begin(wall)
        return actions + self.steps(wall)

    def steps(self, wall: float) -> list[Action]:
        """Lockstep: step simulated time while a step acts at wall time ``wall`` [s].

        Called after every event the lockstep may wait for, so the clock moves
        as soon as the awaited message is in, without polling.
        """
        assert self.lockstep is not None
        actions: list[Action] = []
        while self.lockstep.due(wall):
            self.profile.end(wall)
            actions += self._carry_out(self.lockstep.step(wall))
            self._profile_begin(wall)
        return actions

    def _profile_begin(self, wall: float) -> None:
        assert self.lockstep is not None
        waiting = self.lockstep.waiting
        kind = None if waiting is None else waiting.kind
        # the first status waits for discovery too: its own kind
        start = waiting == Wait("status", 0)
        self.profile.begin("start" if start else kind, wall)

    def profile_line(self) -> str:
        """Lockstep: the wall time per tick of each kind of wait (:class:`WaitProfile`)."""
        assert self.lockstep is not None
        ticks = self.lockstep.now_ns // self.lockstep.config.dt_ns
        return self.profile.line(int(ticks))

    def on_record(
        self, link_index: int, seq: int, delivery_ns: int | None, wall: float = 0.0
    ) -> list[Action]:
        """Lockstep: a link's record arrived at wall time ``wall`` [s]."""
        assert self.lockstep is not None
        actions = self._carry_out(self.lockstep.on_record(link_index, seq, delivery_ns))
        return actions + self.steps(wall)

    def on_status(self, tick: int, send_ns: int | None, wall: float) -> list[Action]:
        """Lockstep: the controller's status of ``tick`` arrived at wall time ``wall`` [s]."""
        assert self.lockstep is not None
        self.lockstep.on_status(tick, send_ns)
        return self.steps(wall)

    def on_odometry_delivered(self, stamp_ns: int, wall: float) -> list[Action]:
        """Lockstep: the plant saw link 1 deliver the odometry stamped ``stamp_ns`` [ns]."""
        assert self.lockstep is not None
        self.lockstep.on_odometry_delivered(stamp_ns)
        return self.steps(wall)

    def on_obstacles_delivered(self, stamp_ns: int, wall: float) -> list[Action]:
        """Lockstep: the plant saw the perception link deliver the state stamped ``stamp_ns``."""
        assert self.lockstep is not None
        index = self.lockstep.config.obstacles_link
        if index is not None:
            self.lockstep.on_delivered(index, stamp_ns)
        return self.steps(wall)

    def _carry_out(self, actions: list[Action]) -> list[Action]:
        """Apply what concerns the plant; return the rest (in order) for the node."""
        out: list[Action] = []
        for action in actions:
            match action:
                case AdvanceTo():
                    pass  # integrated where its state is needed (odometry, a command)
                case Start(time_ns=ns):
                    self.started, self.t0_ns = True, ns
                    out.append(action)
                case Finish():
                    if not self.finished:
                        self.finished = True
                        out.append(action)
                case _:
                    out.append(action)
        return out

    def finish_line(self) -> str:
        """The node's last log line (in lockstep with the waits per tick)."""
        line = (
            f"finished at plant time {self.plant.time:.3f} s: {self.commands} commands applied "
            f"or discarded, {self.rejected} rejected, {len(self.plant.timeouts)} timeouts"
        )
        return line if self.lockstep is None else f"{line}; {self.profile_line()}"

    def run_failure(self) -> str | None:
        """Why the finished run is not the scenario's run (lockstep timeouts), or None."""
        if self.lockstep is not None and self.lockstep.timeouts:
            return f"run failed: {self.lockstep.timeouts} lockstep timeouts"
        return None

    def progress_line(self) -> str:
        """A progress log line."""
        x, y, _ = self.plant.state
        return (
            f"progress: t = {self.plant.time:.1f} s, x = {x:+.2f} m, y = {y:+.2f} m, "
            f"{self.commands} commands, {len(self.plant.timeouts)} timeouts"
        )
