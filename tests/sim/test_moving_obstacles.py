"""Moving obstacles: kinematics, validation, observation and prediction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.world.moving import (
    MovingObstacle,
    ObstacleObservation,
    observe,
    predict_centres,
    true_centres,
)
from wifi_nmpc_common.world.world import WorldConfig


def test_constant_velocity_moves_linearly() -> None:
    disc = MovingObstacle.from_dict({"radius": 0.1, "start": [1.0, -2.0], "velocity": [0.5, 0.25]})
    centres = disc.centre([0.0, 2.0, 4.0])
    np.testing.assert_allclose(centres, [[1.0, -2.0], [2.0, -1.5], [3.0, -1.0]])
    np.testing.assert_allclose(disc.velocity_at([3.0]), [[0.5, 0.25]])


def test_waypoints_stop_at_the_end_and_loop_closes() -> None:
    square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
    stop = MovingObstacle.from_dict({"radius": 0.1, "waypoints": square, "speed": 0.5})
    # 1 m to the corner at t = 2 s, then up: at t = 3 s half-way up; ends at t = 4 s
    np.testing.assert_allclose(stop.centre([1.0, 3.0, 10.0]), [[0.5, 0.0], [1.0, 0.5], [1.0, 1.0]])
    np.testing.assert_allclose(stop.velocity_at([1.0, 3.0, 10.0]), [[0.5, 0], [0, 0.5], [0, 0]])
    loop = MovingObstacle.from_dict(
        {"radius": 0.1, "waypoints": square, "speed": 1.0, "loop": True}
    )
    closing = math.sqrt(2.0)  # the leg back from (1, 1) to (0, 0)
    period = 2.0 + closing
    np.testing.assert_allclose(loop.centre([period + 0.5]), [[0.5, 0.0]], atol=1e-12)
    half_back = 2.0 + 0.5 * closing
    np.testing.assert_allclose(loop.centre([half_back]), [[0.5, 0.5]], atol=1e-12)
    np.testing.assert_allclose(
        loop.velocity_at([half_back]), [[-math.sqrt(0.5), -math.sqrt(0.5)]], atol=1e-12
    )


def test_round_trip_and_static_world_unchanged() -> None:
    spec = {"radius": 0.2, "waypoints": [[0, 0], [1, 1]], "speed": 0.3, "loop": True}
    disc = MovingObstacle.from_dict(spec)
    assert MovingObstacle.from_dict(disc.to_dict()) == disc
    world = WorldConfig.from_dict({"moving_obstacles": [spec], "perception_link": True})
    assert WorldConfig.from_dict(world.to_dict()) == world
    # a world without moving discs writes no new keys (static files unchanged)
    assert set(WorldConfig().to_dict()) == {"robot_radius", "reference", "obstacles"}


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"start": [0, 0], "velocity": [1, 0]}, "radius"),
        ({"radius": 0.1, "start": [0, 0]}, "velocity"),
        ({"radius": 0.1, "waypoints": [[0, 0]], "speed": 1.0}, "waypoints"),
        ({"radius": 0.1, "waypoints": [[0, 0], [1, 0]]}, "speed"),
        (
            {"radius": 0.1, "waypoints": [[0, 0], [1, 0]], "speed": 1, "velocity": [1, 0]},
            "velocity",
        ),
        ({"radius": -1.0, "start": [0, 0], "velocity": [1, 0]}, "radius"),
        ({"radius": 0.1, "start": [0, 0], "velocity": [1, 0], "colour": "red"}, "colour"),
    ],
)
def test_bad_specs_name_the_field(spec: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        WorldConfig.from_dict({"moving_obstacles": [spec]})


def test_observation_prediction_is_constant_velocity_from_the_stamp() -> None:
    discs = (
        MovingObstacle(0.1, (0.0, 0.0), velocity=(1.0, 0.0)),
        MovingObstacle(0.2, (0.0, 0.0), waypoints=((0.0, 0.0), (0.0, 1.0)), speed=0.5),
    )
    seen = observe(discs, 1.0)
    assert seen.stamp == 1.0
    back = ObstacleObservation.from_rows(seen.stamp, seen.to_rows())
    np.testing.assert_array_equal(back.centres, seen.centres)
    predicted = predict_centres(seen, np.array([1.0, 2.0, 3.0]))
    assert predicted.shape == (3, 2, 2)
    np.testing.assert_allclose(
        predicted[:, 0], true_centres(discs[:1], np.array([1.0, 2.0, 3.0]))[:, 0]
    )
    # the waypoint disc stops at (0, 1) at t = 2 s; the prediction runs on (a tracker's error)
    np.testing.assert_allclose(predicted[2, 1], [0.0, 1.5])
    np.testing.assert_allclose(true_centres(discs, np.array([3.0]))[0, 1], [0.0, 1.0])
