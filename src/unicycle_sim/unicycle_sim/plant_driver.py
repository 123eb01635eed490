"""The plant node's logic without ROS: commands and ticks in, actions out (pure).

:class:`PlantDriver` owns the :class:`~unicycle_sim.plant.UnicyclePlant` and
its time origin t0 (node time of plant time 0). It checks each Twist
(:func:`twist_problem`: finite, planar, within the speed limits) before the
plant applies it at its arrival time, and runs the clock in one of two modes:

- real time (:meth:`PlantDriver.on_realtime_tick`, at the odometry rate on the
  node clock): start once the graph is ready, advance the plant to now, publish
  odometry, log progress every 2 s, finish at ``end_time``;
- lockstep simulated time (:meth:`PlantDriver.on_lockstep_timer`): the
  :class:`~unicycle_sim.lockstep.Lockstep` decides; the driver carries out its
  :class:`~unicycle_sim.lockstep.AdvanceTo` and passes the rest on.

What is left for the node (publishing odometry, ``/clock``, the world, logging,
stopping) comes back as :mod:`unicycle_sim.actions`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from unicycle_sim.actions import (
    Action,
    AdvanceTo,
    Finish,
    LogProgress,
    PublishOdometry,
    ReportCommand,
    Start,
    Warn,
)
from unicycle_sim.lockstep import Lockstep, LockstepConfig
from unicycle_sim.plant import UnicyclePlant
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, setting
from wifi_nmpc_common.wire import (
    NS,
    ODOM_RX_TOPIC,
    RELIABILITY_CHOICES,
    ns_to_seconds,
    seconds_to_ns,
)
from wifi_nmpc_common.world.world import World

PROGRESS_PERIOD = 2.0  # [s] plant time between progress lines in real time
_PLANAR_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PlantNodeConfig(Section):
    """Parameters of the ``plant`` node."""

    rollout: int = setting(0, "rollout index (random stream)", low=0, high=1_000_000)
    odom_rate: float = setting(50.0, "odometry publish rate", "Hz", low=0.1, high=1000.0)
    marker_period: float = setting(
        1.0, "obstacles/path republish period", "s", low=0.05, high=3600.0
    )
    end_time: float = setting(
        0.0, "stop after this plant time; 0: run until stopped", "s", low=0.0, high=1e6
    )
    publish_clock: bool = setting(False, "own /clock: simulated time in lockstep")
    lockstep_timeout: float = setting(
        2.0, "wall time to wait for an event", "s", low=0.01, high=60.0
    )
    odom_through_link: bool = setting(
        False, "lockstep: the odometry goes through link 1; wait for its record and delivery"
    )
    odom_link_topic: str = setting(
        ODOM_RX_TOPIC,
        "lockstep with odom_through_link: link 1's odometry output, watched for deliveries",
    )
    wait_for_subscribers: int = setting(1, "odometry subscribers needed to start", low=0, high=100)
    required_subscribers: tuple[str, ...] = setting(
        (), "'topic=node' entries: the run starts once each node subscribes to that topic"
    )
    max_linear_speed: float = setting(
        5.0, "largest accepted |linear.x|", "m/s", low=0.0, high=100.0, dynamic=True
    )
    max_angular_speed: float = setting(
        10.0, "largest accepted |angular.z|", "rad/s", low=0.0, high=100.0, dynamic=True
    )
    cmd_reliability: str = setting("best_effort", "QoS of /cmd_vel", choices=RELIABILITY_CHOICES)
    odom_reliability: str = setting("reliable", "QoS of /odom", choices=RELIABILITY_CHOICES)
    frame_id: str = setting("odom", "fixed frame")
    child_frame_id: str = setting("base_link", "robot frame")

    def check(self, field: str) -> None:
        """Every required subscriber is ``topic=node``."""
        self.required_pairs(field)

    def required_pairs(self, field: str = "plant") -> list[tuple[str, str]]:
        """``required_subscribers`` as ``(topic, node)`` pairs."""
        pairs = []
        for entry in self.required_subscribers:
            topic, sep, node_name = entry.partition("=")
            if not sep or not topic or not node_name:
                raise ConfigError(
                    f"{field}.required_subscribers", f"entries are 'topic=node', got {entry!r}"
                )
            pairs.append((topic, node_name))
        return pairs

    def lockstep_config(self, dt_ns: int) -> LockstepConfig:
        """The lockstep's timing for control period ``dt_ns`` [ns]."""
        return LockstepConfig(
            dt_ns=dt_ns,
            odom_period_ns=max(1, round(NS / self.odom_rate)),
            end_ns=round(self.end_time * NS) if self.end_time > 0.0 else None,
            timeout=self.lockstep_timeout,
            odom_through_link=self.odom_through_link,
        )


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
    """

    def __init__(
        self, plant: UnicyclePlant, settings: PlantNodeConfig, lockstep: Lockstep | None
    ) -> None:
        self.plant = plant
        self.settings = settings
        self.lockstep = lockstep
        self.started = False
        self.finished = False
        self.t0_ns = 0
        self.commands = 0
        self.rejected = 0

    def plant_time(self, ns: int) -> float:
        """Plant time [s] of node time ``ns`` [ns]."""
        return ns_to_seconds(ns - self.t0_ns)

    def on_command(
        self, linear: Sequence[float], angular: Sequence[float], now_ns: int
    ) -> list[Action]:
        """A Twist arrived at node time ``now_ns``: apply it now, or reject it with a warning."""
        s = self.settings
        problem = twist_problem(linear, angular, s.max_linear_speed, s.max_angular_speed)
        if problem:
            self.rejected += 1
            if self.lockstep is not None:
                self.lockstep.on_command()
            return [Warn(f"rejected /cmd_vel: {problem}")]
        if not self.started or self.finished:
            return []
        self.plant.advance_to(max(self.plant_time(now_ns), self.plant.time))
        self.plant.apply_now(self.commands, float(linear[0]), float(angular[2]))
        self.commands += 1
        if self.lockstep is not None:
            self.lockstep.on_command()
        # the robot's echo of the command it received (the latency monitor's feedback)
        return [ReportCommand(now_ns, float(linear[0]), float(angular[2]))]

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
        actions.append(PublishOdometry(now_ns))
        if self.settings.end_time > 0.0 and t >= self.settings.end_time:
            actions += self._carry_out([Finish()])
        return actions

    def on_lockstep_timer(self, wall: float, ready: Callable[[], bool]) -> list[Action]:
        """Lockstep: one step of simulated time at wall time ``wall`` [s] (``ready``: may start)."""
        assert self.lockstep is not None
        return self._carry_out(self.lockstep.step(wall, self.lockstep.started or ready()))

    def on_record(self, link_index: int, seq: int, delivery_ns: int | None) -> list[Action]:
        """Lockstep: a link's record arrived."""
        assert self.lockstep is not None
        return self._carry_out(self.lockstep.on_record(link_index, seq, delivery_ns))

    def _carry_out(self, actions: list[Action]) -> list[Action]:
        """Apply what concerns the plant; return the rest (in order) for the node."""
        out: list[Action] = []
        for action in actions:
            match action:
                case AdvanceTo(time_ns=ns):
                    self.plant.advance_to(max(ns_to_seconds(ns), self.plant.time))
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
        """The node's last log line."""
        return (
            f"finished at plant time {self.plant.time:.3f} s: {self.commands} commands applied "
            f"or discarded, {self.rejected} rejected, {len(self.plant.timeouts)} timeouts"
        )

    def progress_line(self) -> str:
        """A progress log line."""
        x, y, _ = self.plant.state
        return (
            f"progress: t = {self.plant.time:.1f} s, x = {x:+.2f} m, y = {y:+.2f} m, "
            f"{self.commands} commands, {len(self.plant.timeouts)} timeouts"
        )
