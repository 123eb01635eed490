"""Moving discs and the perception link in real time (not simulated time): the whole path.

A stress-suite file (odometry and the discs' state each over their own link flow,
bursts, process and odometry noise) with a disc crossing the robot's path early, run
by ``orchestrate`` on the wall clock. Nothing here asserts timing: the checks are on
what flowed where and what the controller and ``analyse`` made of it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.bags.bagfile import read_messages
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_bringup.graph.params import resolved_topics_of
from wifi_nmpc_common.wire import (
    MOVING_OBSTACLES_RX_TOPIC,
    MOVING_OBSTACLES_TOPIC,
    MOVING_OBSTACLES_TYPE,
    StatusKey,
    link_names,
    resolve_topic,
    stamp_to_ns,
    status_float,
)
from wifi_nmpc_common.world.clearance import disc_clearance
from wifi_nmpc_common.world.world import World

pytestmark = pytest.mark.ros


def test_moving_discs_cross_the_perception_link_in_real_time(
    tmp_path: Path, ros_domain_id: int, crossing_stress_file: Path
) -> None:
    duration = 4.0
    result = run_graph(
        crossing_stress_file, tmp_path, "real", duration, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    run = result.run
    assert run.graph.time_mode == "real" and run.scenario.world.perception_link
    types = resolved_topics_of(run.graph, world=run.scenario.world)
    state_topic = resolve_topic(MOVING_OBSTACLES_TOPIC, "/")
    rx_topic = resolve_topic(MOVING_OBSTACLES_RX_TOPIC, "/")
    assert types[state_topic] == types[rx_topic] == MOVING_OBSTACLES_TYPE
    bag = read_bag_data(result.bag_path)
    for topic in (state_topic, rx_topic):
        assert bag.topic_types[topic] == MOVING_OBSTACLES_TYPE
    # the plant publishes the discs' true state (with each odometry in real time) ...
    sent = {
        stamp_to_ns(m.message.header.stamp): m.message
        for m in read_messages(result.bag_path, [state_topic])
    }
    assert bag.topic_counts[state_topic] >= 10
    world = World(run.scenario.world)
    t0 = bag.t0_ns
    assert t0 is not None
    stamp, message = max(sent.items())
    centres = [(p.translation.x, p.translation.y) for p in message.points[0].transforms]
    expected = [o.centre([(stamp - t0) / 1e9])[0] for o in world.moving_obstacles]
    assert np.allclose(centres, expected, atol=1e-9)  # true where the disc is at its stamp
    # ... the perception flow of the link carries it: records, and what it delivered
    index = link_names(run.graph.link_odom, True).index("obstacles")
    records = [r for r in bag.records if r.link_index == index]
    assert records and any(not r.dropped for r in records)
    delivered = {
        stamp_to_ns(m.message.header.stamp) for m in read_messages(result.bag_path, [rx_topic])
    }
    assert delivered and delivered <= set(sent)  # the link passes the plant's states on
    # ... and the controller predicts the discs from what was delivered, at an age
    ticks = [s for s in bag.status if math.isfinite(status_float(s, StatusKey.OBSTACLE_STAMP))]
    assert len(ticks) >= 0.5 * len(bag.status) > 0
    used = {round(status_float(s, StatusKey.OBSTACLE_STAMP) * 1e9) for s in ticks}
    after_t0 = {u for u in used if u > t0}  # (at t0: the world's state, known beforehand)
    assert after_t0, "the controller never used a delivered disc state"

    # each one the stamp of a state the plant published (the status carries node-clock
    # seconds as text: about 1.8e9 s, a float with ~0.2 us resolution) that came through
    # the link (the recorder hears the link's best-effort output as the controller does,
    # so it may miss one the controller had: most, not all)
    def near(stamp: int, stamps: set[int]) -> bool:
        return min(abs(stamp - other) for other in stamps) < 1000

    assert all(near(u, set(sent)) for u in after_t0)
    assert sum(near(u, delivered) for u in after_t0) >= 0.9 * len(after_t0)
    ages = [
        status_float(s, StatusKey.TICK_TIME) - status_float(s, StatusKey.OBSTACLE_STAMP)
        for s in ticks
    ]
    assert min(ages) >= -1e-9  # a tick never predicts from a state of its future
    # analyse: the continuous-time safety along the recorded ground truth
    analysis = analyse_bag(result.bag_path)
    safety = analysis.safety
    assert safety is not None and safety.duration > 0.5 * duration
    # the exact path passes through every recorded true state (each starts a piece of
    # it): its minimum is at most theirs. (Not the analysis' samples at the ticks: in real
    # time those are interpolated between true states, on the chord, not on the arc.)
    # (of entries sharing a stamp the last recorded starts the piece, as in truth_segments)
    last = dict(zip(bag.truth_times, bag.truth_states, strict=True))
    stamps = np.array(sorted(last), dtype=np.int64)
    on_path = (stamps >= t0) & (stamps - t0 <= round(safety.duration * 1e9))
    assert on_path.sum() >= 10
    at_truth = disc_clearance(
        np.array([last[int(t)] for t in stamps[on_path]]),
        (stamps[on_path] - t0) / 1e9,
        np.array(world.obstacle_tuples()).reshape(-1, 3),
        world.moving_obstacles,
        world.robot_radius,
    )
    assert safety.min_clearance <= float(np.min(at_truth)) + 1e-9
    assert math.isfinite(safety.min_clearance)
    assert analysis.to_dict()["safety"]["duration"] == safety.duration
