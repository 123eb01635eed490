"""Continuous-time safety against closed forms: a straight pass by a disc, an arc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_nmpc_common.world.clearance import _gaps, _PathGap, arc_points, continuous_safety
from wifi_nmpc_common.world.dynamics import integrate_arc
from wifi_nmpc_common.world.moving import MovingObstacle

ROBOT = 0.1
DISC = 0.15


def test_straight_pass_by_a_disc() -> None:
    # along y = offset from x = -1 at v = 0.5 m/s for 4 s past a disc at the origin
    v, offset = 0.5, 0.2
    safety = continuous_safety([[0.0, -1.0, offset, 0.0, v, 0.0, 4.0]], [[0, 0, DISC]], [], ROBOT)
    reach = DISC + ROBOT
    assert safety.min_clearance == pytest.approx(offset - reach, abs=1e-9)
    assert safety.max_penetration == pytest.approx(reach - offset, abs=1e-9)
    half_chord = math.sqrt(reach**2 - offset**2)
    assert safety.time_in_violation == pytest.approx(2 * half_chord / v, rel=1e-4)
    # integral of (reach - sqrt(offset^2 + x^2)) dx over the chord, / v
    chord = half_chord
    area = 2 * reach * chord - (
        chord * math.sqrt(offset**2 + chord**2) + offset**2 * math.asinh(chord / offset)
    )
    assert safety.penetration_integral == pytest.approx(area / v, rel=1e-4)
    assert safety.violation_episodes == 1
    assert safety.collisions == 0


def test_a_graze_between_samples_is_seen() -> None:
    # samples at t = 0 and t = 1 s are 0.5 m either side of the disc; the pass grazes it
    safety = continuous_safety([[0.0, -0.5, 0.249, 0.0, 1.0, 0.0, 1.0]], [[0, 0, DISC]], [], ROBOT)
    assert safety.min_clearance == pytest.approx(-0.001, abs=1e-9)
    end_gap = math.hypot(0.5, 0.249) - DISC - ROBOT
    assert end_gap > 0.0


@pytest.mark.parametrize("centre_distance", [0.0, 0.3, 2.0])
def test_arc_against_a_disc(centre_distance: float) -> None:
    # a quarter circle of radius R = v / omega about (0, R), starting at the origin heading +x
    v, omega = 0.5, 1.0
    radius = v / omega
    duration = 0.5 * math.pi / omega
    # disc on the line from the arc's centre through the arc's mid-point (angle -pi/4)
    direction = np.array([math.cos(-math.pi / 4), math.sin(-math.pi / 4)])
    centre = np.array([0.0, radius]) + centre_distance * direction
    safety = continuous_safety(
        [[0.0, 0.0, 0.0, 0.0, v, omega, duration]], [[*centre, DISC]], [], ROBOT
    )
    expected = abs(centre_distance - radius) - DISC - ROBOT
    assert safety.min_clearance == pytest.approx(expected, abs=1e-9)
    end = integrate_arc([0.0, 0.0, 0.0], v, omega, duration)
    assert end[:2] == pytest.approx([radius, radius], abs=1e-12)


def test_arc_whose_nearest_point_is_an_end() -> None:
    # disc beyond the start of the arc: the nearest point of the arc is its start
    v, omega, duration = 0.5, 1.0, 0.5 * math.pi
    safety = continuous_safety(
        [[0.0, 0.0, 0.0, 0.0, v, omega, duration]], [[-1.0, 0, DISC]], [], ROBOT
    )
    assert safety.min_clearance == pytest.approx(1.0 - DISC - ROBOT, abs=1e-9)


def test_moving_disc_crossing_a_standing_robot() -> None:
    # robot at rest at the origin; a disc passes at 1 m/s along y = 0.1
    disc = MovingObstacle(DISC, (-2.0, 0.1), velocity=(1.0, 0.0))
    safety = continuous_safety([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]], [], [disc], ROBOT)
    reach = DISC + ROBOT
    assert safety.min_clearance == pytest.approx(0.1 - reach, abs=1e-9)
    assert safety.time_in_violation == pytest.approx(2 * math.sqrt(reach**2 - 0.01), rel=1e-4)
    assert safety.collisions == 1  # the centre passes within 0.1 m < 0.15 m
    assert safety.collision_time == pytest.approx(2 * math.sqrt(DISC**2 - 0.01), rel=1e-4)


def test_no_discs_and_no_segments() -> None:
    assert continuous_safety([[0, 0, 0, 0, 1, 0, 1]], [], [], ROBOT).min_clearance == math.inf
    assert continuous_safety(np.zeros((0, 7)), [[0, 0, 1]], [], ROBOT).duration == 0.0


def test_pruned_grid_matches_a_brute_force_grid() -> None:
    # a random chain of arcs through a field of static and moving discs
    rng = np.random.default_rng(7)
    state = np.array([-1.0, 0.0, 0.0])
    segments, t = [], 0.0
    for _ in range(120):
        v, omega, duration = rng.uniform(0.2, 0.8), rng.uniform(-2, 2), rng.uniform(0.01, 0.1)
        segments.append([t, *state, v, omega, duration])
        state = integrate_arc(state, v, omega, duration)
        t += duration
    static = [[-0.5, 0.1, 0.15], [0.2, -0.3, 0.2]]
    moving = [MovingObstacle(0.12, (-1.0, -1.0), velocity=(0.3, 0.3))]
    pruned = continuous_safety(segments, static, moving, ROBOT)
    # brute force: every segment on a 0.05 ms grid
    seg = np.array(segments)
    times, points = [], []
    for row in seg:
        tau = np.linspace(0.0, row[6], int(np.ceil(row[6] / 5e-5)) + 1)
        index = np.zeros(tau.size, dtype=np.int64)
        points.append(arc_points(row[None, :], index, tau))
        times.append(row[0] + tau)
    p, times_all = np.vstack(points), np.concatenate(times)
    centres = moving[0].centre(times_all)
    gaps = (
        np.minimum(
            np.min([np.hypot(*(p - [x, y]).T) - r for x, y, r in static], axis=0),
            np.hypot(*(p - centres).T) - 0.12,
        )
        - ROBOT
    )
    assert pruned.min_clearance == pytest.approx(float(np.min(gaps)), abs=1e-6)
    assert pruned.min_clearance < 0.0  # the test path does cross a disc
    dt = np.diff(times_all)
    brute_time = float(np.sum(dt[(gaps[:-1] < 0) & (gaps[1:] < 0) & (dt > 0)]))
    assert pruned.time_in_violation == pytest.approx(brute_time, rel=2e-3, abs=1e-4)


def test_the_refinement_gap_is_the_grid_gap_bit_for_bit() -> None:
    """The golden-section search's one-instant gap (floats) against the grid's arrays."""
    rng = np.random.default_rng(11)
    static = np.array([[0.3, 0.2, 0.15], [-0.5, 0.1, 0.2], [0.0, -0.4, 0.1]])
    moving = (
        MovingObstacle.from_dict({"radius": 0.12, "start": [0.6, -1.3], "velocity": [0.0, 0.18]}),
        MovingObstacle.from_dict(
            {"radius": 0.1, "waypoints": [[-1.3, 0.45], [1.3, -0.45]], "speed": 0.22, "loop": True}
        ),
    )
    rows = np.column_stack(
        [
            rng.uniform(0.0, 20.0, 40),
            rng.uniform(-1.0, 1.0, (40, 3)),
            rng.uniform(-0.8, 0.8, 40),
            np.concatenate([rng.uniform(-2.0, 2.0, 30), np.full(5, 1e-8), np.zeros(5)]),
            rng.uniform(0.0, 0.1, 40),
        ]
    )
    for obstacles in ((static, moving), (static, ()), (np.zeros((0, 3)), moving)):
        for index in range(rows.shape[0]):
            gap = _PathGap(rows[index], obstacles[0], obstacles[1], 0.1)
            for tau in rng.uniform(0.0, rows[index, 6], 5).tolist():
                chosen = np.array([index])
                point = arc_points(rows, chosen, np.array([tau]))
                grid = _gaps(point, rows[chosen, 0] + tau, obstacles[0], obstacles[1], 0.1)
                assert gap(tau) == float(np.min(grid))


def test_a_disc_centre_at_one_instant_is_the_array_one_bit_for_bit() -> None:
    discs = (
        MovingObstacle.from_dict({"radius": 0.1, "start": [0.6, -1.3], "velocity": [0.03, 0.18]}),
        MovingObstacle.from_dict(
            {"radius": 0.1, "waypoints": [[-1.3, 0.45], [1.3, -0.45], [0, 1]], "speed": 0.22}
        ),
        MovingObstacle.from_dict(
            {"radius": 0.1, "waypoints": [[-1.3, 0.45], [1.3, -0.45]], "speed": 0.3, "loop": True}
        ),
    )
    times = np.concatenate([[0.0, 1e-12], np.random.default_rng(3).uniform(0.0, 60.0, 300)])
    for disc in discs:
        expected = disc.centre(times)
        found = np.array([disc.centre_at(t) for t in times.tolist()])
        assert np.array_equal(found, expected)
