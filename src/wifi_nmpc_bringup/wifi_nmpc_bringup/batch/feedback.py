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


def flow_arrivals(
    link: LinkConfig,
    seed: int,
    rollout: int,
    name: str,
    contention: ContentionModel | None,
    send_times: Sequence[float],
) -> list[float]:
    """When each message of the uplink flow ``name`` arrives (inf: lost) [s].

    The flow's scheduler on its own stream (``child_rng(seed, "rollout", r, name)``)
    sends every message at once (:meth:`LinkScheduler.transmit_times`: the same
    outcomes as one call per message); an ideal link delivers at the send time.
    """
    if not link.enabled:
        return [float(t) for t in send_times]
    scheduler = LinkScheduler(link, rollout_link_rng(seed, rollout, name), contention)
    delays, delivered = scheduler.transmit_times(send_times)
    return [
        t + delay if ok and math.isfinite(delay) else math.inf
        for t, delay, ok in zip(send_times, delays, delivered, strict=True)
    ]


def newest_arrived(arrivals: Sequence[float], ticks: FloatArray) -> NDArray[np.int64]:
    """Per tick, the index of the newest message that arrived by it (-1: none yet).

    ``arrivals`` [s] of messages in send order (inf: lost); ``ticks`` [s] ascending.
    A message arriving exactly at a tick counts for it.
    """
    count = ticks.shape[0]
    best = np.full(count, -1, dtype=np.int64)
    if len(arrivals):
        first = np.searchsorted(ticks, np.asarray(arrivals, dtype=float), side="left")
        index = np.arange(first.size, dtype=np.int64)
        inside = first < count
        np.maximum.at(best, first[inside], index[inside])
    held: NDArray[np.int64] = np.maximum.accumulate(best)
    return held


def odometry_instants(rate: float, dt: float, steps: int) -> tuple[list[float], list[int]]:
    """The odometry instants of a rollout (``j / rate`` up to the end of the run) [s],
    and the index of the tick that publishes each (an instant within
    ``_STAMP_TOLERANCE`` of a tick is that tick's, stamped with it).

    Args:
        rate: odometry rate [Hz]; dt: tick period [s]; steps: ticks of the rollout.
    """
    stamps: list[float] = []
    ticks_of: list[int] = []
    j = 0
    for k in range(steps + 1):  # the ticks, then the end of the run
        tick = k * dt
        while True:
            stamp = j / rate  # j / rate: exact where the graph's ns are
            if stamp > tick + _STAMP_TOLERANCE:
                break
            stamps.append(min(stamp, tick))
            ticks_of.append(k)
            j += 1
    return stamps, ticks_of


