"""The world of the reference experiment: reference path, circular obstacles, robot disc.

Definitions (``../shared/DESIGN.md``, shared definitions):

- violation: the robot's disc (radius ``robot_radius``) overlaps an obstacle's
  disc, i.e. ``distance(centre, obstacle) < obstacle.radius + robot_radius``;
- collision: the robot's centre is inside an obstacle's disc,
  ``distance < obstacle.radius``.

Both are strict inequalities: touching is neither.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.schema import Section, required, setting, subsection
from wifi_nmpc_common.world.clearance import disc_clearance
from wifi_nmpc_common.world.moving import MovingObstacle, parse_moving_obstacles
from wifi_nmpc_common.world.reference import Lemniscate, ReferenceConfig

FloatArray = NDArray[np.float64]

# The paper's three obstacles (r = 0.15 m) on the a = 1.5 m lemniscate: one at the
# crossing (origin), one on each lobe at path parameter s = pi/4 and s = 3 pi/4.
DEFAULT_OBSTACLES: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.15),
    (math.sqrt(0.5), 0.5, 0.15),
    (-math.sqrt(0.5), -0.5, 0.15),
)


@dataclass(frozen=True)
class Obstacle(Section):
    """A circular obstacle: centre ``(x, y)`` [m] and ``radius`` [m]."""

    FIELD = "world.obstacles[0]"

    x: float = required("centre, x", "m")
    y: float = required("centre, y", "m")
    radius: float = required("radius of the disc", "m", low=0.0, low_open=True)

    def as_tuple(self) -> tuple[float, float, float]:
        """``(x, y, radius)``, the form the controllers take."""
        return (self.x, self.y, self.radius)

    def distance(self, px: float, py: float) -> float:
        """Distance from ``(px, py)`` to the obstacle's centre [m]."""
        return math.hypot(px - self.x, py - self.y)


def _obstacles(field: str, value: object) -> tuple[Obstacle, ...]:
    """A list of ``{x, y, radius}`` mappings (null: none)."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ConfigError(field, f"must be a list, got {value!r}")
    return tuple(Obstacle.from_dict(item, f"{field}[{i}]") for i, item in enumerate(value))


def _moving(field: str, value: object) -> tuple[MovingObstacle, ...]:
    """``world.moving_obstacles`` (:mod:`wifi_nmpc_common.world.moving`; null: none)."""
    return parse_moving_obstacles(value, field)


@dataclass(frozen=True)
class WorldConfig(Section):
    """Section ``world`` of a scenario (the paper gives no robot radius; 0.1 m by default)."""

    FIELD = "world"

    robot_radius: float = setting(0.1, "radius of the robot's disc", "m", low=0.0)
    reference: ReferenceConfig = subsection(ReferenceConfig, "the reference path and timing")
    obstacles: tuple[Obstacle, ...] = setting(
        tuple(Obstacle(*spec) for spec in DEFAULT_OBSTACLES),
        "circular obstacles {x, y, radius}",
        parse=_obstacles,
    )
    moving_obstacles: tuple[MovingObstacle, ...] = setting(
        (),
        "discs moving at constant velocity {radius, start, velocity} or along waypoints "
        "{radius, waypoints, speed, loop}",
        "m, m/s",
        parse=_moving,
    )
    perception_link: bool = setting(
        False, "the moving discs' state reaches the controller over the link (flow obstacles)"
    )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping that :meth:`from_dict` reads back (moving keys only when set)."""
        data = super().to_dict()
        if self.moving_obstacles:
            data["moving_obstacles"] = [o.to_dict() for o in self.moving_obstacles]
        else:
            data.pop("moving_obstacles")
        if not self.perception_link:
            data.pop("perception_link")
        return data


class World:
    """Reference, obstacles and robot disc, with the violation and collision checks."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = config if config is not None else WorldConfig()
        self.obstacles: tuple[Obstacle, ...] = self.config.obstacles
        self.moving_obstacles: tuple[MovingObstacle, ...] = self.config.moving_obstacles
        self.robot_radius: float = self.config.robot_radius
        self.reference = Lemniscate(self.config.reference)
        self._centres = np.array([[o.x, o.y] for o in self.obstacles], dtype=float).reshape(-1, 2)
        self._radii = np.array([o.radius for o in self.obstacles], dtype=float)

    def obstacle_tuples(self) -> list[tuple[float, float, float]]:
        """Obstacles as ``(x, y, radius)`` tuples, the controllers' form."""
        return [obstacle.as_tuple() for obstacle in self.obstacles]

    def clearance(self, state: FloatArray | Sequence[float]) -> float:
        """Smallest gap between the robot's disc and any obstacle's disc [m] (inf if none).

        Negative when they overlap (a violation).
        """
        if not self.obstacles:
            return math.inf
        px, py = float(state[0]), float(state[1])
        return min(o.distance(px, py) - o.radius - self.robot_radius for o in self.obstacles)

    def clearance_at(self, state: FloatArray | Sequence[float], time: float) -> float:
        """:meth:`clearance` [m] counting the moving obstacles where they are at ``time`` [s]."""
        static = np.column_stack([self._centres, self._radii])
        point = np.asarray(state, dtype=float)[None, :2]
        moving, radius = self.moving_obstacles, self.robot_radius
        return float(disc_clearance(point, np.array([time]), static, moving, radius)[0])

    def violates(self, state: FloatArray | Sequence[float]) -> bool:
        """True if the robot's disc overlaps an obstacle's disc (strictly)."""
        px, py = float(state[0]), float(state[1])
        return any(o.distance(px, py) < o.radius + self.robot_radius for o in self.obstacles)

    def collides(self, state: FloatArray | Sequence[float]) -> bool:
        """True if the robot's centre is strictly inside an obstacle's disc."""
        px, py = float(state[0]), float(state[1])
        return any(o.distance(px, py) < o.radius for o in self.obstacles)

    def violation_mask(self, positions: FloatArray) -> NDArray[np.bool_]:
        """Per-row violation flags for ``(n, >=2)`` positions or states."""
        return violation_mask(positions, self._centres, self._radii, self.robot_radius)

    def collision_mask(self, positions: FloatArray) -> NDArray[np.bool_]:
        """Per-row collision flags for ``(n, >=2)`` positions or states."""
        return violation_mask(positions, self._centres, self._radii, 0.0)


def violation_mask(
    positions: FloatArray, centres: FloatArray, radii: FloatArray, robot_radius: float
) -> NDArray[np.bool_]:
    """Rows of ``positions`` (n, >=2) whose disc of ``robot_radius`` overlaps an obstacle.

    Args:
        positions: (n, 2) or (n, 3) positions/states [m].
        centres: (m, 2) obstacle centres [m].
        radii: (m,) obstacle radii [m].
        robot_radius: radius of the robot's disc [m]; 0 gives the collision test.
    """
    positions = np.asarray(positions, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if centres.shape[0] == 0:
        return np.zeros(positions.shape[0], dtype=bool)
    offsets = positions[:, None, :2] - centres[None, :, :]
    distances = np.sqrt(np.sum(offsets * offsets, axis=-1))
    limits = np.asarray(radii, dtype=float)[None, :] + robot_radius
    result: NDArray[np.bool_] = np.any(distances < limits, axis=1)
    return result
