"""The batch closed loop: controller + 802.11ax link model + plant in one process.

One rollout of a scenario, on one simulated clock (``t_k = k * dt``):

1. the plant advances exactly to ``t_k`` (commands take effect at their
   arrival times, stale ones are discarded, the timeout brakes);
2. the controller reads the odometry measurement and solves against the
   time-indexed reference over its horizon;
3. the command (``controller.packetized``: the whole plan, stamped ``t_k``, for
   the plant's plan buffer) is sent at ``t_k + compute_time`` (``batch.compute_time``: a
   fixed value, deterministic bit for bit, or ``"measured"``: the solve's wall
   time), passes the link (:class:`ScheduledLink`: the link and its changes
   mid-run) at that instant, so the TWT
   phase of the control timeline decides its wait, and is submitted to the
   plant with arrival time ``send_time + delay`` (a lost command is not).

Each step's status level is the graph controller's (``control_loop.tick_level``):
ERROR while the measurement puts the robot's disc in an obstacle (static, or moving
where it was at the measurement's time): ``extra["levels"]`` (-1: no tick),
``extra["in_obstacle_ticks"]``.

Every random draw comes from the scenario seed through ``child_rng(seed,
"rollout", r, <component>)``, so a rollout is reproducible on its own,
whatever ran before it in the same process.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from unicycle_sim.plan_buffer import StampedPlan
from unicycle_sim.plant import UnicyclePlant
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.schedule import ScheduledLink
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.control_loop import NO_ODOMETRY, tick_level
from wifi_mpc_controller.controller import (
    Controller,
    SolvingController,
    make_controller,
)
from wifi_nmpc_bringup.batch.feedback import PlanReports, feedback_path
from wifi_nmpc_bringup.batch.monitoring import RolloutMonitor
from wifi_nmpc_bringup.config.calibration import nominal_compute_time, rollout_controller
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_bringup.experiments.metrics import RolloutMetrics, rollout_metrics
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.world.clearance import continuous_safety, disc_clearance
from wifi_nmpc_common.world.world import World

FloatArray = NDArray[np.float64]


@dataclass
class RolloutResult:
    """Everything one rollout produced, as arrays over the run.

    Attributes:
        scenario: scenario name; rollout: index; seed: the scenario seed.
        times: (steps+1,) sample times ``t_k`` [s].
        states: (steps+1, 3) true plant state at ``t_k`` [m, m, rad].
        reference: (steps+1, 3) reference state at ``t_k``.
        measurements: (steps, 3) what the controller read at ``t_k``.
        commands: (steps, 2) command computed at ``t_k`` [m/s, rad/s].
        applied: (steps+1, 2) input in effect at ``t_k`` [m/s, rad/s].
        applied_seq: (steps+1,) seq of the command in effect at ``t_k`` (-1: none).
        solve_times: (steps,) wall time of each solve [s].
        send_times: (steps,) when each command was sent [s].
        delays: (steps,) link delay of each command [s] (NaN: lost).
        delivered: (steps,) the command reached the plant.
        success, fallback: per-step solver flags.
        margins: tightening the controller used.
        loop_wall_time: wall time of the whole rollout loop [s].
        solver_call_time: wall time of the controller calls, timed around each
            call in the loop (the solves and the controller's own handling of
            their inputs and results) [s].
        metrics: the rollout's metrics (samples ``t_1 .. t_steps``).
    """

    scenario: str
    rollout: int
    seed: int
    times: FloatArray
    states: FloatArray
    reference: FloatArray
    measurements: FloatArray
    commands: FloatArray
    applied: FloatArray
    applied_seq: NDArray[np.int64]
    solve_times: FloatArray
    send_times: FloatArray
    delays: FloatArray
    delivered: NDArray[np.bool_]
    success: NDArray[np.bool_]
    fallback: list[str]
    margins: dict[str, float]
    loop_wall_time: float
    solver_call_time: float
    discarded: int
    timeouts: int
    metrics: RolloutMetrics
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def solver_time_total(self) -> float:
        """Sum of the solve times [s]."""
        return float(np.nansum(self.solve_times))


@dataclass(frozen=True)
class LinkOutcomes:
    """The link's answer to every command of one rollout, sent at the nominal instants.

    With a fixed ``batch.compute_time`` the command of step ``k`` is sent at
    ``k * dt + compute_time`` whatever the controller computes, so the link's
    draws (stream ``child_rng(seed, "rollout", r, "link")``) do not depend on
    the controller: they can be run once, before the rollout, and the rollout
    loop then reads them instead of running the scheduler again (same floats,
    same results bit for bit).

    Attributes:
        rollout: the rollout index the outcomes belong to.
        send_times: (steps,) the send instants ``k * dt + compute_time`` [s].
        delays: (steps,) link delay of each command [s] (NaN: lost).
        delivered: (steps,) the command reached the plant.
    """

    rollout: int
    send_times: FloatArray
    delays: FloatArray
    delivered: NDArray[np.bool_]


def rollout_link_outcomes(
    scenario: Scenario, rollout: int, contention: ContentionModel
) -> LinkOutcomes:
    """Run rollout ``rollout``'s link stream at the nominal send times (see :class:`LinkOutcomes`).

    Builds, in ``contention``, every delay table the rollout's link looks up.

    Raises:
        ConfigError: the link is disabled or the compute time is ``measured``
            (the send times then depend on the solver).
    """
    if not scenario.link_schedule.enabled:
        raise ConfigError("link.enabled", "an ideal link has no outcomes to precompute")
    if isinstance(scenario.batch.compute_time, str):
        raise ConfigError(
            "batch.compute_time", "must be a fixed time [s] to precompute the link's outcomes"
        )
    steps, dt = scenario.steps, scenario.dt
    fixed_compute = float(scenario.batch.compute_time)
    scheduler = ScheduledLink(
        scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
    )
    # the same float expression as the rollout loop's send time
    send_times = [k * dt + fixed_compute for k in range(steps)]
    delays = np.full(steps, math.nan)
    delivered = np.zeros(steps, dtype=bool)
    transmit = scheduler.transmit
    for k, send_time in enumerate(send_times):
        outcome = transmit(send_time)
        if outcome.delivered:
            delays[k] = float(outcome.delay)
            delivered[k] = True
    return LinkOutcomes(rollout, np.array(send_times), delays, delivered)


def precomputable_link(scenario: Scenario) -> bool:
    """Whether the rollouts' link outcomes can be run before the rollouts.

    An enabled link, a fixed compute time, no odometry over the link (then the
    ticks before the first odometry arrives send nothing), and no link that
    follows the controller's TWT advice (it depends on the run).
    """
    return (
        scenario.link_schedule.enabled
        and not isinstance(scenario.batch.compute_time, str)
        and not scenario.graph_config.link_odom
        and not scenario.monitor.apply_advice
    )


def warm_link_tables(scenario: Scenario, contention: ContentionModel) -> int:
    """Build, before the rollouts, every delay table their links will look up.

    Runs each rollout's link stream (``child_rng(seed, "rollout", r, "link")``)
    through a :class:`LinkScheduler` at the nominal send times ``t_k +
    compute_time``. With a fixed compute time the link's draws do not depend
    on the controller, so these are exactly the tables the rollouts use (none
    is built inside a rollout loop); with ``measured`` the send times differ a
    little and a rare table may still be built in the loop. Tables do not
    depend on the order they are built in, so results are unchanged.

    Returns:
        The number of tables the model holds afterwards.
    """
    if not scenario.link_schedule.enabled:
        return 0
    sends = np.arange(scenario.steps, dtype=float) * scenario.dt + nominal_compute_time(scenario)
    for rollout in range(scenario.rollouts):
        scheduler = ScheduledLink(
            scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
        )
        for send_time in sends.tolist():
            scheduler.transmit(send_time)
    return contention.table_count


def lap_checkpoints(world: World) -> FloatArray:
    """The lobe tips of the lemniscate, ``(+-a, 0)``: a lap passes both [m]."""
    a = world.reference.a
    return np.array([[a, 0.0], [-a, 0.0]])


def build_controller(scenario: Scenario) -> Controller:
    """The scenario's controller, built once (reuse it across rollouts; it is reset)."""
    world = World(scenario.world)
    return make_controller(
        scenario.controller,
        obstacles=world.obstacle_tuples(),
        robot_radius=world.robot_radius,
        moving_radii=[obstacle.radius for obstacle in world.moving_obstacles],
    )


