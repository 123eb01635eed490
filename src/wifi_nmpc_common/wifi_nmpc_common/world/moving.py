"""Moving obstacles: discs at constant velocity or along waypoints, and their prediction.

A moving obstacle is a disc of ``radius`` [m] whose centre is a function of
time ``c(t)`` [m], ``t`` [s] on the rollout's clock (0 at the first tick):

- constant velocity: ``c(t) = start + velocity * t``;
- waypoints: the polyline ``waypoints[0] -> waypoints[1] -> ...`` at ``speed``
  [m/s], from ``waypoints[0]`` at ``t = 0``; ``loop: true`` closes it (back to
  the first point) and repeats, ``loop: false`` stops at the last point.

What the controller knows of them is a perception message
(:class:`ObstacleObservation`): positions and velocities stamped at a time.
The controller predicts each disc forward at constant velocity from the
observation (:func:`predict_centres`); for a waypoint obstacle that is wrong
after the next corner, as it would be for a real tracker.

Violation and collision keep the static definitions of
:mod:`wifi_nmpc_common.world.world`, evaluated with the disc where it is at
the instant.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.validation import (
    reject_unknown_keys,
    require_bool,
    require_mapping,
    require_positive,
    require_vector,
)

FloatArray = NDArray[np.float64]

MOVING_KEYS = ("radius", "start", "velocity", "waypoints", "speed", "loop")


@dataclass(frozen=True)
class MovingObstacle:
    """A disc moving at constant velocity (``velocity``) or along ``waypoints`` at ``speed``.

    Attributes:
        radius: disc radius [m].
        start: centre at t = 0 [m] (the first waypoint for a waypoint obstacle).
        velocity: constant velocity [m/s] (None for a waypoint obstacle).
        waypoints: polyline corners [m] (empty for constant velocity).
        speed: speed along the polyline [m/s].
        loop: the polyline is closed and repeated; else the disc stops at its end.
    """

    radius: float
    start: tuple[float, float]
    velocity: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float = 0.0
    loop: bool = False

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], field: str = "world.moving_obstacles[0]"
    ) -> MovingObstacle:
        """Validate ``{radius, start, velocity}`` or ``{radius, waypoints, speed, loop}``."""
        require_mapping(field, data)
        reject_unknown_keys(field, data, MOVING_KEYS)
        if "radius" not in data:
            raise ConfigError(f"{field}.radius", "is required")
        radius = require_positive(f"{field}.radius", data["radius"])
        if "waypoints" in data:
            for key in ("start", "velocity"):
                if key in data:
                    raise ConfigError(f"{field}.{key}", "not allowed with waypoints")
            raw = data["waypoints"]
            if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence) or len(raw) < 2:
                raise ConfigError(f"{field}.waypoints", "must be a list of >= 2 [x, y] points")
            points = tuple(_pair(f"{field}.waypoints[{i}]", item) for i, item in enumerate(raw))
            if "speed" not in data:
                raise ConfigError(f"{field}.speed", "is required with waypoints")
            return cls(
                radius=radius,
                start=points[0],
                waypoints=points,
                speed=require_positive(f"{field}.speed", data["speed"]),
                loop=require_bool(f"{field}.loop", data.get("loop", False)),
            )
        for key in ("start", "velocity"):
            if key not in data:
                raise ConfigError(f"{field}.{key}", "is required (or give waypoints and speed)")
        for key in ("speed", "loop"):
            if key in data:
                raise ConfigError(f"{field}.{key}", "only with waypoints")
        return cls(
            radius=radius,
            start=_pair(f"{field}.start", data["start"]),
            velocity=_pair(f"{field}.velocity", data["velocity"]),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping that :meth:`from_dict` reads back."""
        if self.velocity is not None:
            return {
                "radius": self.radius,
                "start": list(self.start),
                "velocity": list(self.velocity),
            }
        return {
            "radius": self.radius,
            "waypoints": [list(point) for point in self.waypoints],
            "speed": self.speed,
            "loop": self.loop,
        }

    @functools.cached_property
    def _track(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`_polyline`, computed once per disc (the fields are frozen)."""
        return self._polyline()

    def _polyline(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(corners (closed when looping), legs, leg lengths, arc length at each corner) [m]."""
        points = np.asarray(self.waypoints, dtype=float)
        if self.loop:
            points = np.vstack([points, points[:1]])
        legs = np.diff(points, axis=0)
        lengths = np.hypot(legs[:, 0], legs[:, 1])
        arc = np.concatenate([[0.0], np.cumsum(lengths)])
        return points, legs, lengths, arc

    def centre(self, times: FloatArray | Sequence[float]) -> FloatArray:
        """Centres at ``times`` [s] as an (n, 2) array [m]."""
        t = np.asarray(times, dtype=float).reshape(-1)
        if self.velocity is not None:
            moved: FloatArray = np.asarray(self.start, dtype=float)[None, :] + t[
                :, None
            ] * np.asarray(self.velocity, dtype=float)
            return moved
        points, _legs, _lengths, arc = self._track
        total = float(arc[-1])
        s = np.maximum(t, 0.0) * self.speed
        s = np.mod(s, total) if self.loop and total > 0.0 else np.minimum(s, total)
        x = np.interp(s, arc, points[:, 0])
        y = np.interp(s, arc, points[:, 1])
        return np.stack([x, y], axis=1)

    def centre_at(self, time: float) -> tuple[float, float]:
        """:meth:`centre` at one instant ``time`` [s] on floats (the same operations) [m]."""
        if self.velocity is not None:
            return (
                self.start[0] + time * self.velocity[0],
                self.start[1] + time * self.velocity[1],
            )
        points, _legs, _lengths, arc = self._track
        total = float(arc[-1])
        s = max(time, 0.0) * self.speed
        s = float(np.mod(s, total)) if self.loop and total > 0.0 else min(s, total)
        return float(np.interp(s, arc, points[:, 0])), float(np.interp(s, arc, points[:, 1]))

    def velocity_at(self, times: FloatArray | Sequence[float]) -> FloatArray:
        """Velocities at ``times`` [s] as an (n, 2) array [m/s] (0 once a polyline ends)."""
        t = np.asarray(times, dtype=float).reshape(-1)
        if self.velocity is not None:
            return np.tile(np.asarray(self.velocity, dtype=float), (t.size, 1))
        _points, legs, lengths, arc = self._track
        total = float(arc[-1])
        s = np.maximum(t, 0.0) * self.speed
        moving = np.ones(t.size, dtype=bool)
        if self.loop and total > 0.0:
            s = np.mod(s, total)
        else:
            moving = s < total
            s = np.minimum(s, total)
        leg = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, legs.shape[0] - 1)
        safe = np.where(lengths > 0.0, lengths, 1.0)
        direction = legs / safe[:, None]
        result: FloatArray = direction[leg] * self.speed * moving[:, None]
        return result


