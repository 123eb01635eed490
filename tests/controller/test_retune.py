"""One build for the standard NMPC and every tube calibration: margins are OCP parameters."""

from __future__ import annotations

import numpy as np
import pytest

from wifi_mpc_controller.config import ControllerConfig, structure_differences, structure_key
from wifi_mpc_controller.controller import Controller, make_controller
from wifi_mpc_controller.rollout import run_closed_loop
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.reference import Lemniscate

OBSTACLES = [(0.0, 0.0, 0.15), (0.7071067811865476, 0.5, 0.15)]
ROBOT_RADIUS = 0.1


def _closed_loop(controller: Controller, steps: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Commands and last plan of a short nominal closed loop on the lemniscate."""
    reference = Lemniscate()
    start = reference.state(0.0) + np.array([0.05, -0.05, 0.0])
    record = run_closed_loop(controller, reference.states, reference.inputs, start, steps)
    assert controller._plan is not None
    return record.inputs, controller._plan.states


@pytest.mark.parametrize("backend", ["rti", "ipopt"])
def test_a_retuned_controller_equals_a_new_build(backend: str) -> None:
    standard = ControllerConfig.from_dict({"backend": backend})
    tube = ControllerConfig.from_dict({"backend": backend, "variant": "tube", "delta_p99": 0.05})
    assert structure_key(standard) == structure_key(tube)
    reused = make_controller(standard, OBSTACLES, ROBOT_RADIUS)
    standard_commands, _ = _closed_loop(reused)
    reused.retune(tube)
    retuned_commands, retuned_plan = _closed_loop(reused)
    fresh = make_controller(tube, OBSTACLES, ROBOT_RADIUS)
    fresh_commands, fresh_plan = _closed_loop(fresh)
    assert np.array_equal(retuned_commands, fresh_commands)
    assert np.array_equal(retuned_plan, fresh_plan)
    assert reused.margins == fresh.margins and reused.margins.v > 0.0
    # the margins act: the tube's commands respect the tightened speed limit
    assert np.abs(retuned_commands[:, 0]).max() <= 0.8 - reused.margins.v + 1e-9
    assert not np.array_equal(retuned_commands, standard_commands)
    # and back: the standard controller's answers again
    reused.retune(standard)
    assert np.array_equal(_closed_loop(reused)[0], standard_commands)


def test_the_obstacle_margin_is_a_parameter_of_the_built_ocp() -> None:
    tube = ControllerConfig.from_dict({"variant": "tube", "delta_p99": 0.05})
    controller = make_controller(ControllerConfig.from_dict({}), OBSTACLES, ROBOT_RADIUS)
    controller.retune(tube)
    margin = controller.margins.obstacle
    assert margin > 0.05
    # the detour discs follow the margin; the OCP's clearance rows take it as a parameter
    base = ROBOT_RADIUS + 0.15 + tube.clearance_buffer
    assert controller._obstacle_rows[0][2] == pytest.approx(base + margin)
    z = np.zeros(3)
    row = controller.model.stage_constraint(z, np.zeros(2), np.zeros(controller.model.ns), margin)
    # at the first obstacle's centre the row is -(clearance + margin) (slack 0)
    assert float(row[0]) == pytest.approx(-(base + margin), abs=1e-4)


def test_retune_refuses_a_structural_change() -> None:
    controller = make_controller(ControllerConfig.from_dict({}), OBSTACLES, ROBOT_RADIUS)
    with pytest.raises(ConfigError, match=r"controller\.horizon"):
        controller.retune(ControllerConfig.from_dict({"horizon": 12}))
    delay = ControllerConfig.from_dict(
        {"variant": "delay_compensated", "nominal_delay": 0.02, "tau_max": 0.02}
    )
    with pytest.raises(ConfigError, match=r"controller\.variant"):
        controller.retune(delay)
    assert structure_differences(ControllerConfig.from_dict({}), delay)[0] == "variant"


def test_structure_key_keeps_the_delay_model_of_the_delay_compensated_variant() -> None:
    def delay(d: float) -> ControllerConfig:
        return ControllerConfig.from_dict(
            {"variant": "delay_compensated", "nominal_delay": d, "tau_max": d}
        )

    assert structure_key(delay(0.01)) != structure_key(delay(0.02))
    tube_a = ControllerConfig.from_dict({"variant": "tube", "nominal_delay": 0.01, "tau_max": 0.01})
    tube_b = ControllerConfig.from_dict({"variant": "tube", "nominal_delay": 0.09, "tau_max": 0.09})
    assert structure_key(tube_a) == structure_key(tube_b)