def run_rollout(
    scenario: Scenario,
    rollout: int,
    controller: SolvingController | None = None,
    contention: ContentionModel | None = None,
    link_outcomes: LinkOutcomes | None = None,
) -> RolloutResult:
    """Run rollout ``rollout`` of ``scenario`` (already calibrated) and measure it.

    Args:
        scenario: the condition; ``controller.calibrate`` must already be applied
            (see :func:`calibrated_scenario`).
        rollout: rollout index; it selects the random streams.
        controller: a controller built for ``scenario`` (reset here); built if None.
        contention: the scenario's contention tables
            (:func:`~wifi6_link_emulator.streams.contention_tables`; built if None;
            not used with ``link_outcomes``).
        link_outcomes: this rollout's :func:`rollout_link_outcomes` (None: the
            loop runs the link scheduler itself); the results are the same.

    Raises:
        ConfigError: the scenario is not calibrated yet, or ``link_outcomes``
            do not fit it (ideal link, measured compute time, other rollout or
            length).
    """
    if scenario.calibrate:
        raise ConfigError("controller.calibrate", "apply calibrated_scenario() before running")
    if link_outcomes is not None:
        if not precomputable_link(scenario):
            raise ConfigError(
                "link_outcomes", "need an enabled link and a fixed batch.compute_time"
            )
        if link_outcomes.rollout != rollout or link_outcomes.delays.shape != (scenario.steps,):
            raise ConfigError(
                "link_outcomes",
                f"must be rollout {rollout}'s over {scenario.steps} steps, got rollout "
                f"{link_outcomes.rollout} over {link_outcomes.delays.shape[0]} steps",
            )
    world = World(scenario.world)
    reference = world.reference
    if controller is None:
        controller = build_controller(scenario)
    config = rollout_controller(scenario, rollout)
    if config is not scenario.controller and isinstance(controller, Controller):
        controller.retune(config)  # this rollout's TWT phase in the controller's timing
    controller.reset()
    steps, dt = scenario.steps, scenario.dt
    horizon = scenario.controller.reference_rows - 1  # N (+ the wireless plan's lead)
    compute = scenario.batch.compute_time
    measured = isinstance(compute, str)
    fixed_compute = 0.0 if measured else float(compute)

    plant = UnicyclePlant(
        scenario.plant,
        scenario.plant.start_state(reference.state(0.0)),
        child_rng(scenario.seed, "rollout", rollout, "plant"),
        record_segments=True,
    )
    link_enabled = scenario.link_schedule.enabled
    scheduler = None
    # precomputed outcomes as Python lists: the loop reads one float and one bool
    outcome_delays: list[float] | None = None
    outcome_delivered: list[bool] | None = None
    if link_outcomes is not None:
        outcome_delays = link_outcomes.delays.tolist()
        outcome_delivered = link_outcomes.delivered.tolist()
    elif link_enabled:
        if contention is None:
            contention = contention_tables(scenario.link, scenario.seed)
        scheduler = ScheduledLink(
            scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
        )
    feedback = feedback_path(scenario, rollout, plant, contention)
    moving = feedback.perception

    times = np.arange(steps + 1, dtype=float) * dt
    # The reference over every horizon, evaluated once: row k + j is t_k + j*dt.
    reference_table = reference.states(np.arange(steps + horizon + 1, dtype=float) * dt)
    reference_inputs = reference.inputs(np.arange(steps + horizon, dtype=float) * dt)

    states = np.empty((steps + 1, 3))
    applied = np.empty((steps + 1, 2))
    applied_seq = np.empty(steps + 1, dtype=np.int64)
    measurements = np.empty((steps, 3))
    measured_times = np.full(steps, math.nan)  # [s] when each measurement was taken
    commands = np.empty((steps, 2))
    solve_times = np.empty(steps)
    send_times = np.empty(steps)
    delays = np.full(steps, math.nan)
    delivered = np.zeros(steps, dtype=bool)
    success = np.zeros(steps, dtype=bool)
    fallback: list[str] = []
    margins: dict[str, float] = {}
    u_prev = np.zeros(2)
    packetized = scenario.controller.packetized
    predicted_next = np.full((steps, 3), math.nan)
    effect_times = np.full(steps, math.nan)
    # section monitor: estimates from the robot's reports, retunes the controller
    watch = None
    if scenario.monitor.enabled:
        watch = RolloutMonitor(scenario, controller)
    reports = None
    if packetized and scenario.controller.playback == "acknowledged":
        reports = PlanReports(plant, controller) if isinstance(controller, Controller) else None

    clock = time.perf_counter
    call_time = 0.0
    start = clock()
    for k in range(steps):
        t_k = k * dt
        measurement: FloatArray | None
        measured_at: float | None = t_k
        if feedback.odometry is None:
            plant.advance_to(t_k)
            measurement = plant.measure()
        else:
            measurement = feedback.odometry.measurement_at(t_k)
            measured_at = feedback.odometry.held_stamp
        states[k] = plant.state
        applied[k] = plant.applied_input
        applied_seq[k] = plant.applied_seq
        centres = None if moving is None else moving.horizon_centres(k, horizon)
        if measurement is None:  # no odometry has arrived yet: no tick, nothing sent
            measurements[k] = commands[k] = math.nan
            solve_times[k] = send_times[k] = math.nan
            fallback.append(NO_ODOMETRY)
            continue
        measurements[k] = measurement
        measured_times[k] = t_k if measured_at is None else measured_at
        if reports is not None and measured_at is not None:
            reports.known_until(measured_at)
        if watch is not None:
            watch.tick(t_k, plant, scheduler)
        called = clock()
        if centres is None and not packetized:
            result = controller.solve(
                measurement,
                reference_table[k : k + horizon + 1],
                reference_inputs[k : k + horizon],
                u_prev,
            )
        else:
            result = controller.solve(
                measurement,
                reference_table[k : k + horizon + 1],
                reference_inputs[k : k + horizon],
                u_prev,
                moving_centres=centres,
                now=t_k if packetized else None,
                measured_at=measured_at if packetized else None,
            )
        plan_stamp = result.plan_stamp
        call_time += clock() - called
        if math.isfinite(result.effect_time) and isinstance(controller, Controller):
            # the one-step prediction whose error sizes the quantile tube (not timed)
            start_at = t_k if measured_at is None else min(measured_at, t_k)
            predicted_next[k] = controller.predict_state(measurement, start_at, t_k + dt)
            effect_times[k] = result.effect_time
        u = result.u
        commands[k] = u
        solve_times[k] = result.solve_time
        success[k] = result.success
        fallback.append(result.fallback)
        margins = result.margins
        send_time = t_k + (result.solve_time if measured else fixed_compute)
        if k and send_time < send_times[k - 1]:
            # a measured solve longer than the tick: the commands leave in order (one
            # MAC queue; the link scheduler refuses a decreasing hand-over time)
            send_time = float(send_times[k - 1])
        send_times[k] = send_time
        if outcome_delays is not None and outcome_delivered is not None:
            delay, ok = outcome_delays[k], outcome_delivered[k]
        elif scheduler is None:
            delay, ok = 0.0, True
        else:
            outcome = scheduler.transmit(send_time)
            delay, ok = float(outcome.delay), bool(outcome.delivered)
        if watch is not None:
            watch.sent(k, send_time, delay, ok)
        if ok:
            delays[k] = delay
            delivered[k] = True
            if packetized:
                plan = StampedPlan.of(k, plan_stamp, dt, result.predicted_inputs, send_time)
                plant.submit_plan(plan, send_time + delay)
            else:
                plant.submit(k, send_time, send_time + delay, float(u[0]), float(u[1]))
        u_prev = np.array(u, dtype=float)
    if feedback.odometry is not None:
        feedback.odometry.publish_up_to(steps * dt)  # the plant publishes up to the end
    plant.advance_to(max(steps * dt, plant.time))
    states[steps] = plant.state
    applied[steps] = plant.applied_input
    applied_seq[steps] = plant.applied_seq
    loop_wall_time = clock() - start

    reference_states = reference_table[: steps + 1]
    metrics = rollout_metrics(
        states[1:],
        reference_states[1:],
        np.array(world.obstacle_tuples()).reshape(-1, 3),
        world.robot_radius,
        solve_times,
        checkpoints=lap_checkpoints(world),
        lap_tolerance=scenario.batch.lap_tolerance,
        times=times[1:],
        moving=world.moving_obstacles,
    )
    ticked = np.isfinite(measured_times)
    gaps = np.full(steps, math.inf)
    obstacles = np.array(world.obstacle_tuples()).reshape(-1, 3)
    gaps[ticked] = disc_clearance(
        measurements[ticked], measured_times[ticked], obstacles, world.moving_obstacles,
        world.robot_radius,
    )  # fmt: skip
    levels = np.array(
        [
            int(tick_level(name, "", gap)[0]) if ok else -1
            for name, gap, ok in zip(fallback, gaps, ticked, strict=True)
        ],
        dtype=np.int64,
    )
    safety = continuous_safety(
        np.array(plant.segments),
        np.array(world.obstacle_tuples()).reshape(-1, 3),
        world.moving_obstacles,
        world.robot_radius,
    )
    return RolloutResult(
        scenario=scenario.name,
        rollout=rollout,
        seed=scenario.seed,
        times=times,
        states=states,
        reference=reference_states,
        measurements=measurements,
        commands=commands,
        applied=applied,
        applied_seq=applied_seq,
        solve_times=solve_times,
        send_times=send_times,
        delays=delays,
        delivered=delivered,
        success=success,
        fallback=fallback,
        margins=dict(margins),
        loop_wall_time=loop_wall_time,
        solver_call_time=call_time,
        discarded=len(plant.discarded),
        timeouts=len(plant.timeouts),
        metrics=metrics,
        extra={
            "safety": safety.to_dict(),
            "levels": levels,
            "in_obstacle_ticks": int(np.sum(gaps < 0.0)),
            "odometry_age": feedback.odometry_ages(),
            "perception_age": feedback.perception_ages(),
            "odometry_lost": feedback.odometry_lost(),
            "twt_phase": scenario.rollout_link(rollout).twt.phase,
            **(
                {"predicted_next": predicted_next, "effect_times": effect_times}
                if packetized
                else {}
            ),
            **({} if watch is None else {"monitor": watch.result()}),
        },
    )
