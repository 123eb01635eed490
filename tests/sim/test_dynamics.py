"""Closed-form arcs of the unicycle against analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_common.world.dynamics import integrate_arc, integrate_inputs, sinc, wrap_angle


def test_straight_line() -> None:
    state = integrate_arc([1.0, -2.0, math.pi / 6], 0.5, 0.0, 4.0)
    expected = [1.0 + 2.0 * math.cos(math.pi / 6), -2.0 + 2.0 * math.sin(math.pi / 6), math.pi / 6]
    np.testing.assert_allclose(state, expected, atol=1e-15)


def test_pure_rotation() -> None:
    state = integrate_arc([0.3, 0.4, 0.1], 0.0, -1.25, 2.0)
    np.testing.assert_allclose(state, [0.3, 0.4, 0.1 - 2.5], atol=1e-15)


@pytest.mark.parametrize("omega", [0.7, -0.7, 3.0, 1e-7])
def test_constant_curvature_circle(omega: float) -> None:
    v, theta0, duration = 0.6, 0.4, 1.7
    radius = v / omega
    # Centre of the circle is to the left of the heading (for omega > 0).
    cx, cy = -radius * math.sin(theta0), radius * math.cos(theta0)
    theta = theta0 + omega * duration
    expected = [cx + radius * math.sin(theta), cy - radius * math.cos(theta), theta]
    state = integrate_arc([0.0, 0.0, theta0], v, omega, duration)
    np.testing.assert_allclose(state, expected, atol=1e-9)
    # The end point lies on the circle.
    assert math.hypot(state[0] - cx, state[1] - cy) == pytest.approx(abs(radius), rel=1e-9)


def test_full_circle_returns_to_start() -> None:
    state = integrate_arc([1.0, 2.0, 0.0], 0.5, 0.5, 2 * math.pi / 0.5)
    np.testing.assert_allclose(state[:2], [1.0, 2.0], atol=1e-12)


def test_arcs_compose() -> None:
    """Two half-steps equal one step (the closed form is exact, not an approximation)."""
    one = integrate_arc([0.0, 0.0, 0.2], 0.8, 1.3, 0.1)
    two = integrate_arc(integrate_arc([0.0, 0.0, 0.2], 0.8, 1.3, 0.05), 0.8, 1.3, 0.05)
    np.testing.assert_allclose(one, two, atol=1e-15)


def test_sinc_small_argument_is_continuous() -> None:
    for a in (1e-3, 1e-4, 9.9e-5, 1e-8, 0.0):
        assert sinc(a) == pytest.approx(math.sin(a) / a if a else 1.0, rel=1e-15)


def test_integrate_inputs_matches_steps() -> None:
    inputs = np.array([[0.5, 0.1], [0.4, -0.3], [0.0, 1.0]])
    states = integrate_inputs([0.0, 0.0, 0.0], inputs, 0.1)
    x = np.zeros(3)
    for k, (v, omega) in enumerate(inputs):
        x = integrate_arc(x, v, omega, 0.1)
        np.testing.assert_array_equal(states[k + 1], x)


def test_negative_duration_rejected() -> None:
    with pytest.raises(ValueError, match="duration"):
        integrate_arc([0.0, 0.0, 0.0], 1.0, 0.0, -0.1)


def test_wrap_angle() -> None:
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
