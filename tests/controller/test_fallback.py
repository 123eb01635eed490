"""Solver failure never stops the robot blindly: shifted plan, else brake, flagged."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import Controller, make_controller

OBSTACLE = (1.0, 0.0, 0.15)


def setup(backend: str) -> tuple[Controller, NDArray[np.float64], NDArray[np.float64]]:
    config = ControllerConfig.from_dict({"backend": backend, "obstacle_slack_weight": 0.0})
    controller = make_controller(config, obstacles=[OBSTACLE], robot_radius=0.1)
    n, h = config.horizon, config.dt
    times = np.arange(n + 1) * h
    x_ref = np.column_stack([1.0 + 0.3 * times, np.full(n + 1, 0.6), np.zeros(n + 1)])
    u_ref = np.tile([0.3, 0.0], (n, 1))
    return controller, x_ref, u_ref


@pytest.mark.parametrize("backend", ["ipopt", "fatrop", "rti"])
def test_infeasible_start_brakes_without_a_plan(backend: str) -> None:
    controller, x_ref, u_ref = setup(backend)
    inside = np.array([1.0, 0.0, 0.0])  # at the obstacle's centre: hard constraints infeasible
    result = controller.solve(inside, x_ref, u_ref, np.zeros(2))
    assert not result.success
    assert result.fallback == "brake"
    assert np.array_equal(result.u, np.zeros(2))


@pytest.mark.parametrize("backend", ["ipopt", "fatrop", "rti"])
def test_infeasible_start_uses_the_shifted_plan(backend: str) -> None:
    controller, x_ref, u_ref = setup(backend)
    good = controller.solve(np.array([1.0, 0.6, 0.0]), x_ref, u_ref, np.zeros(2))
    assert good.success and good.fallback == ""
    inside = np.array([1.0, 0.0, 0.0])
    result = controller.solve(inside, x_ref, u_ref, good.u)
    assert not result.success
    assert result.fallback == "shifted_plan"
    assert np.allclose(result.u, good.predicted_inputs[1])
    # the shifted plan runs out after N-1 further failures, then the robot brakes
    for _ in range(controller.horizon - 2):
        assert controller.solve(inside, x_ref, u_ref, result.u).fallback == "shifted_plan"
    final = controller.solve(inside, x_ref, u_ref, result.u)
    assert final.fallback == "brake"
    assert np.array_equal(final.u, np.zeros(2))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_state_brakes_and_flags(bad: float) -> None:
    controller, x_ref, u_ref = setup("rti")
    result = controller.solve(np.array([bad, 0.6, 0.0]), x_ref, u_ref, np.zeros(2))
    assert not result.success
    assert result.fallback == "brake"
    assert result.status.startswith("invalid_input")
    assert np.array_equal(result.u, np.zeros(2))
    assert np.all(np.isfinite(result.predicted_states))


def test_solver_exception_falls_back() -> None:
    controller, x_ref, u_ref = setup("rti")
    good = controller.solve(np.array([1.0, 0.6, 0.0]), x_ref, u_ref, np.zeros(2))
    assert good.success

    def broken(*_: object) -> None:
        raise RuntimeError("evaluation failed\nmore detail")

    controller.backend.solve = broken  # type: ignore[assignment]
    result = controller.solve(np.array([1.0, 0.6, 0.0]), x_ref, u_ref, good.u)
    assert result.fallback == "shifted_plan"
    assert result.status == "solver_error: evaluation failed"