def _pair(field: str, value: object) -> tuple[float, float]:
    x, y = require_vector(field, value, 2)
    return (x, y)


@dataclass(frozen=True)
class ObstacleObservation:
    """A perception message: every moving disc's centre and velocity at ``stamp``.

    Attributes:
        stamp: when the positions were true [s].
        centres: (m, 2) centres [m]; velocities: (m, 2) [m/s]; radii: (m,) [m].
    """

    stamp: float
    centres: FloatArray
    velocities: FloatArray
    radii: FloatArray

    def to_rows(self) -> list[float]:
        """Flat ``[x, y, vx, vy, radius] * m`` (the wire layout of the obstacle message)."""
        rows = np.column_stack([self.centres, self.velocities, self.radii])
        return [float(value) for value in rows.ravel()]

    @classmethod
    def from_rows(cls, stamp: float, rows: Sequence[float]) -> ObstacleObservation:
        """Inverse of :meth:`to_rows`."""
        data = np.asarray(rows, dtype=float).reshape(-1, 5)
        return cls(float(stamp), data[:, :2].copy(), data[:, 2:4].copy(), data[:, 4].copy())


def observe(obstacles: Sequence[MovingObstacle], time: float) -> ObstacleObservation:
    """The true state of ``obstacles`` at ``time`` [s], as a perception message."""
    t = np.array([float(time)])
    count = len(obstacles)
    centres = np.zeros((count, 2))
    velocities = np.zeros((count, 2))
    for i, obstacle in enumerate(obstacles):
        centres[i] = obstacle.centre(t)[0]
        velocities[i] = obstacle.velocity_at(t)[0]
    radii = np.array([obstacle.radius for obstacle in obstacles], dtype=float)
    return ObstacleObservation(float(time), centres, velocities, radii)


def predict_centres(observation: ObstacleObservation, times: FloatArray) -> FloatArray:
    """Constant-velocity prediction of the discs at ``times`` [s]: (n, m, 2) [m]."""
    dt = np.asarray(times, dtype=float).reshape(-1) - observation.stamp
    result: FloatArray = (
        observation.centres[None, :, :] + dt[:, None, None] * observation.velocities[None, :, :]
    )
    return result


def horizon_centres(
    centres: FloatArray, velocities: FloatArray, lead: float | FloatArray, offsets: FloatArray
) -> FloatArray:
    """The controller's prediction of the discs over its horizon: (N, M, 2) [m].

    Constant velocity from an observation of ``centres`` (M, 2) [m] and ``velocities``
    (M, 2) [m/s] taken ``lead`` [s] before the tick, at ``offsets`` (N,) [s] after the
    tick (``h * (1 .. N)``): the one prediction of the batch loop and the controller node.
    Many ticks at once: ``centres`` and ``velocities`` (K, M, 2), ``lead`` (K, 1) give
    (K, N, M, 2), each tick's the same floats as alone.
    """
    ahead = lead + np.asarray(offsets, dtype=float)
    result: FloatArray = (
        centres[..., None, :, :] + ahead[..., :, None, None] * velocities[..., None, :, :]
    )
    return result


def true_centres(obstacles: Sequence[MovingObstacle], times: FloatArray) -> FloatArray:
    """Exact centres of ``obstacles`` at ``times`` [s]: (n, m, 2) [m]."""
    t = np.asarray(times, dtype=float).reshape(-1)
    if not obstacles:
        return np.zeros((t.size, 0, 2))
    return np.stack([obstacle.centre(t) for obstacle in obstacles], axis=1)


def parse_moving_obstacles(raw: object, field: str) -> tuple[MovingObstacle, ...]:
    """Validate the list ``world.moving_obstacles`` (None or missing: none)."""
    if raw is None:
        return ()
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence):
        raise ConfigError(field, f"must be a list, got {raw!r}")
    return tuple(MovingObstacle.from_dict(item, f"{field}[{i}]") for i, item in enumerate(raw))


def speed_of(obstacle: MovingObstacle) -> float:
    """The disc's speed [m/s] (largest along its path)."""
    if obstacle.velocity is not None:
        return math.hypot(*obstacle.velocity)
    return obstacle.speed
