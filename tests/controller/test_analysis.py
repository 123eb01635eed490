"""Analysis functions against their closed forms; the design command end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_mpc_controller.analysis import (
    burst_exceedance,
    expected_burst_length,
    feasibility_threshold,
    horizon_probability,
    input_jacobian,
    input_lipschitz_bound,
    is_feasible,
    measure_closed_loop_gain,
    recommend_twt_interval,
)
from wifi_mpc_controller.config import ControllerConfig
from wifi_mpc_controller.controller import make_controller
from wifi_nmpc_bringup.design import LatencyFigures, main, make_report
from wifi_nmpc_common.errors import ConfigError


@pytest.mark.parametrize("norm", ["inf", "2"])
def test_l_u_of_the_unicycle_is_one(norm: str) -> None:
    assert input_lipschitz_bound(norm) == pytest.approx(1.0, abs=1e-12)


def test_input_jacobian_has_orthonormal_columns() -> None:
    for theta in np.linspace(-math.pi, math.pi, 17):
        b = input_jacobian(float(theta))
        assert np.allclose(b.T @ b, np.eye(2))


def test_feasibility_condition_eq8() -> None:
    assert feasibility_threshold(0.1, 1.0) == pytest.approx(0.05)
    assert is_feasible(0.00192, 0.1)
    assert not is_feasible(0.09197, 0.1)
    with pytest.raises(ConfigError):
        feasibility_threshold(0.0)


def test_burst_figures_of_the_paper() -> None:
    p = 0.128
    assert burst_exceedance(p) == pytest.approx(p**2 / (1 - p) ** 2)
    assert burst_exceedance(p) == pytest.approx(0.0215, abs=5e-4)  # paper: ~0.021
    assert horizon_probability(p, 10) == pytest.approx(0.872**10)
    assert expected_burst_length(p) == pytest.approx(7.8125)
    with pytest.raises(ConfigError):
        burst_exceedance(1.0)


def test_recommended_interval_divides_h() -> None:
    assert recommend_twt_interval(0.1) == pytest.approx(0.1)
    assert recommend_twt_interval(0.1, [0.19, 0.05, 0.2, 0.025]) == pytest.approx(0.05)
    with pytest.raises(ConfigError):
        recommend_twt_interval(0.1, [0.19, 0.07])


def test_closed_loop_gain_from_rollouts() -> None:
    config = ControllerConfig.from_dict({"backend": "rti"})
    controller = make_controller(config)

    def states(times: np.ndarray) -> np.ndarray:
        return np.column_stack([0.5 * np.sin(times), 0.5 * (1 - np.cos(times)), times])

    def inputs(times: np.ndarray) -> np.ndarray:
        return np.tile([0.5, 1.0], (len(times), 1))

    rng = np.random.default_rng(3)
    delays = rng.uniform(0.0, 0.02, size=30)
    gain = measure_closed_loop_gain(controller, states, inputs, np.array([0.0, 0.0, 0.0]), delays)
    assert gain.per_step.size > 0
    assert np.all(np.isfinite(gain.per_step))
    # one-step deviation / (|w| h) <= d/h <= 0.2 up to the heading-induced term
    assert 0.0 < gain.l_ctrl <= 0.3
    no_delay = measure_closed_loop_gain(controller, states, inputs, np.zeros(3), np.zeros(10))
    assert no_delay.l_ctrl == 0.0


def test_design_report_figures() -> None:
    config = ControllerConfig.from_dict({})
    aligned = make_report(LatencyFigures("a", 2.14e-3, 1.92e-3, 3.03e-3, 0.128, 0.1, 8), config)
    misaligned = make_report(
        LatencyFigures("b", 93.63e-3, 91.97e-3, 184.5e-3, 0.128, 0.19, 32), config
    )
    assert aligned.feasible and aligned.twt_aligned
    assert not misaligned.feasible and misaligned.twt_aligned is False
    assert aligned.recommended_twt_interval == pytest.approx(0.1)
    assert misaligned.state_margins[0] > aligned.state_margins[0] > 0.0


def test_design_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--paper"]) == 0
    out = capsys.readouterr().out
    assert "FEASIBLE" in out and "INFEASIBLE" in out
    assert main(["--d-bar", "0.002", "--delta-p99", "0.06", "--p", "0.2"]) == 0
    assert "INFEASIBLE" in capsys.readouterr().out
    assert main(["--d-bar", "0.002", "--delta-p99", "0.002", "--l-ctrl"]) == 0
    assert "L_ctrl (eq. 7" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["--d-bar", "-0.1", "--delta-p99", "0.01"], "--d-bar"),
        (["--d-bar", "0.01"], "--d-bar/--delta-p99"),
        (["--d-bar", "0.01", "--delta-p99", "0.01", "--p", "1.5"], "p"),
        (["--stas", "8"], "--twt-interval"),
        ([], "arguments"),
        (["--paper", "--horizon", "0"], "horizon"),
    ],
)
def test_design_bad_input_one_line_exit_2(
    argv: list[str], name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert name in err
