"""Lemniscate reference and world checks against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.dynamics import integrate_arc, wrap_angle
from wifi_nmpc_common.world.reference import Lemniscate, ReferenceConfig
from wifi_nmpc_common.world.world import Obstacle, World, WorldConfig


def test_lemniscate_satisfies_implicit_equation() -> None:
    reference = Lemniscate()
    positions = reference.states(np.linspace(0.0, 20.0, 101))[:, :2]
    x, y = positions[:, 0], positions[:, 1]
    a = 1.5
    np.testing.assert_allclose((x**2 + y**2) ** 2, a**2 * (x**2 - y**2), atol=1e-12)


def test_crossing_tips_and_period() -> None:
    reference = Lemniscate()
    np.testing.assert_allclose(reference.state(0.0), [1.5, 0.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(reference.state(5.0)[:2], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(reference.state(10.0), [-1.5, 0.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(reference.state(20.0), reference.state(0.0), atol=1e-12)


def test_derivatives_match_finite_differences() -> None:
    reference = Lemniscate()
    s = np.linspace(0.0, 2 * math.pi, 37)
    first, second = reference.derivatives(s)
    h = 1e-5
    np.testing.assert_allclose(
        first, (reference.point(s + h) - reference.point(s - h)) / (2 * h), atol=1e-8
    )
    np.testing.assert_allclose(
        second,
        (reference.point(s + h) - 2 * reference.point(s) + reference.point(s - h)) / h**2,
        atol=1e-4,
    )


def test_peak_speed_within_v_max_and_closed_form() -> None:
    reference = Lemniscate()
    # Fastest at the tips: |dp/ds| = a there, ds/dt = 2 pi / period.
    assert reference.peak_speed() == pytest.approx(1.5 * 2 * math.pi / 20.0, rel=1e-9)
    assert reference.peak_speed() < 0.8
    # Lemniscate length = 2 * lemniscate constant * a (lemniscate constant 2.622057...).
    assert reference.length() == pytest.approx(2 * 2.62205755429 * 1.5, rel=1e-6)


def test_heading_is_continuous_and_tangent() -> None:
    reference = Lemniscate()
    times = np.linspace(0.0, 40.0, 4001)
    states = reference.states(times)
    assert np.max(np.abs(np.diff(states[:, 2]))) < 0.02
    velocity = np.gradient(states[:, :2], times, axis=0)
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    errors = [wrap_angle(a - b) for a, b in zip(heading[1:-1], states[1:-1, 2], strict=True)]
    assert max(abs(e) for e in errors) < 1e-3


def test_feed_forward_inputs_reproduce_reference() -> None:
    """Integrating the feed-forward inputs exactly stays on the reference."""
    reference = Lemniscate()
    dt = 0.001
    times = np.arange(0.0, 20.0, dt)
    inputs = reference.inputs(times + 0.5 * dt)  # midpoint of each hold
    state = reference.state(0.0)
    for v, omega in inputs:
        state = integrate_arc(state, v, omega, dt)
    np.testing.assert_allclose(state[:2], reference.state(20.0)[:2], atol=2e-3)


def test_reference_config_validation() -> None:
    with pytest.raises(ConfigError, match=r"world\.reference\.a: must be in \(0, inf\)"):
        ReferenceConfig.from_dict({"a": 0.0})
    with pytest.raises(ConfigError, match=r"world\.reference\.shape: unknown key"):
        ReferenceConfig.from_dict({"shape": "circle"})
    assert ReferenceConfig.from_dict(ReferenceConfig().to_dict()) == ReferenceConfig()


def test_violation_and_collision() -> None:
    world = World(WorldConfig(robot_radius=0.1, obstacles=(Obstacle(0.0, 0.0, 0.15),)))
    assert world.collides([0.1, 0.0, 0.0]) and world.violates([0.1, 0.0, 0.0])
    assert not world.collides([0.2, 0.0, 0.0]) and world.violates([0.2, 0.0, 0.0])
    assert not world.violates([0.25, 0.0, 0.0])  # touching is not overlapping
    assert not world.violates([0.3, 0.0, 0.0])
    assert world.clearance([0.3, 0.0, 0.0]) == pytest.approx(0.05)
    positions = np.array([[0.1, 0.0], [0.2, 0.0], [0.3, 0.0]])
    np.testing.assert_array_equal(world.violation_mask(positions), [True, True, False])
    np.testing.assert_array_equal(world.collision_mask(positions), [True, False, False])


def test_default_obstacles_are_on_the_path() -> None:
    world = World()
    assert len(world.obstacles) == 3
    path = world.reference.states(np.linspace(0.0, 20.0, 20001))[:, :2]
    for obstacle in world.obstacles:
        gap = np.min(np.hypot(path[:, 0] - obstacle.x, path[:, 1] - obstacle.y))
        assert gap < 1e-3


def test_world_config_validation_and_round_trip() -> None:
    config = WorldConfig()
    assert WorldConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match=r"world\.obstacles\[1\]\.radius: must be in"):
        WorldConfig.from_dict(
            {"obstacles": [{"x": 0, "y": 0, "radius": 1}, {"x": 0, "y": 0, "radius": -1}]}
        )
    with pytest.raises(ConfigError, match=r"world\.obstacles\[0\]\.y: is required"):
        WorldConfig.from_dict({"obstacles": [{"x": 0, "radius": 1}]})
    with pytest.raises(ConfigError, match=r"world\.robot_radius"):
        WorldConfig.from_dict({"robot_radius": -0.1})
