"""Delayed-command semantics, timeout braking, noise and determinism of the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.plant import PlantConfig, PlantError, UnicyclePlant
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.world.dynamics import integrate_arc

NO_TIMEOUT = PlantConfig(command_timeout=None)


def test_command_takes_effect_at_arrival_time() -> None:
    plant = UnicyclePlant(NO_TIMEOUT, [0.0, 0.0, 0.0])
    plant.submit(seq=0, send_time=0.0, arrival_time=0.3, v=1.0, omega=0.0)
    plant.advance_to(1.0)
    # At rest until 0.3 s, then 0.7 s at 1 m/s.
    np.testing.assert_allclose(plant.state, [0.7, 0.0, 0.0], atol=1e-15)
    assert plant.time == 1.0
    np.testing.assert_array_equal(plant.applied_input, [1.0, 0.0])


def test_piecewise_inputs_match_composed_arcs() -> None:
    plant = UnicyclePlant(NO_TIMEOUT, [0.1, 0.2, 0.3])
    plant.submit(0, 0.0, 0.05, 0.5, 0.4)
    plant.submit(1, 0.1, 0.17, 0.2, -1.0)
    plant.advance_to(0.1)
    plant.advance_to(0.25)
    expected = integrate_arc([0.1, 0.2, 0.3], 0.0, 0.0, 0.05)
    expected = integrate_arc(expected, 0.5, 0.4, 0.12)
    expected = integrate_arc(expected, 0.2, -1.0, 0.08)
    np.testing.assert_allclose(plant.state, expected, atol=1e-15)


def test_stale_command_is_discarded() -> None:
    """Command 0 overtaken by command 1: 0 arrives later and changes nothing."""
    plant = UnicyclePlant(NO_TIMEOUT, [0.0, 0.0, 0.0])
    plant.submit(seq=0, send_time=0.0, arrival_time=0.25, v=5.0, omega=0.0)
    plant.submit(seq=1, send_time=0.1, arrival_time=0.12, v=1.0, omega=0.0)
    plant.advance_to(0.5)
    np.testing.assert_allclose(plant.state, [0.38, 0.0, 0.0], atol=1e-15)
    assert plant.discarded == [0]
    assert [c.seq for c in plant.applied] == [1]
    assert plant.applied_seq == 1


def test_lost_command_changes_nothing() -> None:
    """Command 1 lost (never submitted): command 0 keeps holding."""
    plant = UnicyclePlant(NO_TIMEOUT, [0.0, 0.0, 0.0])
    plant.submit(0, 0.0, 0.0, 1.0, 0.5)
    plant.submit(2, 0.2, 0.2, 1.0, 0.5)
    plant.advance_to(0.3)
    np.testing.assert_allclose(plant.state, integrate_arc([0, 0, 0], 1.0, 0.5, 0.3), atol=1e-15)


def test_same_arrival_time_applies_in_seq_order() -> None:
    plant = UnicyclePlant(NO_TIMEOUT, [0.0, 0.0, 0.0])
    plant.submit(3, 0.0, 0.1, 2.0, 0.0)
    plant.submit(2, 0.0, 0.1, 1.0, 0.0)
    plant.advance_to(0.2)
    # 2 then 3 at the same instant: 3 holds, nothing stale.
    np.testing.assert_allclose(plant.state, [0.2, 0.0, 0.0], atol=1e-15)
    assert plant.discarded == []


def test_timeout_brakes_and_next_command_resumes() -> None:
    plant = UnicyclePlant(PlantConfig(command_timeout=0.5), [0.0, 0.0, 0.0])
    plant.submit(0, 0.0, 0.0, 1.0, 0.0)
    plant.advance_to(2.0)
    # Moves 0.5 s at 1 m/s, then brakes.
    np.testing.assert_allclose(plant.state, [0.5, 0.0, 0.0], atol=1e-15)
    assert plant.braked and plant.timeouts == [0.5]
    np.testing.assert_array_equal(plant.applied_input, [0.0, 0.0])
    plant.submit(1, 2.0, 2.1, 0.0, 1.0)
    plant.advance_to(2.3)
    np.testing.assert_allclose(plant.state, [0.5, 0.0, 0.2], atol=1e-15)
    assert not plant.braked


def test_timeout_counts_from_last_command_taking_effect() -> None:
    plant = UnicyclePlant(PlantConfig(command_timeout=0.5), [0.0, 0.0, 0.0])
    for k in range(5):  # a command every 0.4 s keeps the robot going
        plant.submit(k, 0.4 * k, 0.4 * k, 1.0, 0.0)
    plant.advance_to(1.7)
    np.testing.assert_allclose(plant.state, [1.7, 0.0, 0.0], atol=1e-12)
    plant.advance_to(3.0)
    np.testing.assert_allclose(plant.state, [2.1, 0.0, 0.0], atol=1e-12)  # braked at 1.6+0.5


def test_stale_command_does_not_refresh_timeout() -> None:
    plant = UnicyclePlant(PlantConfig(command_timeout=0.5), [0.0, 0.0, 0.0])
    plant.submit(1, 0.0, 0.0, 1.0, 0.0)
    plant.submit(0, 0.0, 0.4, 3.0, 0.0)  # stale
    plant.advance_to(1.0)
    np.testing.assert_allclose(plant.state, [0.5, 0.0, 0.0], atol=1e-15)


def test_no_command_means_rest() -> None:
    plant = UnicyclePlant(PlantConfig(), [1.0, 2.0, 3.0])
    plant.advance_to(10.0)
    np.testing.assert_array_equal(plant.state, [1.0, 2.0, 3.0])


def test_time_cannot_go_backwards_and_past_arrivals_rejected() -> None:
    plant = UnicyclePlant(PlantConfig(), [0.0, 0.0, 0.0])
    plant.advance_to(1.0)
    with pytest.raises(PlantError, match="backwards"):
        plant.advance_to(0.5)
    with pytest.raises(PlantError, match="before the plant's time"):
        plant.submit(0, 0.0, 0.9, 1.0, 0.0)


def test_apply_now_is_the_graph_path() -> None:
    plant = UnicyclePlant(NO_TIMEOUT, [0.0, 0.0, 0.0])
    plant.advance_to(0.1)
    assert plant.apply_now(5, 1.0, 0.0)
    assert not plant.apply_now(4, 9.0, 0.0)
    plant.advance_to(0.3)
    np.testing.assert_allclose(plant.state, [0.2, 0.0, 0.0], atol=1e-15)


def _noisy_run(seed: int) -> np.ndarray:
    config = PlantConfig(
        process_noise_density=(0.01, 0.01, 0.02), odometry_noise_std=(0.01, 0.01, 0.01)
    )
    plant = UnicyclePlant(config, [0.0, 0.0, 0.0], child_rng(seed, "plant"))
    rows = []
    for k in range(50):
        plant.submit(k, 0.1 * k, 0.1 * k + 0.03, 0.5, math.sin(k))
        plant.advance_to(0.1 * (k + 1))
        rows.append(np.concatenate((plant.state, plant.measure())))
    return np.array(rows)


def test_seeded_noise_is_deterministic() -> None:
    a, b, c = _noisy_run(7), _noisy_run(7), _noisy_run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # Noise is there: measurement differs from the true state.
    assert np.max(np.abs(a[:, 3:] - a[:, :3])) > 0


def test_plant_config_validation() -> None:
    assert PlantConfig.from_dict(PlantConfig().to_dict()) == PlantConfig()
    assert PlantConfig.from_dict({"command_timeout": None}).command_timeout is None
    with pytest.raises(ConfigError, match=r"plant\.command_timeout: must be in \(0, inf\)"):
        PlantConfig.from_dict({"command_timeout": 0})
    with pytest.raises(ConfigError, match=r"plant\.odometry_noise_std\[1\]: must be in \[0, inf\)"):
        PlantConfig.from_dict({"odometry_noise_std": [0.0, -1.0, 0.0]})
    with pytest.raises(ConfigError, match=r"plant\.initial_state: must have 3 items"):
        PlantConfig.from_dict({"initial_state": [0.0, 1.0]})
    with pytest.raises(ConfigError, match=r"plant\.timeout: unknown key"):
        PlantConfig.from_dict({"timeout": 1.0})


def test_process_noise_variance_grows_with_time() -> None:
    """Wiener increments: Var(x(T)) = density^2 * T, whatever the segmentation."""
    density, horizon, runs = 0.2, 2.0, 4000
    rng = child_rng(3, "noise")
    finals = np.empty((runs, 3))
    config = PlantConfig(command_timeout=None, process_noise_density=(density, density, 0.0))
    for i in range(runs):
        plant = UnicyclePlant(config, [0.0, 0.0, 0.0], rng)
        plant.advance_to(0.7)  # two segments of different length
        plant.advance_to(horizon)
        finals[i] = plant.state
    variance = np.var(finals[:, :2], axis=0)
    np.testing.assert_allclose(variance, density**2 * horizon, rtol=0.1)
    np.testing.assert_array_equal(finals[:, 2], 0.0)


def test_start_state_defaults_to_the_reference() -> None:
    assert np.array_equal(PlantConfig().start_state([1.5, 0.0, 1.0]), [1.5, 0.0, 1.0])
    config = PlantConfig(initial_state=(0.0, 1.0, 2.0), initial_offset=(0.1, 0.0, -0.5))
    np.testing.assert_allclose(config.start_state([9.0, 9.0, 9.0]), [0.1, 1.0, 1.5])


def test_the_plant_reports_every_command_that_reached_it() -> None:
    plant = UnicyclePlant(PlantConfig(), [0.0, 0.0, 0.0])
    plant.submit(0, 0.0, 0.05, 0.1, 0.0)
    plant.submit(2, 0.2, 0.21, 0.1, 0.0)
    plant.submit(1, 0.1, 0.3, 0.1, 0.0)  # stale on arrival: discarded, still reported
    plant.advance_to(0.4)
    assert [(r.seq, r.arrival_time) for r in plant.received] == [(0, 0.05), (2, 0.21), (1, 0.3)]
    assert plant.discarded == [1]


def test_float_rounding_twins_of_one_instant_draw_no_extra_process_noise() -> None:
    """3 * 0.1 and 6 / 20 are one instant (0.3 s): stopping at both draws noise once."""
    config = PlantConfig(process_noise_density=(0.02, 0.02, 0.02))

    def run(stops: list[float]) -> np.ndarray:
        plant = UnicyclePlant(config, np.zeros(3), child_rng(4, "twins"))
        plant.submit(0, 0.0, 0.0, 0.5, 0.3)
        for stop in stops:
            plant.advance_to(stop)
        return plant.state

    assert 3 * 0.1 != 6 / 20
    once, twice = run([6 / 20, 0.5]), run([6 / 20, 3 * 0.1, 0.5])
    assert np.allclose(once, twice, atol=1e-15)
    assert not np.allclose(run([0.25, 0.5]), once)  # a real stop draws its own increment
