"""The feedback path of the batch loop: odometry and perception, each over its own link flow.

Odometry (``graph.link_odom: true``): the plant publishes a measurement every
``1 / graph.odom_rate`` [s], stamped with its instant, as the plant node does;
each crosses the uplink flow ``odom`` (stream ``child_rng(seed, "rollout", r,
"odom")``, the link emulator node's name for it) with its own delay, loss and
burst state, and arrives at ``stamp + delay``. At tick ``t_k`` the controller
solves on the newest-stamped measurement that has arrived by ``t_k`` (the
controller node's rule: newest stamp at or before the tick); before the first
one has arrived there is no tick: no solve, no command (as the controller node,
which ticks only with odometry). Without ``link_odom`` the
controller reads the plant at ``t_k`` (the paper's loop, unchanged).

Perception (``world.moving_obstacles``): at each tick the moving discs' state
is observed (:func:`~wifi_nmpc_common.world.moving.observe`, stamp ``t_k``);
with ``world.perception_link`` the observation crosses the flow ``obstacles``
(stream ``child_rng(seed, "rollout", r, "obstacles")``) and the controller
uses the newest one delivered, predicting the discs at constant velocity from
its stamp over the horizon. Without the link it has the one of ``t_k``.

Every flow uses the rollout's link (its TWT phase included): they share the
robot's wake schedule, each with its own scheduler (queue and burst state).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from unicycle_sim.plant import UnicyclePlant
from wifi6_link_emulator.config import LinkConfig
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.scheduler import LinkScheduler
from wifi6_link_emulator.streams import contention_tables, rollout_link_rng
from wifi_mpc_controller.controller import Controller
from wifi_mpc_controller.plan_reports import PlanReports as ReceptionReports
from wifi_nmpc_bringup.config.graph import GraphConfig
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.world.moving import (
    MovingObstacle,
    ObstacleObservation,
    horizon_centres,
    true_centres,
)

FloatArray = NDArray[np.float64]
ODOM_FLOW = "odom"
PERCEPTION_FLOW = "obstacles"
_STAMP_TOLERANCE = 1e-9  # [s] an odometry instant this close to a tick belongs to it


class _Flow:
    """One uplink flow: a scheduler on its own stream, or an ideal hop."""

    def __init__(
        self,
        link: LinkConfig,
        seed: int,
        rollout: int,
        name: str,
        contention: ContentionModel | None,
    ) -> None:
        self._scheduler = (
            LinkScheduler(link, rollout_link_rng(seed, rollout, name), contention)
            if link.enabled
            else None
        )
        self.sent = 0
        self.lost = 0

    def arrival(self, send_time: float) -> float:
        """When a message sent at ``send_time`` [s] arrives (inf: lost)."""
        self.sent += 1
        if self._scheduler is None:
            return send_time
        outcome = self._scheduler.transmit(send_time)
        if not outcome.delivered or not math.isfinite(outcome.delay):
            self.lost += 1
            return math.inf
        return send_time + float(outcome.delay)


class OdometryFeed:
    """Odometry at ``rate`` [Hz] over the ``odom`` flow (see the module docstring)."""

    def __init__(
        self,
        plant: UnicyclePlant,
        link: LinkConfig,
        seed: int,
        rollout: int,
        rate: float,
        contention: ContentionModel | None,
    ) -> None:
        self._plant = plant
        self._flow = _Flow(link, seed, rollout, ODOM_FLOW, contention)
        self._rate = rate
        self._next = 0  # index of the next odometry instant j / rate
        self._in_flight: list[tuple[float, float, FloatArray]] = []  # (arrival, stamp, z)
        self._held: tuple[float, FloatArray] | None = None
        self.ages: list[float] = []
        """Age of the measurement used at each tick, ``t_k - stamp`` [s]."""

    @property
    def lost(self) -> int:
        """Odometry messages the link dropped."""
        return self._flow.lost

    @property
    def held_stamp(self) -> float | None:
        """The stamp [s] of the odometry the controller holds (None: none yet)."""
        return None if self._held is None else self._held[0]

    def measurement_at(self, tick: float) -> FloatArray | None:
        """Publish every odometry instant up to ``tick`` [s]; the one the controller has.

        None while no odometry has arrived (the controller node does not tick then).
        """
        self.publish_up_to(tick)
        remaining = []
        for arrival, stamp, measurement in self._in_flight:
            if arrival <= tick:
                if self._held is None or stamp > self._held[0]:
                    self._held = (stamp, measurement)
            elif math.isfinite(arrival):
                remaining.append((arrival, stamp, measurement))
        self._in_flight = remaining
        if self._held is None:
            self.ages.append(math.nan)
            return None
        self.ages.append(tick - self._held[0])
        return self._held[1]

    def publish_up_to(self, tick: float) -> None:
        """Measure and send every odometry instant up to ``tick`` [s]; the plant is at ``tick``.

        After the last tick the loop calls it with the end of the run, as the plant node
        publishes odometry up to its end (the same segments and noise draws).
        """
        plant = self._plant
        while True:
            stamp = self._next / self._rate  # j / rate: exact where the graph's ns are
            if stamp > tick + _STAMP_TOLERANCE:
                break
            stamp = min(stamp, tick)
            plant.advance_to(stamp)
            measurement = plant.measure()
            self._in_flight.append((self._flow.arrival(stamp), stamp, measurement))
            self._next += 1
        plant.advance_to(tick)


class PerceptionFeed:
    """The moving discs' observations, over the ``obstacles`` flow when ``over_link``.

    The discs' true states at the ticks ``k * dt`` are computed at once (they do
    not depend on the robot); each tick's observation is sent at the tick.
    """

    def __init__(
        self,
        obstacles: Sequence[MovingObstacle],
        link: LinkConfig,
        seed: int,
        rollout: int,
        over_link: bool,
        contention: ContentionModel | None,
        dt: float,
        steps: int,
    ) -> None:
        self._dt = dt
        ticks = np.arange(steps + 1, dtype=float) * dt
        self._centres = true_centres(obstacles, ticks)
        self._velocities = np.stack([o.velocity_at(ticks) for o in obstacles], axis=1)
        self._radii = np.array([o.radius for o in obstacles], dtype=float)
        self._flow = _Flow(link, seed, rollout, PERCEPTION_FLOW, contention) if over_link else None
        self._in_flight: list[tuple[float, int]] = []  # (arrival, tick index)
        self._held = 0  # tick index of the observation the controller has
        self._offsets: FloatArray | None = None
        self.ages: list[float] = []
        """Age of the observation used at each tick [s]."""

    @property
    def lost(self) -> int:
        """Observations the link dropped."""
        return 0 if self._flow is None else self._flow.lost

    def observation(self, index: int) -> ObstacleObservation:
        """The observation taken at tick ``index`` (stamp ``index * dt``)."""
        return ObstacleObservation(
            index * self._dt, self._centres[index], self._velocities[index], self._radii
        )

    def held_at(self, tick: float, index: int) -> int:
        """Observe at tick ``index`` (time ``tick`` [s]); the tick of the newest one delivered."""
        if self._flow is None:
            self._held = index
        else:
            self._in_flight.append((self._flow.arrival(tick), index))
            remaining = []
            for arrival, sent in self._in_flight:
                if arrival <= tick:
                    self._held = max(self._held, sent)
                elif math.isfinite(arrival):
                    remaining.append((arrival, sent))
            self._in_flight = remaining
        self.ages.append(tick - self._held * self._dt)
        return self._held

    def horizon_centres(self, index: int, horizon: int) -> FloatArray:
        """(N, M, 2) centres at ``t_k + (j+1) dt`` predicted from the newest observation.

        Constant velocity from the observation's stamp
        (:func:`~wifi_nmpc_common.world.moving.horizon_centres`, as the controller node).
        """
        held = self.held_at(index * self._dt, index)
        if self._offsets is None or self._offsets.size != horizon:
            self._offsets = self._dt * np.arange(1, horizon + 1, dtype=float)
        lead = (index - held) * self._dt
        return horizon_centres(self._centres[held], self._velocities[held], lead, self._offsets)


class FeedbackPath:
    """The rollout's odometry and perception feeds (None where the scenario has none)."""

    def __init__(self, odometry: OdometryFeed | None, perception: PerceptionFeed | None) -> None:
        self.odometry = odometry
        self.perception = perception

    def odometry_ages(self) -> list[float]:
        """Age of the odometry used at each tick [s] (empty without the odometry link)."""
        return [] if self.odometry is None else list(self.odometry.ages)

    def perception_ages(self) -> list[float]:
        """Age of the obstacle observation used at each tick [s] (empty without moving discs)."""
        return [] if self.perception is None else list(self.perception.ages)

    def odometry_lost(self) -> int:
        """Odometry messages the link dropped."""
        return 0 if self.odometry is None else self.odometry.lost


