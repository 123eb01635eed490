"""Time-indexed lemniscate-of-Bernoulli reference (paper section VI).

The path, with parameter ``s`` [rad] and half-width ``a`` [m]::

    x(s) = a cos(s) / (1 + sin(s)^2)
    y(s) = a sin(s) cos(s) / (1 + sin(s)^2)

It crosses itself once, at the origin (``s = pi/2`` and ``3 pi/2``); ``s = 0``
is the tip of the right lobe ``(a, 0)``. The timing law is uniform in the
parameter, ``s(t) = phase + 2 pi t / period``: one lap per ``period``.

With ``a = 1.5 m`` and ``period = 20 s`` the speed along the path ranges from
``a / sqrt(2) * 2 pi / period = 0.333 m/s`` (at the crossing) to
``a * 2 pi / period = 0.471 m/s`` (at the tips), inside the paper's
``v_max = 0.8 m/s``, so no speed-limiting timing law is needed;
:meth:`Lemniscate.peak_speed` gives the figure for any configuration.

The heading is the direction of travel, continuous in time (not wrapped): on
this path it stays within ``pi/2 +- 3 pi/4``, so it is ``pi/2`` plus the wrapped
difference from ``pi/2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi_nmpc_common.schema import Section, setting

FloatArray = NDArray[np.float64]

# The heading of the lemniscate stays within this centre +- 3 pi / 4.
_HEADING_CENTRE = 0.5 * math.pi


@dataclass(frozen=True)
class ReferenceConfig(Section):
    """The reference path and its timing (section ``world.reference``)."""

    FIELD = "world.reference"

    type: str = setting(
        "lemniscate", "the path (a lemniscate of Bernoulli)", choices=("lemniscate",)
    )
    a: float = setting(1.5, "half-width: crossing to a tip", "m", low=0.0, low_open=True)
    period: float = setting(20.0, "time of one lap", "s", low=0.0, low_open=True)
    phase: float = setting(
        0.0,
        "path parameter at t = 0; 0 starts at the right tip",
        "rad",
        low=-2 * math.pi,
        high=2 * math.pi,
    )


class Lemniscate:
    """Lemniscate of Bernoulli traversed at a uniform parameter rate.

    Args:
        config: half-width, lap period and start phase.
    """

    def __init__(self, config: ReferenceConfig | None = None) -> None:
        self.config = config if config is not None else ReferenceConfig()
        self.a = self.config.a
        self.period = self.config.period
        self.phase = self.config.phase
        self.parameter_rate = 2.0 * math.pi / self.period  # ds/dt [rad/s]

    # -- path geometry in the parameter s ---------------------------------------------
    def parameter(self, times: ArrayLike) -> FloatArray:
        """Path parameter ``s`` [rad] at ``times`` [s]."""
        return self.phase + self.parameter_rate * np.asarray(times, dtype=float)

    def point(self, s: ArrayLike) -> FloatArray:
        """Positions ``(..., 2)`` [m] at path parameters ``s`` [rad]."""
        s = np.asarray(s, dtype=float)
        sin, cos = np.sin(s), np.cos(s)
        denominator = 1.0 + sin * sin
        return np.stack((self.a * cos / denominator, self.a * sin * cos / denominator), axis=-1)

    def derivatives(self, s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """First and second derivatives ``(..., 2)`` of the position by ``s`` [m/rad, m/rad^2]."""
        s = np.asarray(s, dtype=float)
        sin, cos = np.sin(s), np.cos(s)
        sin2 = sin * sin
        denominator = 1.0 + sin2
        d2 = denominator * denominator
        d3 = d2 * denominator
        first = np.stack(
            (-self.a * sin * (3.0 - sin2) / d2, self.a * (1.0 - 3.0 * sin2) / d2), axis=-1
        )
        second = np.stack(
            (
                -self.a * cos * (3.0 * cos * cos * denominator - 4.0 * sin2 * (3.0 - sin2)) / d3,
                -self.a * sin * cos * (10.0 - 6.0 * sin2) / d3,
            ),
            axis=-1,
        )
        return first, second

    # -- time-indexed reference -------------------------------------------------------
    def states(self, times: ArrayLike) -> FloatArray:
        """Reference states ``(n, 3)`` ``[px, py, theta]`` at ``times`` (n,) [s]."""
        s = self.parameter(np.atleast_1d(np.asarray(times, dtype=float)))
        position = self.point(s)
        first, _ = self.derivatives(s)
        heading = np.arctan2(first[:, 1], first[:, 0])
        heading = _HEADING_CENTRE + np.mod(heading - _HEADING_CENTRE + np.pi, 2 * np.pi) - np.pi
        return np.column_stack((position, heading))

    def state(self, time: float) -> FloatArray:
        """Reference state ``(3,)`` ``[px, py, theta]`` at ``time`` [s]."""
        row: FloatArray = self.states(np.array([time]))[0]
        return row

    def inputs(self, times: ArrayLike) -> FloatArray:
        """Feed-forward inputs ``(n, 2)`` ``[v, omega]`` ([m/s], [rad/s]) at ``times`` [s].

        ``v`` is the speed along the path and ``omega = curvature * v``, the
        inputs under which the unicycle follows the reference exactly.
        """
        s = self.parameter(np.atleast_1d(np.asarray(times, dtype=float)))
        first, second = self.derivatives(s)
        speed_per_parameter_sq = first[:, 0] ** 2 + first[:, 1] ** 2
        speed = np.sqrt(speed_per_parameter_sq) * self.parameter_rate
        turn_per_parameter = (
            first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
        ) / speed_per_parameter_sq
        return np.column_stack((speed, turn_per_parameter * self.parameter_rate))

    def peak_speed(self, samples: int = 4001) -> float:
        """Largest reference speed over one lap [m/s] (sampled densely)."""
        times = np.linspace(0.0, self.period, samples)
        return float(np.max(self.inputs(times)[:, 0]))

    def peak_turn_rate(self, samples: int = 4001) -> float:
        """Largest ``|omega|`` of the reference over one lap [rad/s]."""
        times = np.linspace(0.0, self.period, samples)
        return float(np.max(np.abs(self.inputs(times)[:, 1])))

    def length(self, samples: int = 20001) -> float:
        """Length of one lap [m] (trapezoidal rule on the speed)."""
        times = np.linspace(0.0, self.period, samples)
        return float(np.trapezoid(self.inputs(times)[:, 0], times))
