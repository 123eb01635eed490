"""Moving discs as per-stage OCP parameters: additive, avoided, validated."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import ControllerInputError, make_controller

N = 10


def _config(backend: str) -> ControllerConfig:
    return ControllerConfig.from_dict(
        {"horizon": N, "backend": backend, "obstacle_slack_weight": 1000.0}
    )


def _straight_reference() -> tuple[np.ndarray, np.ndarray]:
    states = np.zeros((N + 1, 3))
    states[:, 0] = 0.05 * np.arange(N + 1)
    return states, np.tile([0.5, 0.0], (N, 1))


def test_without_moving_discs_the_problem_is_unchanged() -> None:
    plain = make_controller(_config("rti"), obstacles=[(0.3, 0.0, 0.15)], robot_radius=0.1)
    moving = make_controller(
        _config("rti"), obstacles=[(0.3, 0.0, 0.15)], robot_radius=0.1, moving_radii=[0.1]
    )
    assert moving.model.parameter_size() == plain.model.parameter_size() + N * 2
    assert plain.model.moving_parameter_size() == 0


@pytest.mark.parametrize("backend", ["rti", "ipopt", "fatrop"])
def test_the_plan_keeps_clear_of_a_predicted_disc(backend: str) -> None:
    controller = make_controller(_config(backend), robot_radius=0.1, moving_radii=[0.15])
    states, inputs = _straight_reference()
    # a disc crossing the path: at t + (k+1) h it is at (0.3, 0.4 - 0.1 (k+1))
    centres = np.zeros((N, 1, 2))
    centres[:, 0, 0] = 0.3
    centres[:, 0, 1] = 0.4 - 0.1 * np.arange(1, N + 1)
    for _ in range(3):  # RTI converges over a few calls
        result = controller.solve([0.0, 0.0, 0.0], states, inputs, [0.0, 0.0], centres)
    assert result.success
    gaps = np.hypot(*(result.predicted_states[1:, :2] - centres[:, 0]).T)
    assert np.min(gaps) >= 0.25 - 1e-3  # disc + robot radius (the buffer on top)
    # without the disc the plan goes straight through its path
    free = make_controller(_config(backend), robot_radius=0.1)
    straight = free.solve([0.0, 0.0, 0.0], states, inputs, [0.0, 0.0])
    assert np.min(np.hypot(*(straight.predicted_states[1:, :2] - centres[:, 0]).T)) < 0.25


def test_moving_centres_of_the_wrong_shape_are_refused() -> None:
    controller = make_controller(_config("rti"), robot_radius=0.1, moving_radii=[0.15, 0.1])
    states, inputs = _straight_reference()
    with pytest.raises(ControllerInputError, match="moving_centres"):
        controller.solve([0, 0, 0], states, inputs, [0, 0], np.zeros((N, 1, 2)))
    braked = controller.solve([0, 0, 0], states, inputs, [0, 0], np.full((N, 2, 2), np.nan))
    assert braked.fallback == "brake" and "non-finite" in braked.status
