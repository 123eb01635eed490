"""Obstacles on the reference: no deadlock with (near-)hard constraints.

The reference lemniscate runs through the three obstacles of wifi_nmpc_common.world.world.
With hard constraints and without the reference detour the robot parks in front
of the first lobe obstacle (the tracking OCP's local minimum); with the detour it
completes the lap without touching any obstacle disc, on every backend.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import RESEED_ITERATIONS, make_controller
from wifi_mpc_controller.rollout import LoopRecord, run_closed_loop
from wifi_nmpc_common.world.dynamics import integrate_arc
from wifi_nmpc_common.world.world import World


def _lap(overrides: dict[str, object], steps: int = 200) -> tuple[World, LoopRecord]:
    world = World()
    reference = world.reference
    config = ControllerConfig.from_dict({"integrator": "rk4", **overrides})
    controller = make_controller(
        config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
    )
    record = run_closed_loop(
        controller,
        reference.states,
        reference.inputs,
        reference.state(0.0),
        steps,
        plant_step=lambda x, v, w, t: np.asarray(integrate_arc(x, v, w, t), dtype=float),
    )
    return world, record


def _errors(record: LoopRecord) -> np.ndarray:
    return np.asarray(np.linalg.norm(record.states[:, :2] - record.reference[:, :2], axis=1))


@pytest.mark.parametrize("weight", [1000.0, 0.0])
def test_rti_completes_the_lap_without_violation(weight: float) -> None:
    world, record = _lap({"obstacle_slack_weight": weight})
    assert not any(world.violates(state) for state in record.states[1:])
    errors = _errors(record)
    assert errors.max() < 0.4  # never left behind by the reference
    assert errors[-1] < 0.1  # back on the reference at the end of the lap
    for tip in ([1.5, 0.0], [-1.5, 0.0]):  # went round both lobes
        assert np.min(np.linalg.norm(record.states[:, :2] - tip, axis=1)) < 0.1
    assert record.success.all()


@pytest.mark.parametrize("backend", ["ipopt", "fatrop"])
def test_nlp_backends_complete_the_lap_without_violation(backend: str) -> None:
    world, record = _lap({"backend": backend})
    assert not any(world.violates(state) for state in record.states[1:])
    assert _errors(record).max() < 0.4


def test_without_the_detour_hard_constraints_deadlock() -> None:
    # the failure the detour removes: parked in front of the lobe obstacle, v = 0
    _, record = _lap({"reference_detour": False, "stall_speed": 0.0}, steps=40)
    assert _errors(record).max() > 0.5
    assert np.all(np.abs(record.inputs[25:35, 0]) < 1e-3)


def test_detour_pushes_points_to_the_inflated_boundary_on_one_side() -> None:
    config = ControllerConfig.from_dict({"detour_margin": 0.05})
    controller = make_controller(config, obstacles=[(1.0, 0.0, 0.15)], robot_radius=0.1)
    n = config.horizon
    # a straight reference along the x axis through the obstacle, heading 0
    x_ref = np.column_stack([np.linspace(0.0, 2.0, n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    robot = np.array([0.0, -0.01, 0.0])  # slightly right of the line: detour on the right
    detoured = controller._detoured(robot, x_ref)
    radius = float(controller.model.obstacles.clearance[0]) + 0.05
    distance = np.linalg.norm(detoured[:, :2] - [1.0, 0.0], axis=1)
    inside = np.linalg.norm(x_ref[:, :2] - [1.0, 0.0], axis=1) < radius
    assert inside.any()
    assert np.allclose(distance[inside], radius)
    assert np.all(detoured[inside, 1] < 0.0)  # all on the robot's side
    assert np.array_equal(detoured[~inside, :2], x_ref[~inside, :2])
    assert detoured[0].tolist() == x_ref[0].tolist()  # the current row is never moved
    # the side is kept for this pass even if the robot crosses the line
    again = controller._detoured(np.array([0.0, 0.01, 0.0]), x_ref)
    assert np.all(again[inside, 1] < 0.0)
    # headings follow the pushed path
    steps = np.diff(detoured[:, :2], axis=0)
    moved = np.flatnonzero(inside[1:]) + 1
    expected = np.arctan2(steps[moved - 1, 1], steps[moved - 1, 0])
    assert np.allclose(detoured[moved, 2], expected)
    controller.reset()
    flipped = controller._detoured(np.array([0.0, 0.01, 0.0]), x_ref)
    assert np.all(flipped[inside, 1] > 0.0)


def test_stalled_warm_start_is_reseeded() -> None:
    world = World()
    config = ControllerConfig.from_dict({"reference_detour": False})
    controller = make_controller(
        config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
    )
    reference = world.reference
    times = np.arange(config.horizon + 1) * config.dt + 2.5
    # first call: standing in front of the lobe obstacle, facing it, with a still plan
    state = np.array([0.961, 0.523, math.pi + 0.1])
    controller.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    assert controller.reseeds == 0  # no previous plan: the cold start is the feed-forward
    plan = controller._plan
    assert plan is not None
    plan.inputs[:, 0] = 0.0  # a stalled plan
    result = controller.solve(
        state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2)
    )
    assert controller.reseeds == 1
    assert result.success
    off = make_controller(
        ControllerConfig.from_dict({"reference_detour": False, "stall_speed": 0.0}),
        obstacles=world.obstacle_tuples(),
        robot_radius=world.robot_radius,
    )
    off.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    off.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    assert off.reseeds == 0


def test_a_stalled_tick_iterates_the_warm_start_as_far_as_the_reseed() -> None:
    """On a stalled tick the warm start's answer that is kept gets ``RESEED_ITERATIONS``
    RTI steps, as the re-seed: one step from a plan at rest does not converge (S4d
    rollout 7 parked 4.5 s on the crossing disc's tightened boundary with the one-step
    answer, cost 15.0, while five steps from the same warm start drive on, cost 7.9)."""
    world = World()
    config = ControllerConfig.from_dict({"reference_detour": False, "rti_iterations": 1})
    controller = make_controller(
        config, obstacles=world.obstacle_tuples(), robot_radius=world.robot_radius
    )
    reference = world.reference
    times = np.arange(config.horizon + 1) * config.dt + 2.5
    state = np.array([0.961, 0.523, math.pi + 0.1])
    controller.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    assert controller._plan is not None
    controller._plan.inputs[:, 0] = 0.0  # a stalled plan
    calls: list[int | None] = []
    solve = controller.backend.solve

    def counting(parameters, guess, iterations=None):  # type: ignore[no-untyped-def]
        calls.append(iterations)
        return solve(parameters, guess, iterations=iterations)

    controller.backend.solve = counting  # type: ignore[method-assign]
    controller.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    assert controller.reseeds == 1 and controller.reseeds_taken == 0  # the warm start kept
    # its usual answer (compared with the seed's), the seed, the kept answer iterated
    assert calls == [None, RESEED_ITERATIONS, RESEED_ITERATIONS]
    calls.clear()
    controller._plan.inputs[:, 0] = 0.3  # a moving plan: not stalled, one RTI step
    controller.solve(state, reference.states(times), reference.inputs(times[:-1]), np.zeros(2))
    assert controller.reseeds == 1 and calls == [None]
