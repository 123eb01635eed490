"""Plans satisfy the (tightened) constraints; every backend agrees with IPOPT."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import ControlResult, make_controller

OBSTACLE = (1.0, 0.2, 0.15)  # on the way (clearance 0.25 m > 0.2 m), one side clearly better
ROBOT_RADIUS = 0.1


def reference(n: int, h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Straight line at 0.6 m/s through the neighbourhood of OBSTACLE."""
    times = np.arange(n + 1) * h
    states = np.column_stack([0.4 + 0.6 * times, np.zeros(n + 1), np.zeros(n + 1)])
    return states, np.tile([0.6, 0.0], (n, 1))


def solve(backend: str, **extra: object) -> tuple[ControlResult, ControllerConfig, float]:
    config = ControllerConfig.from_dict({"backend": backend, **extra})
    controller = make_controller(config, obstacles=[OBSTACLE], robot_radius=ROBOT_RADIUS)
    x_ref, u_ref = reference(config.horizon, config.dt)
    state = np.array([0.4, 0.0, 0.0])
    result = controller.solve(state, x_ref, u_ref, u_ref[0])
    return result, config, controller.margins.obstacle


CASES = [
    ("ipopt", {}),
    ("fatrop", {}),
    ("rti", {"rti_iterations": 30}),
    ("rti", {"rti_iterations": 30, "rti_qp_solver": "hpipm"}),  # the stage-structured QP
]


@pytest.mark.parametrize(("backend", "extra"), CASES)
@pytest.mark.parametrize("tightening", ["state", "paper"])
def test_plan_satisfies_tightened_constraints(
    backend: str, extra: dict[str, object], tightening: str
) -> None:
    result, config, obstacle_margin = solve(
        backend,
        variant="tube",
        delta_p99=0.01,
        tightening=tightening,
        obstacle_slack_weight=0.0,
        **extra,
    )
    assert result.success, result.status
    assert result.margins["v"] > 0.0
    v_limit = config.v_max - result.margins["v"]
    omega_limit = config.omega_max - result.margins["omega"]
    assert np.all(np.abs(result.predicted_inputs[:, 0]) <= v_limit + 1e-6)
    assert np.all(np.abs(result.predicted_inputs[:, 1]) <= omega_limit + 1e-6)
    clearance = OBSTACLE[2] + ROBOT_RADIUS + obstacle_margin + config.clearance_buffer
    distances = np.hypot(
        result.predicted_states[1:, 0] - OBSTACLE[0], result.predicted_states[1:, 1] - OBSTACLE[1]
    )
    assert np.all(distances >= clearance - 1e-5)
    # the obstacle is on the way: the constraint is active, so the check is not vacuous
    assert distances.min() < clearance + 0.02


def test_single_rti_step_is_nearly_feasible() -> None:
    result, _, _ = solve("rti", obstacle_slack_weight=0.0)
    assert result.success
    clearance = OBSTACLE[2] + ROBOT_RADIUS
    distances = np.hypot(
        result.predicted_states[1:, 0] - OBSTACLE[0], result.predicted_states[1:, 1] - OBSTACLE[1]
    )
    assert np.all(distances >= clearance - 0.02)  # linearised constraints, one step


@pytest.mark.parametrize(("backend", "extra"), CASES[1:])
@pytest.mark.parametrize("slack", [0.0, 1000.0])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_backend_agrees_with_ipopt(
    backend: str, extra: dict[str, object], slack: float, integrator: str
) -> None:
    common = {"obstacle_slack_weight": slack, "integrator": integrator}
    baseline, _, _ = solve("ipopt", **common)
    result, _, _ = solve(backend, **common, **extra)
    assert baseline.success and result.success
    assert np.allclose(result.u, baseline.u, atol=1e-3)
    assert np.allclose(result.predicted_states, baseline.predicted_states, atol=1e-3)
    assert result.cost == pytest.approx(baseline.cost, rel=1e-3, abs=1e-6)


def test_delay_compensated_prediction_runs_the_held_input_first() -> None:
    delay = 0.03
    config = ControllerConfig.from_dict(
        {
            "backend": "ipopt",
            "variant": "delay_compensated",
            "nominal_delay": delay,
            "tau_max": delay,
        }
    )
    controller = make_controller(config)
    x_ref, u_ref = reference(config.horizon, config.dt)
    u_prev = np.array([0.2, 0.5])
    state = np.array([0.4, 0.05, 0.1])
    result = controller.solve(state, x_ref, u_ref, u_prev)
    assert result.success
    v0, w0 = result.u

    def euler(x: NDArray[np.float64], v: float, w: float, t: float) -> NDArray[np.float64]:
        return x + t * np.array([v * math.cos(x[2]), v * math.sin(x[2]), w])

    held = euler(state, float(u_prev[0]), float(u_prev[1]), delay)
    expected = euler(held, float(v0), float(w0), config.dt - delay)
    assert np.allclose(result.predicted_states[1], expected, atol=1e-9)
    # and it differs from the uncompensated prediction
    plain = euler(state, float(v0), float(w0), config.dt)
    assert not np.allclose(result.predicted_states[1], plain, atol=1e-4)
