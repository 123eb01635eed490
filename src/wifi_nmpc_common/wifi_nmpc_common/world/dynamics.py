"""Exact unicycle kinematics under a constant input (closed-form arcs).

State ``[px, py, theta]`` ([m], [m], [rad]), input ``[v, omega]`` ([m/s], [rad/s]).
Under a constant input the robot moves on a circular arc (a straight line when
``omega == 0``); the end point of the arc is, exactly,

    px' = px + v*T * sinc(omega*T/2) * cos(theta + omega*T/2)
    py' = py + v*T * sinc(omega*T/2) * sin(theta + omega*T/2)
    theta' = theta + omega*T

with ``sinc(a) = sin(a)/a`` (chord of the arc), which stays accurate as
``omega -> 0``. The heading is not wrapped, so it stays continuous over a run
(use :func:`wrap_angle` to compare headings).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Below this |a| the Taylor series of sin(a)/a is exact to double precision.
_SINC_SERIES_LIMIT = 1e-4


def sinc(a: float) -> float:
    """Return ``sin(a)/a`` (1 at 0), accurate for small ``a``."""
    if abs(a) < _SINC_SERIES_LIMIT:
        a2 = a * a
        return 1.0 - a2 / 6.0 + a2 * a2 / 120.0
    return math.sin(a) / a


def arc_step(
    px: float, py: float, theta: float, v: float, omega: float, duration: float
) -> tuple[float, float, float]:
    """Scalar form of :func:`integrate_arc` (no arrays, for tight loops).

    Args:
        px, py: position [m]; theta: heading [rad].
        v: linear velocity [m/s]; omega: angular velocity [rad/s].
        duration: time the input is held [s] (may be 0).
    """
    half_turn = 0.5 * omega * duration
    chord = v * duration * sinc(half_turn)
    direction = theta + half_turn
    return (
        px + chord * math.cos(direction),
        py + chord * math.sin(direction),
        theta + omega * duration,
    )


def integrate_arc(
    state: FloatArray | tuple[float, float, float] | list[float],
    v: float,
    omega: float,
    duration: float,
) -> FloatArray:
    """Integrate the unicycle exactly under a constant input.

    Args:
        state: ``[px, py, theta]`` ([m], [m], [rad]).
        v: linear velocity [m/s].
        omega: angular velocity [rad/s].
        duration: time the input is held [s], ``>= 0``.

    Returns:
        The state after ``duration`` as a new (3,) array.

    Raises:
        ValueError: ``duration`` is negative or the state has not 3 entries.
    """
    if duration < 0.0:
        raise ValueError(f"duration must be >= 0 [s], got {duration}")
    if len(state) != 3:
        raise ValueError(f"state must have 3 entries [px, py, theta], got {len(state)}")
    px, py, theta = (float(value) for value in state)
    return np.array(arc_step(px, py, theta, float(v), float(omega), float(duration)))


def integrate_inputs(
    state: FloatArray | tuple[float, float, float] | list[float],
    inputs: FloatArray,
    dt: float,
) -> FloatArray:
    """Roll the unicycle out exactly under a piecewise-constant input sequence.

    Args:
        state: initial ``[px, py, theta]``.
        inputs: (n, 2) array of ``[v, omega]``, each held for ``dt``.
        dt: hold time of each input [s].

    Returns:
        (n+1, 3) array of states at ``0, dt, ..., n*dt``.
    """
    inputs = np.asarray(inputs, dtype=float)
    states = np.empty((inputs.shape[0] + 1, 3))
    states[0] = np.asarray(state, dtype=float)
    px, py, theta = (float(value) for value in states[0])
    for k, (v, omega) in enumerate(inputs):
        px, py, theta = arc_step(px, py, theta, float(v), float(omega), dt)
        states[k + 1] = (px, py, theta)
    return states


def wrap_angle(angle: float) -> float:
    """Return ``angle`` [rad] wrapped into ``[-pi, pi)``."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