def odometry_settings(graph: object) -> tuple[bool, float]:
    """``(link_odom, odom_rate [Hz])`` of a scenario's ``graph`` section (defaults if none)."""
    defaults = GraphConfig()
    link_odom = bool(getattr(graph, "link_odom", defaults.link_odom))
    rate = float(getattr(graph, "odom_rate", defaults.odom_rate))
    return link_odom, rate


def feedback_path(
    scenario: Scenario,
    rollout: int,
    plant: UnicyclePlant,
    contention: ContentionModel | None,
) -> FeedbackPath:
    """The feedback path :func:`~wifi_nmpc_bringup.batch.loop.run_rollout` uses."""
    link = scenario.rollout_link(rollout)
    if link.enabled and contention is None:
        contention = contention_tables(scenario.link, scenario.seed)
    link_odom, rate = odometry_settings(scenario.graph)
    odometry = (
        OdometryFeed(plant, link, scenario.seed, rollout, rate, contention) if link_odom else None
    )
    moving = scenario.world.moving_obstacles
    perception = (
        PerceptionFeed(
            moving,
            link,
            scenario.seed,
            rollout,
            scenario.world.perception_link,
            contention,
            scenario.dt,
            scenario.steps,
        )
        if moving
        else None
    )
    return FeedbackPath(odometry, perception)


class PlanReports:
    """The robot's reports of the plans it received, passed to the controller with its odometry.

    The plant's :attr:`~unicycle_sim.plant.UnicyclePlant.received` fed to the controller by
    :class:`wifi_mpc_controller.plan_reports.PlanReports`, the rule the controller node
    follows with the graph's ``plant/cmd_received`` echoes: the controller knows the
    receptions up to the stamp of the odometry it has (``controller.playback: acknowledged``).
    """

    def __init__(self, plant: UnicyclePlant, controller: Controller) -> None:
        self._plant = plant
        self._reports = ReceptionReports(controller.acknowledge)
        self._taken = 0

    def known_until(self, measured_at: float) -> None:
        """Acknowledge every reception that arrived by ``measured_at`` [s]."""
        received = self._plant.received
        for report in received[self._taken :]:
            self._reports.received(report.seq, report.arrival_time)
        self._taken = len(received)
        self._reports.known_until(measured_at)