class OdometryFeed:
    """Odometry at ``rate`` [Hz] over the ``odom`` flow (see the module docstring).

    The instants, their ticks and the flow's arrivals do not depend on the robot, so
    they are run once, here; each tick then measures the plant at the instants it
    publishes (the same segments and noise draws) and reads which one it holds.

    Args:
        plant: the rollout's plant; link, seed, rollout, contention: the flow's link.
        rate: odometry rate [Hz]; dt: tick period [s]; steps: ticks of the rollout.
    """

    def __init__(
        self,
        plant: UnicyclePlant,
        link: LinkConfig,
        seed: int,
        rollout: int,
        rate: float,
        contention: ContentionModel | None,
        dt: float,
        steps: int,
    ) -> None:
        self._plant = plant
        self._dt = dt
        stamps, ticks_of = odometry_instants(rate, dt, steps)
        self._stamps = stamps
        self._ticks_of = ticks_of
        arrivals = flow_arrivals(link, seed, rollout, ODOM_FLOW, contention, stamps)
        self.lost = sum(1 for arrival in arrivals if math.isinf(arrival))
        """Odometry messages the link dropped."""
        ticks = np.arange(steps, dtype=float) * dt
        self._held = newest_arrived(arrivals, ticks)
        self._held_list: list[int] = self._held.tolist()
        self._ages: list[float] = np.where(
            self._held >= 0, ticks - np.asarray([*stamps, math.nan])[self._held], math.nan
        ).tolist()
        self._measured: list[FloatArray | None] = [None] * len(stamps)
        self._next = 0  # index of the next instant to publish
        self._current = -1  # the odometry held at the last tick

    @property
    def ages(self) -> list[float]:
        """Age of the measurement used at each tick, ``t_k - stamp`` [s] (NaN: none yet)."""
        return list(self._ages)

    @property
    def first_tick(self) -> int:
        """The first tick that holds an odometry message (the steps before it do not tick)."""
        ticked = np.flatnonzero(self._held >= 0)
        return int(ticked[0]) if ticked.size else len(self._held_list)

    @property
    def held_stamp(self) -> float | None:
        """The stamp [s] of the odometry the controller holds (None: none yet)."""
        return None if self._current < 0 else self._stamps[self._current]

    def measurement_at(self, k: int) -> FloatArray | None:
        """Publish every odometry instant up to tick ``k`` (``k * dt`` [s]); the one held.

        None while no odometry has arrived (the controller node does not tick then).
        """
        self._publish(k)
        self._current = held = self._held_list[k]
        return None if held < 0 else self._measured[held]

    def publish_rest(self, steps: int) -> None:
        """After the last tick: publish up to the end of the run, ``steps * dt`` [s], as the
        plant node publishes odometry up to its end (the same segments and noise draws)."""
        self._publish(steps)

    def _publish(self, k: int) -> None:
        plant, stamps, ticks_of, measured = (
            self._plant,
            self._stamps,
            self._ticks_of,
            self._measured,
        )
        j = self._next
        while j < len(stamps) and ticks_of[j] <= k:
            plant.advance_to(stamps[j])
            measured[j] = plant.measure()
            j += 1
        self._next = j
        plant.advance_to(k * self._dt)


class PerceptionFeed:
    """The moving discs' observations, over the ``obstacles`` flow when ``over_link``.

    The discs' true states at the ticks ``k * dt``, the flow's arrivals (each tick's
    observation is sent at the tick) and so the observation held at each tick do not
    depend on the robot: they are computed at once, here, and the horizon centres of
    every tick with them (:meth:`horizon_centres`).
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
        sends = ticks[:steps]
        if over_link:
            arrivals = flow_arrivals(
                link, seed, rollout, PERCEPTION_FLOW, contention, [k * dt for k in range(steps)]
            )
            lost = sum(1 for arrival in arrivals if math.isinf(arrival))
            held = np.maximum(newest_arrived(arrivals, sends), 0)  # before any: tick 0's
        else:
            lost = 0
            held = np.arange(steps, dtype=np.int64)
        self.lost = lost
        """Observations the link dropped."""
        self._held = held
        self.ages: list[float] = (sends - held * dt).tolist()
        """Age of the observation used at each tick [s]."""
        self._table: FloatArray | None = None

    def observation(self, index: int) -> ObstacleObservation:
        """The observation taken at tick ``index`` (stamp ``index * dt``)."""
        return ObstacleObservation(
            index * self._dt, self._centres[index], self._velocities[index], self._radii
        )

    def horizon_centres(self, index: int, horizon: int) -> FloatArray:
        """(N, M, 2) centres at ``t_k + (j+1) dt`` predicted from the newest observation.

        Constant velocity from the observation's stamp
        (:func:`~wifi_nmpc_common.world.moving.horizon_centres`, as the controller node),
        for every tick at the first call (a view into that table: read only).
        """
        table = self._table
        if table is None or table.shape[1] != horizon:
            held = self._held
            offsets = self._dt * np.arange(1, horizon + 1, dtype=float)
            lead = np.asarray((np.arange(held.size) - held) * self._dt, dtype=np.float64)
            table = horizon_centres(
                self._centres[held], self._velocities[held], lead[:, None], offsets
            )
            self._table = table
        centres: FloatArray = table[index]
        return centres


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
        OdometryFeed(
            plant, link, scenario.seed, rollout, rate, contention, scenario.dt, scenario.steps
        )
        if link_odom
        else None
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
