"""The recorded ground truth as the plant's exact path: segments and continuous-time safety."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_sim.plan_buffer import StampedPlan
from unicycle_sim.plant import PlantConfig, UnicyclePlant
from wifi_nmpc_bringup.bags.truth import truth_safety, truth_segments
from wifi_nmpc_common.rng import child_rng
from wifi_nmpc_common.wire import NS, seconds_to_ns
from wifi_nmpc_common.world.clearance import continuous_safety
from wifi_nmpc_common.world.world import World, WorldConfig

T0 = 7 * NS  # the run's time origin on the node clock [ns], away from 0
ODOM = 0.05  # [s] odometry period


def _plant(record: bool, plans: bool = False) -> UnicyclePlant:
    config = PlantConfig.from_dict(
        {"process_noise_density": [0.02, 0.02, 0.05], "command_timeout": 0.3}, "plant"
    )
    plant = UnicyclePlant(config, np.array([-1.0, 0.1, 0.2]), child_rng(3, "t"), 0.0, record)
    arrivals = [0.013, 0.161, 0.2, 0.347, 0.52, 1.31]  # inside odometry periods, and on one
    for seq, arrival in enumerate(arrivals):
        v, omega = 0.3 + 0.1 * seq, 0.8 * (-1) ** seq
        if plans:
            slots = [(v, omega), (v + 0.05, -omega), (v - 0.1, 0.2)]
            plan = StampedPlan.of(seq, arrival - 0.01, 0.1, np.array(slots), arrival - 0.01)
            plant.submit_plan(plan, arrival)
        else:
            plant.submit(seq, arrival - 0.01, arrival, v, omega)
    return plant


def _recorded(plant: UnicyclePlant, end: float) -> tuple[list[int], list, list]:
    """What the plant node publishes on plant/ground_truth, odometry instant by instant
    (the handshake's t0 three times first)."""
    times, states, inputs = [T0] * 3, [tuple(plant.state)] * 3, [tuple(plant.applied_input)] * 3
    for k in range(1, round(end / ODOM) + 1):
        plant.advance_to(k * ODOM)
        pieces = [(T0 + seconds_to_ns(t), x, u) for t, x, u in plant.take_truth()]
        for stamp, x, u in [
            *pieces,
            (T0 + seconds_to_ns(k * ODOM), plant.state, plant.applied_input),
        ]:
            times.append(stamp)
            states.append(tuple(float(v) for v in x))
            inputs.append(tuple(float(v) for v in u))
    return times, states, inputs


@pytest.mark.parametrize("plans", [False, True], ids=["commands", "plans"])
def test_the_ground_truth_gives_the_plants_own_segments(plans: bool) -> None:
    """Inputs change between odometry instants (arrivals, plan slots, a timeout) and the
    process noise jumps the state at each: the recorded truth still gives the exact path."""
    end = 2.0
    reference = _plant(record=True, plans=plans)  # the batch loop's plant: same advances
    for k in range(1, round(end / ODOM) + 1):
        reference.advance_to(k * ODOM)
    published = _plant(record=True, plans=plans)
    times, states, inputs = _recorded(published, end)
    assert len(set(times)) > round(end / ODOM) + 5  # entries between the odometry instants
    ours = truth_segments(times, states, inputs, T0, end)
    exact = np.array(reference.segments)
    assert ours.shape == exact.shape
    # the stamps are integer ns: times within 0.5 ns, the states and inputs exact
    assert np.max(np.abs(ours[:, [0, 6]] - exact[:, [0, 6]])) < 1e-9
    assert np.array_equal(ours[:, 1:6], exact[:, 1:6])
    world = World(
        WorldConfig.from_dict(
            {
                "obstacles": [{"x": -0.6, "y": 0.3, "radius": 0.15}],
                "moving_obstacles": [{"radius": 0.1, "start": [-0.4, -1.0], "velocity": [0, 0.6]}],
            }
        )
    )
    bag = truth_safety(times, states, inputs, world, T0, end)
    batch = continuous_safety(
        exact, np.array(world.obstacle_tuples()), world.moving_obstacles, world.robot_radius
    )
    assert bag.min_clearance == pytest.approx(batch.min_clearance, abs=1e-9)
    assert bag.time_in_violation == pytest.approx(batch.time_in_violation, abs=1e-6)
    assert bag.violation_episodes == batch.violation_episodes
    assert bag.duration == pytest.approx(end, abs=1e-12)


def test_take_truth_hands_over_each_piece_once() -> None:
    plant = _plant(record=True)
    plant.advance_to(0.1)
    assert [t for t, _, _ in plant.take_truth()] == [0.0, 0.013]  # start, the first arrival
    assert plant.segments == []
    plant.advance_to(0.15)  # no change in (0.1, 0.15]: its piece starts at the last truth
    assert plant.take_truth() == []
    plant.advance_to(0.25)  # 0.161 and 0.2 arrive
    entries = plant.take_truth()
    assert [t for t, _, _ in entries] == [0.161, 0.2]
    assert [float(u[0]) for _, _, u in entries] == pytest.approx([0.4, 0.5])


def test_a_disc_crossing_a_robot_that_stopped_by_hand() -> None:
    """The robot drives 1 s at 0.5 m/s along y = 0 and stops (the stop recorded twice at
    t = 1 s: first the odometry with the old input, then the command of that instant); a
    disc of radius R = 0.1 m crosses its stop at x = 0.55 m at 0.5 m/s (t = 2 s)."""
    world = World(
        WorldConfig.from_dict(
            {
                "obstacles": [],
                "moving_obstacles": [{"radius": 0.1, "start": [0.55, -1.0], "velocity": [0, 0.5]}],
            }
        )
    )
    r, big_r, a, w = world.robot_radius, 0.1, 0.05, 0.5
    stamps = [0.0, 0.0, 0.5, 1.0, 1.0, 1.5, 2.0, 2.5, 3.0]
    xs = [0.0, 0.0, 0.25, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    us = [(0.5, 0.0)] * 4 + [(0.0, 0.0)] * 5
    times = [T0 + seconds_to_ns(t) for t in stamps]
    states = [(x, 0.0, 0.0) for x in xs]
    safety = truth_safety(times, states, us, world, T0, end=3.0)
    reach = big_r + r
    half = math.sqrt(reach**2 - a**2)  # half the chord of the disc's path inside reach [m]
    assert safety.duration == pytest.approx(3.0)
    assert safety.min_clearance == pytest.approx(a - reach, abs=1e-9)
    assert safety.max_penetration == pytest.approx(reach - a, abs=1e-9)
    assert safety.time_in_violation == pytest.approx(2 * half / w, rel=1e-4)
    assert safety.violation_episodes == 1
    # the centre inside the disc while |y| < sqrt(R^2 - a^2)
    assert safety.collisions == 1
    assert safety.collision_time == pytest.approx(2 * math.sqrt(big_r**2 - a**2) / w, rel=1e-4)
    # integral of (reach - sqrt(a^2 + s^2)) ds / w over |s| < half
    integral = (half * reach - a**2 * math.log((half + reach) / a)) / w
    assert safety.penetration_integral == pytest.approx(integral, rel=1e-4)
    # of the two entries of t = 1 s the last (the stop) counts
    assert truth_segments(times, states, us, T0)[2].tolist() == [1.0, 0.5, 0, 0, 0, 0, 0.5]


def test_the_end_cuts_the_path_and_a_short_record_is_not_extended() -> None:
    times = [T0 + seconds_to_ns(t) for t in (0.0, 1.0, 2.0)]
    states, inputs = [(0.0, 0.0, 0.0)] * 3, [(0.1, 0.0)] * 3
    assert truth_segments(times, states, inputs, T0, end=1.5)[:, 6].tolist() == [1.0, 0.5]
    assert truth_segments(times, states, inputs, T0, end=5.0)[:, 6].tolist() == [1.0, 1.0]
    assert truth_segments(times[:1], states[:1], inputs[:1], T0).shape == (0, 7)
