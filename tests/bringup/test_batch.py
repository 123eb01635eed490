"""The batch closed loop: determinism, delayed-command path, laps, calibration."""

from __future__ import annotations

import numpy as np
import pytest

from wifi6_link_emulator.streams import contention_tables
from wifi_nmpc_bringup.batch.loop import (
    build_controller,
    run_rollout,
)
from wifi_nmpc_bringup.config.calibration import calibrate, calibrated_scenario
from wifi_nmpc_bringup.config.scenario import (
    BatchConfig,
    Scenario,
    load_scenario,
    scenario_from_dict,
)
from wifi_nmpc_common.errors import ConfigError


def _short(name: str, steps: int = 40) -> Scenario:
    return load_scenario(name).replace(steps=steps)


def test_same_seed_same_trajectory_bit_for_bit() -> None:
    scenario = _short("S3")
    first = run_rollout(scenario, 1)
    # A controller and link tables reused from another rollout change nothing.
    controller = build_controller(scenario)
    tables = contention_tables(scenario.link, scenario.seed)
    run_rollout(scenario, 0, controller, tables)
    second = run_rollout(scenario, 1, controller, tables)
    np.testing.assert_array_equal(first.states, second.states)
    np.testing.assert_array_equal(first.commands, second.commands)
    np.testing.assert_array_equal(first.delays, second.delays)


def test_other_rollout_or_seed_draws_other_delays() -> None:
    scenario = _short("S3")
    a = run_rollout(scenario, 0)
    b = run_rollout(scenario, 1)
    c = run_rollout(scenario.replace(seed=99), 0)
    assert not np.array_equal(a.delays, b.delays)
    assert not np.array_equal(a.delays, c.delays)


def test_ideal_link_delivers_everything_at_once() -> None:
    result = run_rollout(_short("S1"), 0)
    assert result.delivered.all()
    np.testing.assert_array_equal(result.delays, 0.0)
    # Command k is in effect from its send time t_k + compute_time: at t_{k+1} it is k.
    np.testing.assert_array_equal(result.applied_seq[1:], np.arange(40))
    np.testing.assert_array_equal(result.applied[1:], result.commands)


def test_commands_arrive_after_send_plus_delay() -> None:
    result = run_rollout(_short("S3"), 0)
    assert np.all(result.send_times == result.times[:-1] + 0.002)
    delivered = result.delays[result.delivered]
    assert np.all(delivered > 0.0)
    # SP = 190 ms against h = 100 ms: the TWT wait spreads the delays widely.
    assert np.max(delivered) - np.min(delivered) > 0.05
    # The command in effect at t_k never is one sent after t_k.
    for k in range(1, 41):
        seq = result.applied_seq[k]
        assert seq < k
        if seq >= 0:
            assert result.send_times[seq] + result.delays[seq] <= result.times[k] + 1e-12


def test_tracking_starts_on_the_reference() -> None:
    # 10 steps: from ~1 s on the (hard) obstacle at t = 2.5 s on the path makes the
    # controller leave the reference to go round it
    result = run_rollout(_short("S1", steps=10), 0)
    np.testing.assert_allclose(result.states[0], result.reference[0])
    assert result.metrics.rmse < 0.05
    assert result.metrics.samples == 10


@pytest.mark.parametrize("name", ["S1", "S3", "S4"])
def test_full_lap_completes(name: str) -> None:
    scenario, _ = calibrated_scenario(load_scenario(name))
    result = run_rollout(scenario, 0)
    assert result.metrics.lap_completed
    assert result.metrics.rmse < 0.5


def test_calibration_fills_the_controller() -> None:
    scenario = load_scenario("S4").replace(batch=BatchConfig(calibration_packets=200))
    calibrated, calibration = calibrated_scenario(scenario)
    assert calibration is not None
    assert not calibrated.calibrate
    assert calibrated.controller.delta_p99 == calibration.delta_p99 > 0.0
    assert calibrated.controller.nominal_delay == calibration.nominal_delay
    assert calibrated.controller.tau_max == calibration.tau_max >= calibration.nominal_delay
    again = calibrate(scenario)
    assert again.statistics.to_dict() == calibration.statistics.to_dict()


def test_uncalibrated_scenario_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"controller\.calibrate"):
        run_rollout(load_scenario("S4").replace(steps=5), 0)


def test_measured_compute_time_sends_after_the_solve() -> None:
    scenario = _short("S2", steps=10)
    data = scenario.to_dict()
    data["batch"]["compute_time"] = "measured"
    result = run_rollout(scenario_from_dict(data), 0)
    np.testing.assert_allclose(result.send_times, result.times[:-1] + result.solve_times)
