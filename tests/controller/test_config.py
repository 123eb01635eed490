"""ControllerConfig: the paper's defaults, round trip, bad input naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import ControllerInputError, make_controller
from wifi_nmpc_common.errors import ConfigError


def test_defaults_are_the_papers() -> None:
    config = ControllerConfig.from_dict({})
    assert config.horizon == 10
    assert config.dt == 0.1
    assert np.allclose(config.Q, np.diag([10.0, 10.0, 1.0]))
    assert np.allclose(config.R, np.diag([1.0, 0.5]))
    assert config.v_max == 0.8
    assert config.omega_max == 2.0
    assert config.variant == "nmpc"
    assert config.backend == "rti"
    assert config.terminal_weight == config.Q


def test_round_trip() -> None:
    config = ControllerConfig.from_dict(
        {"variant": "tube", "delta_p99": 0.002, "Q": [[2, 1, 0], [1, 2, 0], [0, 0, 1]]}
    )
    assert ControllerConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"Q": [1, -1, 1]}, "controller.Q"),
        ({"R": [[1, 2], [2, 1]]}, "controller.R"),
        ({"R": [[1, 0], [1, 1]]}, "controller.R"),
        ({"Q_terminal": [1, 1]}, "controller.Q_terminal"),
        ({"horizon": 0}, "controller.horizon"),
        ({"v_max": 0.0}, "controller.v_max"),
        ({"omega_max": -1.0}, "controller.omega_max"),
        ({"dt": 0.0}, "controller.dt"),
        ({"backend": "snopt"}, "controller.backend"),
        ({"rti_condensing_horizon": -1}, "controller.rti_condensing_horizon"),
        ({"rti_condensing_horizon": 501}, "controller.rti_condensing_horizon"),
        ({"rti_qp_solver": "gurobi"}, "controller.rti_qp_solver"),
        ({"variant": "lqr"}, "controller.variant"),
        ({"nominal_delay": -0.1}, "controller.nominal_delay"),
        ({"nominal_delay": 0.02, "tau_max": 0.01}, "controller.tau_max"),
        ({"delta_p99": float("nan")}, "controller.delta_p99"),
        ({"horizn": 10}, "controller.horizn"),
    ],
)
def test_bad_input_names_the_field(data: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError) as error:
        ControllerConfig.from_dict(data)
    assert error.value.field == field


def test_negative_obstacle_radius_is_rejected() -> None:
    config = ControllerConfig.from_dict({"backend": "ipopt"})
    with pytest.raises(ConfigError) as error:
        make_controller(config, obstacles=[(0.0, 0.0, -0.1)], robot_radius=0.1)
    assert error.value.field == "obstacles[0].radius"
    with pytest.raises(ConfigError) as error:
        make_controller(config, obstacles=[], robot_radius=-1.0)
    assert error.value.field == "robot_radius"


def test_wrong_shape_names_the_argument() -> None:
    controller = make_controller(ControllerConfig.from_dict({}))
    with pytest.raises(ControllerInputError, match="reference_states"):
        controller.solve(np.zeros(3), np.zeros((5, 3)), np.zeros((10, 2)), np.zeros(2))


def test_with_latency_fills_the_figures() -> None:
    config = ControllerConfig.from_dict({"variant": "tube"}).with_latency(0.002, 0.0019, 0.003)
    assert (config.nominal_delay, config.delta_p99, config.tau_max) == (0.002, 0.0019, 0.003)
    assert config.variant == "tube"
    with pytest.raises(ConfigError) as error:
        ControllerConfig.from_dict({}).with_latency(0.002, float("nan"))
    assert error.value.field == "controller.delta_p99"
