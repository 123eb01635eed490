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

What does not depend on the controller runs before the loop, each flow at once:
the command link with a fixed compute time (:mod:`.link_outcomes`, from the first
tick that has odometry), the odometry and perception flows and the discs' horizon
centres (:mod:`.feedback`). The loop itself advances the plant, solves and records
plain values (:class:`~.result.StepRecords`); the arrays and every figure are
computed after the run (:func:`~.result.finish_rollout`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from unicycle_sim.plan_buffer import StampedPlan
from unicycle_sim.plant import UnicyclePlant
from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.schedule import ScheduledLink
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.controller import (
    Controller,
    SolvingController,
    make_controller,
)
from wifi_nmpc_bringup.batch.feedback import PlanReports, feedback_path
from wifi_nmpc_bringup.batch.link_outcomes import (
    LinkOutcomes,
    command_flow,
    precomputable_link,
    rollout_link_outcomes,
    warm_link_tables,
)
from wifi_nmpc_bringup.batch.monitoring import RolloutMonitor
from wifi_nmpc_bringup.batch.result import (
    RolloutResult,
    StepRecords,
    finish_rollout,
    lap_checkpoints,
)
from wifi_nmpc_bringup.config.calibration import rollout_controller
from wifi_nmpc_bringup.config.scenario import Scenario
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.world.world import World

FloatArray = NDArray[np.float64]

__all__ = [
    "LinkOutcomes",
    "RolloutResult",
    "build_controller",
    "lap_checkpoints",
    "precomputable_link",
    "rollout_link_outcomes",
    "run_rollout",
    "warm_link_tables",
]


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
    if link_enabled and contention is None and link_outcomes is None:
        contention = contention_tables(scenario.link, scenario.seed)
    feedback = feedback_path(scenario, rollout, plant, contention)
    odometry, moving = feedback.odometry, feedback.perception
    first_tick = 0 if odometry is None else odometry.first_tick  # ticks before it send nothing
    scheduler = None
    # the command link's outcomes as Python lists: the loop reads one float and one bool
    outcome_delays: list[float] | None = None
    outcome_delivered: list[bool] | None = None
    if link_outcomes is not None:
        outcome_delays = link_outcomes.delays.tolist()
        outcome_delivered = link_outcomes.delivered.tolist()
    elif link_enabled and contention is not None:
        if measured or scenario.monitor.apply_advice:  # sends depend on the run
            scheduler = ScheduledLink(
                scenario.rollout_link_schedule(rollout), scenario.seed, rollout, contention
            )
        else:
            delays_from, delivered_from = command_flow(scenario, rollout, contention, first_tick)
            outcome_delays = [math.nan] * first_tick + delays_from
            outcome_delivered = [False] * first_tick + delivered_from

    # The reference over every horizon, evaluated once: row k + j is t_k + j*dt.
    reference_table = reference.states(np.arange(steps + horizon + 1, dtype=float) * dt)
    reference_inputs = reference.inputs(np.arange(steps + horizon, dtype=float) * dt)

    records = StepRecords()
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
    predicts = isinstance(controller, Controller)
    keyword_call = moving is not None or packetized
    solve, snapshot, add_plant = controller.solve, plant.snapshot, records.add_plant
    submit, submit_plan, plan_of = plant.submit, plant.submit_plan, StampedPlan.of
    measured_times, sends, solve_times = (
        records.measured_times, records.send_times, records.solve_times
    )  # fmt: skip

    clock = time.perf_counter
    call_time = 0.0
    start = clock()
    last_send = -math.inf
    for k in range(steps):
        t_k = k * dt
        measurement: FloatArray | None
        measured_at: float | None = t_k
        if odometry is None:
            plant.advance_to(t_k)
            measurement = plant.measure()
        else:
            measurement = odometry.measurement_at(k)
            measured_at = odometry.held_stamp
        add_plant(snapshot())
        centres = None if moving is None else moving.horizon_centres(k, horizon)
        if measurement is None:  # no odometry has arrived yet: no tick, nothing sent
            records.idle()
            continue
        records.measured.append(measurement)
        measured_times.append(t_k if measured_at is None else measured_at)
        if reports is not None and measured_at is not None:
            reports.known_until(measured_at)
        if watch is not None:
            watch.tick(t_k, plant, scheduler)
        called = clock()
        if keyword_call:
            result = solve(
                measurement,
                reference_table[k : k + horizon + 1],
                reference_inputs[k : k + horizon],
                u_prev,
                moving_centres=centres,
                now=t_k if packetized else None,
                measured_at=measured_at if packetized else None,
            )
        else:
            result = solve(
                measurement,
                reference_table[k : k + horizon + 1],
                reference_inputs[k : k + horizon],
                u_prev,
            )
        call_time += clock() - called
        if predicts and math.isfinite(result.effect_time):
            # the one-step prediction whose error sizes the quantile tube (not timed)
            start_at = t_k if measured_at is None else min(measured_at, t_k)
            predicted_next[k] = controller.predict_state(  # type: ignore[union-attr]
                measurement, start_at, t_k + dt
            )
            effect_times[k] = result.effect_time
        u = result.u
        records.commands.append(u)
        solve_times.append(result.solve_time)
        records.success.append(result.success)
        records.fallback.append(result.fallback)
        margins = result.margins
        send_time = t_k + (result.solve_time if measured else fixed_compute)
        # a measured solve longer than the tick: the commands leave in order (one MAC
        # queue; the link scheduler refuses a decreasing hand-over time)
        send_time = max(send_time, last_send)
        sends.append(send_time)
        last_send = send_time
        if outcome_delays is not None and outcome_delivered is not None:
            delay, ok = outcome_delays[k], outcome_delivered[k]
        elif scheduler is None:
            delay, ok = 0.0, True
        else:
            outcome = scheduler.transmit(send_time)
            delay, ok = float(outcome.delay), bool(outcome.delivered)
        if watch is not None:
            watch.sent(k, send_time, delay, ok)
        records.delivered.append(ok)
        if ok:
            records.delays.append(delay)
            if packetized:
                plan = plan_of(k, result.plan_stamp, dt, result.predicted_inputs, send_time)
                submit_plan(plan, send_time + delay)
            else:
                submit(k, send_time, send_time + delay, float(u[0]), float(u[1]))
        else:
            records.delays.append(math.nan)
        u_prev = np.array(u, dtype=float)
    if odometry is not None:
        odometry.publish_rest(steps)  # the plant publishes up to the end
    plant.advance_to(max(steps * dt, plant.time))
    add_plant(snapshot())
    loop_wall_time = clock() - start

    fields = finish_rollout(
        world,
        records,
        reference_table[: steps + 1],
        plant.segments,
        scenario.batch.lap_tolerance,
        dt,
    )
    safety, levels, in_obstacle = (
        fields.pop("safety"), fields.pop("levels"), fields.pop("in_obstacle_ticks")
    )  # fmt: skip
    return RolloutResult(
        scenario=scenario.name,
        rollout=rollout,
        seed=scenario.seed,
        margins=dict(margins),
        loop_wall_time=loop_wall_time,
        solver_call_time=call_time,
        discarded=len(plant.discarded),
        timeouts=len(plant.timeouts),
        extra={
            "safety": safety,
            "levels": levels,
            "in_obstacle_ticks": in_obstacle,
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
        **fields,
    )
