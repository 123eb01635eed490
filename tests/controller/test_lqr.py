"""The NMPC's first input against the finite-horizon LQR of the linearised error dynamics.

Reference: a straight line along x at constant speed v_r (theta_r = 0, u_r =
(v_r, 0)). The unicycle linearised at rest is not controllable, about this
motion it is: Euler error dynamics e+ = A e + B du with
A = [[1, 0, 0], [0, 1, h v_r], [0, 0, 1]], B = h [[1, 0], [0, 0], [0, 1]].
The Riccati recursion with P_N = Q_f gives du_0 = -K_0 e_0; with a 1 cm / 0.01
rad offset the NMPC must agree up to second-order terms.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller

V_REF = 0.5


def lqr_first_gain(config: ControllerConfig, v_ref: float) -> NDArray[np.float64]:
    h = config.dt
    a = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, h * v_ref], [0.0, 0.0, 1.0]])
    b = h * np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    q, r = np.array(config.Q), np.array(config.R)
    p = np.array(config.terminal_weight)
    gain = np.zeros((2, 3))
    for _ in range(config.horizon):
        gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        p = q + a.T @ p @ (a - b @ gain)
    return gain


def straight_reference(n: int, h: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    times = np.arange(n + 1) * h
    states = np.column_stack([V_REF * times, np.zeros(n + 1), np.zeros(n + 1)])
    inputs = np.tile([V_REF, 0.0], (n, 1))
    return states, inputs


@pytest.mark.parametrize("backend", ["ipopt", "fatrop", "rti"])
@pytest.mark.parametrize("offset", [(0.0, 0.01, 0.0), (0.01, -0.005, 0.01), (0.0, 0.0, -0.01)])
def test_first_input_matches_riccati(backend: str, offset: tuple[float, float, float]) -> None:
    config = ControllerConfig.from_dict({"backend": backend})
    controller = make_controller(config)
    x_ref, u_ref = straight_reference(config.horizon, config.dt)
    error = np.array(offset)
    result = controller.solve(x_ref[0] + error, x_ref, u_ref, u_ref[0])
    assert result.success, result.status
    expected = u_ref[0] - lqr_first_gain(config, V_REF) @ error
    du_expected = expected - u_ref[0]
    du_actual = result.u - u_ref[0]
    # second-order terms of a 1 cm offset: well below 2 % of the first-order answer
    assert np.allclose(du_actual, du_expected, atol=0.02 * np.abs(du_expected).max() + 1e-6)


def test_riccati_gain_is_not_trivial() -> None:
    gain = lqr_first_gain(ControllerConfig.from_dict({}), V_REF)
    assert abs(gain[1, 1]) > 0.1  # lateral error steers: controllable about motion
