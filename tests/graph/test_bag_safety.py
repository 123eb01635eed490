"""``analyse`` reports the batch loop's continuous-time safety from a graph run's bag."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from wifi_nmpc_bringup.bags.analysis import analyse_bag, read_bag_data
from wifi_nmpc_bringup.bags.truth import truth_safety
from wifi_nmpc_bringup.batch.loop import run_rollout
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.graph.orchestrate import run_graph
from wifi_nmpc_common.world.world import World

pytestmark = pytest.mark.ros


def test_bag_safety_equals_the_batch_loops(
    tmp_path: Path, ros_domain_id: int, crossing_stress_file: Path
) -> None:
    """The stress suite's standard-NMPC file (odometry and perception links, bursts,
    process and odometry noise) with a crossing disc, 4 s in simulated time: the bag's
    continuous-time safety, from the ground truth alone, is the batch loop's."""
    duration = 4.0
    result = run_graph(
        crossing_stress_file, tmp_path, "sim", duration, domain_id=ros_domain_id, progress=None
    )
    assert result.success, {n: p.read_text()[-2000:] for n, p in result.log_paths.items()}
    steps = round(duration / result.run.scenario.dt)
    analysis = analyse_bag(result.bag_path)
    scenario, _ = calibrated_scenario(result.run.scenario.replace(steps=steps))
    batch = run_rollout(scenario, 0)
    # graph == batch (the graph's clock is integer ns: 1.4e-9 m measured, the swerve
    # around the disc amplifies the 0.5 ns offsets of the arrivals)
    assert np.max(np.abs(analysis.states - batch.states[1:])) < 1e-8
    ours, theirs = analysis.safety, batch.extra["safety"]
    assert ours is not None
    assert ours.duration == pytest.approx(theirs["duration"], abs=1e-9)
    # measured: 4.9e-10 m, 2.4e-10 m s, 3.0e-9 s
    assert ours.min_clearance == pytest.approx(theirs["min_clearance"], abs=1e-8)
    assert ours.max_penetration == pytest.approx(theirs["max_penetration"], abs=1e-8)
    assert ours.penetration_integral == pytest.approx(theirs["penetration_integral"], abs=1e-8)
    assert ours.time_in_violation == pytest.approx(theirs["time_in_violation"], abs=1e-7)
    assert ours.collision_time == pytest.approx(theirs["collision_time"], abs=1e-7)
    assert (ours.violation_episodes, ours.collisions) == (
        theirs["violation_episodes"],
        theirs["collisions"],
    )
    assert ours.max_penetration > 0.01  # the disc was entered ...
    # ... and it is the moving disc: without it the same path stays clear
    bag = read_bag_data(result.bag_path)
    assert bag.t0_ns is not None
    static = World(dataclasses.replace(scenario.world, moving_obstacles=()))
    truth = (bag.truth_times, bag.truth_states, bag.truth_inputs)
    assert truth_safety(*truth, static, bag.t0_ns, duration).min_clearance > 0.0
    assert math.isclose(analysis.metrics.rmse, batch.metrics.rmse, rel_tol=1e-6)
    # the model check runs the rollout's link (its TWT phase drawn from the seed): it
    # read the file's unpinned phase before and was 0.17 s off on this bag
    assert analysis.model_check is not None and analysis.model_check.max_abs_diff < 1e-9
    assert analysis.to_dict()["safety"]["violation_episodes"] == ours.violation_episodes
