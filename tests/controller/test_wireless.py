"""The wireless-aware controller: effect-time prediction, slew limits, unsound combinations,
the OCP on a coarser step (``plan_step``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.plan_buffer import PlanBuffer, StampedPlan
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi6_link_emulator.config import TwtConfig
from wifi6_link_emulator.twt import twt_wait_scalar
from wifi_mpc_controller.backends import Plan
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_mpc_controller.margins import residual_bound, tube_margins
from wifi_mpc_controller.plan_grid import PlanGrid
from wifi_mpc_controller.timing import LinkTiming
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.dynamics import arc_step
from wifi_nmpc_common.world.world import World

TIMING = {
    "wake_interval": 0.19,
    "wake_duration": 0.005,
    "phase": 0.03,
    "send_offset": 0.002,
    "service_mean": 0.002,
    "service_spread": 0.003,
}
SLEW = [0.15, 0.75]


def wireless_config(**changes: object) -> ControllerConfig:
    data: dict[str, object] = {
        "variant": "wireless_aware",
        "packetized": True,
        "integrator": "rk4",
        "horizon": 10,
        "slew_limit": SLEW,
        "tube": True,
        "tightening": "residual",
        "timing": TIMING,
    }
    data.update(changes)
    return ControllerConfig.from_dict(data)


@pytest.mark.parametrize("send", [0.0, 0.004, 0.005, 0.031, 0.034, 0.1, 0.2199, 0.221, 1.7, 3.9])
def test_release_time_is_the_next_service_period(send: float) -> None:
    timing = LinkTiming.from_dict(TIMING)
    interval, duration, phase = 0.19, 0.005, 0.03
    # closed form: inside a window (offset < duration) at once, else the next window start
    offset = (send - phase) % interval
    expected = send if offset < duration else send - offset + interval
    assert timing.release_time(send) == pytest.approx(expected, abs=1e-12)
    # the same as the link's own TWT model
    twt = TwtConfig.from_dict(
        {"enabled": True, "wake_interval": interval, "wake_duration": duration, "phase": phase}
    )
    assert timing.release_time(send) == pytest.approx(send + twt_wait_scalar(send, twt)[0])
    # effect: behind the previous frame, plus the service time
    assert timing.effect_time(send) == pytest.approx(expected + 0.002)
    assert timing.effect_time(send, busy_until=expected + 0.01) == pytest.approx(expected + 0.012)


def test_no_twt_means_send_plus_service() -> None:
    timing = LinkTiming.from_dict({"send_offset": 0.002, "service_mean": 0.0015})
    assert timing.effect_time(0.302) == pytest.approx(0.3035)
    with pytest.raises(ConfigError, match="wake_duration"):
        LinkTiming.from_dict({"wake_interval": 0.1, "wake_duration": 0.1})


def test_predicted_effect_times_follow_the_schedule() -> None:
    config = wireless_config()
    world = World()
    controller = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    reference = world.reference
    timing = config.timing
    busy = -math.inf
    for k in range(12):
        now = k * config.dt
        times = now + np.arange(config.reference_rows) * config.dt
        result = controller.solve(
            reference.state(now),
            reference.states(times),
            reference.inputs(times[:-1]),
            np.zeros(2),
            now=now,
        )
        expected = max(timing.release_time(now + timing.send_offset), busy) + timing.service_mean
        assert result.effect_time == pytest.approx(expected, abs=1e-12)
        busy = expected
        slot = np.floor((expected - now) / config.dt + 1e-9)
        assert result.plan_stamp == pytest.approx(now + slot * config.dt)


def run_packetized(config: ControllerConfig, steps: int) -> tuple[list[np.ndarray], float]:
    """Closed loop: each plan reaches the plan buffer at its predicted effect time."""
    world = World()
    controller = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    reference = world.reference
    plant = UnicyclePlant(PlantConfig(), reference.state(0.0))
    replica = PlanBuffer(command_timeout=None)
    plans, worst = [], 0.0
    predicted = plant.state
    for k in range(steps):
        now = k * config.dt
        plant.advance_to(now)
        # the previous tick's one-step prediction against the plant
        worst = max(worst, float(np.linalg.norm(plant.state[:2] - predicted[:2])))
        times = now + np.arange(config.reference_rows) * config.dt
        result = controller.solve(
            plant.state,
            reference.states(times),
            reference.inputs(times[:-1]),
            np.zeros(2),
            now=now,
        )
        assert result.success, result.status
        predicted = controller.predict_state(plant.state, now, now + config.dt)
        plan = StampedPlan.of(k, result.plan_stamp, config.dt, result.predicted_inputs)
        # a replica of the plant's buffer: what plays until the plan takes effect
        in_effect = replica.input_at(result.effect_time - 1e-9)
        replica.accept(plan, result.effect_time)
        plant.submit_plan(plan, result.effect_time)
        plans.append(np.vstack([in_effect, result.predicted_inputs]))
    return plans, worst


def test_slew_limits_are_honoured_by_every_plan_and_prediction_is_exact() -> None:
    config = wireless_config()
    plans, worst = run_packetized(config, 40)
    limit = np.array(SLEW) + 1e-6
    for inputs in plans:  # row 0: the input in effect, then the plan: every jump played
        assert np.all(np.abs(np.diff(inputs, axis=0)) <= limit)
    # exact timing (no service spread in this loop): one-step prediction within rounding
    assert worst < 1e-6


def test_old_odometry_is_predicted_forward_through_the_plans_sent() -> None:
    """A controller given the state of 0.2 s ago with its stamp (odometry over the link)
    plans as one given the state at the tick: it predicts from the stamp through the
    plans in effect since (exact timing, so the plans agree to rounding)."""
    config = wireless_config()
    world = World()
    fresh = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    aged = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    reference = world.reference
    plant = UnicyclePlant(PlantConfig(), reference.state(0.0))
    history, age = [], 2  # [steps]
    for k in range(30):
        now = k * config.dt
        plant.advance_to(now)
        history.append(plant.state)
        times = now + np.arange(config.reference_rows) * config.dt
        arguments = (reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
        result = fresh.solve(plant.state, *arguments, now=now)
        old = max(k - age, 0)
        delayed = aged.solve(history[old], *arguments, now=now, measured_at=old * config.dt)
        assert result.success and delayed.success
        assert delayed.effect_time == result.effect_time
        assert np.allclose(delayed.predicted_inputs, result.predicted_inputs, atol=1e-6)
        plan = StampedPlan.of(k, result.plan_stamp, config.dt, result.predicted_inputs)
        plant.submit_plan(plan, result.effect_time)
    # without its stamp the old state is taken as the tick's: the plans differ
    lagging = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    for k in range(30):
        now = k * config.dt
        times = now + np.arange(config.reference_rows) * config.dt
        arguments = (reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
        last = lagging.solve(history[max(k - age, 0)], *arguments, now=now)
    assert not np.allclose(last.predicted_inputs, result.predicted_inputs, atol=1e-3)


def test_residual_bound_follows_slew_and_timing() -> None:
    config = wireless_config()
    position, heading = residual_bound(config)
    dv, domega = SLEW
    delta = TIMING["service_spread"]
    settle = config.dt + config.timing.worst_delay()
    assert position == pytest.approx(delta * (dv + 0.8 * domega * (delta / 2 + settle)))
    assert heading == pytest.approx(domega * delta)
    margins = tube_margins(config)
    assert margins.obstacle == pytest.approx(position)
    tighter = wireless_config(slew_limit=[0.05, 0.25])
    assert tube_margins(tighter).obstacle < margins.obstacle
    assert tube_margins(wireless_config(tube=False)).obstacle == 0.0
    quantile = wireless_config(tightening="quantile", residual_position=0.004)
    assert tube_margins(quantile).obstacle == pytest.approx(0.004)


@pytest.mark.parametrize(
    ("changes", "field", "reason"),
    [
        ({"variant": "delay_compensated", "packetized": True}, "packetized", "plan buffer"),
        ({"packetized": False}, "packetized", "single command"),
        ({"variant": "nmpc", "packetized": False, "tube": True}, "tube", "variant: tube"),
        (
            {"variant": "tube", "packetized": False, "tube": False, "tightening": "residual"},
            "tightening",
            "whole delay",
        ),
        ({"slew_limit": None}, "tightening", "slew_limit"),
    ],
)
def test_unsound_combinations_are_rejected(
    changes: dict[str, object], field: str, reason: str
) -> None:
    with pytest.raises(ConfigError, match=reason) as caught:
        wireless_config(**changes)
    assert caught.value.field == f"controller.{field}"


def test_sound_combinations_are_accepted() -> None:
    dc_tube = ControllerConfig.from_dict(
        {"variant": "delay_compensated", "tube": True, "delta_p99": 0.01}
    )
    assert dc_tube.tube_on and tube_margins(dc_tube).obstacle > 0.0
    assert wireless_config(tightening="paper").tube_on
    constant = wireless_config(delay_prediction="constant", nominal_delay=0.05, tau_max=0.05)
    assert constant.reference_lead == 0 and constant.hold_stages == 1
    config = wireless_config()
    assert config.reference_lead == 1  # worst delay 0.194 s: the effect slot is 0 or 1
    assert config.reference_rows == config.horizon + 2


def test_grid_places_stages_on_slots() -> None:
    grid = PlanGrid.of(wireless_config(horizon=4, plan_step=3))
    assert grid.starts.tolist() == [0, 1, 4, 7, 10]
    assert grid.counts.tolist() == [1, 3, 3, 3]
    assert grid.slots == 10 == wireless_config(horizon=4, plan_step=3).plan_slots
    stages = np.arange(8.0).reshape(4, 2)
    fine = grid.expand(stages)
    assert fine.shape == (10, 2)
    assert fine[:, 0].tolist() == [0, 2, 2, 2, 4, 4, 4, 6, 6, 6]
    # moved 2 slots later: each new stage (node) reads the old one holding its start slot
    moved = grid.shifted_plan(
        Plan(states=np.arange(5.0)[:, None], inputs=stages, slacks=np.zeros((4, 1))), 2
    )
    assert moved.inputs[:, 0].tolist() == [2, 2, 4, 6]
    assert moved.states[:, 0].tolist() == [1, 1, 2, 3, 4]
    states, inputs = grid.stage_reference(np.arange(14.0)[:, None], np.arange(13.0)[:, None], 1)
    assert states[:, 0].tolist() == [1, 2, 5, 8, 11]
    assert inputs[:, 0].tolist() == [1, 2, 5, 8]
    assert grid.centre_rows(1).tolist() == [1, 4, 7, 10]


def test_one_slot_grid_is_the_old_shift() -> None:
    """plan_step 1: the maps are the identity and the warm start is the plan shifted by
    whole stages, its last stage repeated (the controller's path before plan_step)."""
    grid = PlanGrid.of(wireless_config(horizon=5))
    assert not grid.coarse and grid.slots == 5
    rng = np.random.default_rng(3)
    plan = Plan(
        states=rng.normal(size=(6, 5)), inputs=rng.normal(size=(5, 2)), slacks=np.ones((5, 1))
    )
    assert grid.expand(plan.inputs) is plan.inputs
    for k in (0, 1, 3, 4):
        moved = grid.shifted_plan(plan, k)
        for old, new in ((plan.states, moved.states), (plan.inputs, moved.inputs)):
            expected = np.vstack([old[k:], np.repeat(old[-1:], k, axis=0)])
            assert np.array_equal(new, expected)


def test_coarse_plans_are_played_as_predicted_and_honour_the_slew_limit() -> None:
    config = wireless_config(horizon=6, plan_step=2)
    assert config.plan_slots == 11
    plans, worst = run_packetized(config, 30)
    limit = np.array([0.15, 0.75]) + 1e-6
    for inputs in plans:  # row 0: the input in effect, then the 11 slots
        assert inputs.shape == (12, 2)
        assert np.all(np.abs(np.diff(inputs, axis=0)) <= limit)
        assert np.array_equal(inputs[2::2], inputs[3::2])  # a stage's two slots agree
    assert worst < 1e-6  # the controller's playback plays the expanded plan


def test_coarse_stage_nodes_are_where_the_plan_takes_the_robot() -> None:
    """Node k of the OCP lies at slot starts[k] of the plan: the exact arcs of the plan
    sent, from the predicted state at the effect time, reach the nodes (RK4 error)."""
    config = wireless_config(horizon=6, plan_step=3, slew_limit=None, tightening="quantile")
    world = World()
    controller = make_controller(config, world.obstacle_tuples(), world.robot_radius)
    reference = world.reference
    grid = PlanGrid.of(config)
    now = 0.3
    times = now + np.arange(config.reference_rows) * config.dt
    state = reference.state(now)
    result = controller.solve(
        state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2), now=now
    )
    assert result.success and result.predicted_inputs.shape == (config.plan_slots, 2)
    start = controller.predict_state(state, now, result.effect_time)
    nodes = result.predicted_states
    assert np.allclose(nodes[0], start, atol=1e-9)
    px, py, theta = start
    time = result.effect_time
    for k in range(config.horizon):
        for slot in range(int(grid.starts[k]), int(grid.starts[k + 1])):
            end = result.plan_stamp + (slot + 1) * config.dt
            v, omega = result.predicted_inputs[slot]
            px, py, theta = arc_step(px, py, theta, float(v), float(omega), end - time)
            time = end
        assert np.allclose(nodes[k + 1], (px, py, theta), atol=2e-3)


def test_plan_step_is_for_the_plan_buffer_only() -> None:
    with pytest.raises(ConfigError, match="plan buffer") as caught:
        ControllerConfig.from_dict({"variant": "nmpc", "plan_step": 2})
    assert caught.value.field == "controller.plan_step"
    with pytest.raises(ConfigError, match="plan_step"):
        wireless_config(plan_step=0)
    coarse = wireless_config(horizon=10, plan_step=2)
    assert coarse.reference_rows == coarse.plan_slots + 1 + coarse.reference_lead == 21


def test_plan_step_changes_the_build() -> None:
    world = World()
    controller = make_controller(wireless_config(), world.obstacle_tuples(), world.robot_radius)
    with pytest.raises(ConfigError, match="plan_step"):
        controller.retune(wireless_config(plan_step=2))
